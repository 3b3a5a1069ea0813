"""The control tutor (docs/model.md#tutor): a linear feedback ``v(x) = -K x`` on the wrapped state.

K is given (the paper's [5.83, 1.83]) or synthesised on the linearised, discretised pendulum
``A = [[1, T], [3 g T / (2 l), 1]]``, ``B = [[0], [T / I]]`` (the paper prints A with a typo):
pole placement on given discrete-time poles, or discrete-time LQR on given weights.
The tutor policy picks the action nearest to ``v(x)``, or with probability eps_c a uniform one.
"""

from __future__ import annotations

import numpy as np

from .errors import ConfigError, check
from .plant import Pendulum

METHODS = ("gain", "poles", "lqr")


def linearised_model(plant: Pendulum) -> tuple[np.ndarray, np.ndarray]:
    a = np.array([[1.0, plant.dt], [3 * plant.g * plant.dt / (2 * plant.l), 1.0]])
    b = np.array([[0.0], [plant.dt / plant.inertia]])
    return a, b


def place(plant: Pendulum, poles) -> np.ndarray:
    check(isinstance(poles, (list, tuple)) and all(isinstance(v, (int, float)) for v in poles), "tutor.poles",
          poles, "two real discrete-time poles inside the unit circle")
    poles = np.asarray(poles, dtype=float)
    check(poles.shape == (2,) and bool(np.all(np.abs(poles) < 1)), "tutor.poles", poles.tolist(),
          "two real discrete-time poles inside the unit circle")
    check(poles[0] != poles[1], "tutor.poles", poles.tolist(), "two distinct poles (single input)")
    import scipy.signal  # lazily: 1.5 s of import that only pole placement needs

    a, b = linearised_model(plant)
    return scipy.signal.place_poles(a, b, poles).gain_matrix.ravel()


def lqr(plant: Pendulum, q, r) -> np.ndarray:
    for name, value in (("tutor.q", q), ("tutor.r", r)):
        check(value is not None and not isinstance(value, (str, bool, dict)), name, value, "numbers")
    q = np.atleast_2d(np.asarray(q, dtype=float))
    r = np.atleast_2d(np.asarray(r, dtype=float))
    check(q.shape == (2, 2) and bool(np.all(np.linalg.eigvalsh((q + q.T) / 2) >= 0)), "tutor.q",
          q.tolist(), "a 2x2 positive semi-definite matrix")
    check(bool(np.all(np.isfinite(q))), "tutor.q", q.tolist(), "a 2x2 matrix of finite numbers")
    check(r.shape == (1, 1) and bool(np.isfinite(r[0, 0])) and r[0, 0] > 0, "tutor.r", r.tolist(),
          "a finite number > 0")
    import scipy.linalg

    a, b = linearised_model(plant)
    try:
        p = scipy.linalg.solve_discrete_are(a, b, q, r)
    except (np.linalg.LinAlgError, ValueError) as err:
        raise ConfigError("tutor.q", q.tolist(),
                          f"weights for which the Riccati equation has a solution ({err})") from None
    return np.linalg.solve(r + b.T @ p @ b, b.T @ p @ a).ravel()


def gain(plant: Pendulum, method: str = "gain", k=(5.83, 1.83), poles=None, q=None, r=None) -> np.ndarray:
    """The feedback gain K (length 2) the configuration asks for."""
    if method == "gain":
        numbers = isinstance(k, (list, tuple)) and all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                                       for v in k)
        check(numbers, "tutor.k", k, "two finite numbers [k_theta, k_theta_dot]")
        values = np.asarray(k, dtype=float)
        check(values.shape == (2,) and bool(np.all(np.isfinite(values))), "tutor.k", k,
              "two finite numbers [k_theta, k_theta_dot]")
        return values
    check(method in METHODS, "tutor.method", method, f"one of {list(METHODS)}")
    k = place(plant, poles) if method == "poles" else lqr(plant, q, r)
    check(bool(np.all(np.isfinite(k))), f"tutor.{'poles' if method == 'poles' else 'q'}", k.tolist(),
          "a synthesis that gives a finite gain")
    return k


def feedback(k: np.ndarray, theta_wrapped: float, theta_dot: float) -> float:
    """v(x) = -K x."""
    return -(k[0] * theta_wrapped + k[1] * theta_dot)
