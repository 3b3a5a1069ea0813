"""The control tutor (docs/model.md#tutor): a linear feedback ``v(x) = -K x`` on the observed state, for any
plant: K is given (the paper's [5.83, 1.83] for the pendulum), or synthesised on the plant's discretised
linearisation ``x_{k+1} = A x_k + B u_k`` (``Plant.linearised``): pole placement on given discrete-time poles,
or discrete-time LQR on given weights. The tutor policy picks the action nearest to ``v(x)``, or with
probability eps_c a uniform one. The pendulum also has an energy-pumping swing-up tutor (``kernel.tutor_action``).
"""

from __future__ import annotations

import numpy as np

from .errors import ConfigError, check

METHODS = ("gain", "poles", "lqr")


def _size(plant) -> tuple[int, str]:
    n = len(plant.state)
    return n, f"[{', '.join('k_' + s for s in plant.state)}]"


def place(plant, poles) -> np.ndarray:
    n, _ = _size(plant)
    allowed = f"{n} real discrete-time poles inside the unit circle ({plant.name})"
    check(poles is not None, "tutor.poles", poles,
          f"{allowed}; a tutor without the key gets it with ++tutor.poles=[...]")
    check(isinstance(poles, (list, tuple)) and all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                                   for v in poles), "tutor.poles", poles, allowed)
    poles = np.asarray(poles, dtype=float)
    check(poles.shape == (n,) and bool(np.all(np.abs(poles) < 1)), "tutor.poles", poles.tolist(), allowed)
    check(len(set(poles.tolist())) == n, "tutor.poles", poles.tolist(), f"{n} distinct poles (single input)")
    import scipy.signal  # lazily: 1.5 s of import that only pole placement needs

    a, b = plant.linearised()
    return scipy.signal.place_poles(a, b, poles).gain_matrix.ravel()


def lqr(plant, q, r) -> np.ndarray:
    n, _ = _size(plant)
    for name, value in (("tutor.q", q), ("tutor.r", r)):
        check(value is not None, name, value, f"numbers; a tutor without the key gets it with ++{name}=...")
        check(not isinstance(value, (str, bool, dict)), name, value, "numbers")
    given_r = r  # echoed as written (a number), not as the 1x1 matrix it becomes
    try:
        q = np.atleast_2d(np.asarray(q, dtype=float))
        r = np.atleast_2d(np.asarray(r, dtype=float))
    except (TypeError, ValueError):
        raise ConfigError("tutor.q", q, f"a {n}x{n} matrix of numbers and r a number") from None
    check(q.shape == (n, n) and bool(np.all(np.isfinite(q))), "tutor.q", q.tolist(),
          f"a {n}x{n} matrix of finite numbers ({plant.name}: state {list(plant.state)})")
    check(bool(np.all(np.linalg.eigvalsh((q + q.T) / 2) >= 0)), "tutor.q", q.tolist(),
          f"a {n}x{n} positive semi-definite matrix")
    check(r.shape == (1, 1) and bool(np.isfinite(r[0, 0])) and r[0, 0] > 0, "tutor.r", given_r,
          "a finite number > 0")
    import scipy.linalg

    a, b = plant.linearised()
    try:
        p = scipy.linalg.solve_discrete_are(a, b, q, r)
    except (np.linalg.LinAlgError, ValueError) as err:
        raise ConfigError("tutor.q", q.tolist(),
                          f"weights for which the Riccati equation has a solution ({err})") from None
    return np.linalg.solve(r + b.T @ p @ b, b.T @ p @ a).ravel()


def gain(plant, method: str = "gain", k=(5.83, 1.83), poles=None, q=None, r=None) -> np.ndarray:
    """The feedback gain K (one entry per state variable of the plant) the configuration asks for."""
    n, names = _size(plant)
    if method == "gain":
        allowed = f"{n} finite numbers {names} ({plant.name})"
        numbers = isinstance(k, (list, tuple)) and all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                                       for v in k)
        check(numbers, "tutor.k", k, allowed)
        values = np.asarray(k, dtype=float)
        check(values.shape == (n,) and bool(np.all(np.isfinite(values))), "tutor.k", k, allowed)
        return values
    check(method in METHODS, "tutor.method", method, f"one of {list(METHODS)}")
    k = place(plant, poles) if method == "poles" else lqr(plant, q, r)
    check(bool(np.all(np.isfinite(k))), f"tutor.{'poles' if method == 'poles' else 'q'}", k.tolist(),
          "a synthesis that gives a finite gain")
    return k

