"""The control tutor (docs/model.md#tutor): a linear feedback ``v(x) = -K x`` on the observed state, for any
plant: K is given (the paper's [5.83, 1.83] for the pendulum), or synthesised on the plant's discretised
linearisation ``x_{k+1} = A x_k + B u_k`` (``Plant.linearised``): pole placement on given discrete-time poles,
or discrete-time LQR on given weights. The tutor policy picks the action nearest to ``v(x)``, or with
probability eps_c a uniform one. The pendulum also has an energy-pumping swing-up tutor (``kernel.tutor_action``).

A synthesised gain is the same bits on every machine (docs/model.md#tutor). The gain is part of a set-up's store
key, and LAPACK's and BLAS's last bits depend on the CPU's kernels: scipy's LQR gain of the cart-pole differed
by ~1e-13 between this machine's three OpenBLAS kernels, so one configuration had three keys. So pole placement
is Ackermann's formula in exact rational arithmetic, rounded once. LQR starts from scipy's Riccati solution and
refines it by Hewer's Newton steps in 60-digit decimal arithmetic until it is settled far below a float's
precision, then rounds. Both give the float nearest to the exact gain. scipy.signal.place_poles and
scipy.linalg.solve_discrete_are check both in the tests.
"""

from __future__ import annotations

import itertools
from decimal import Decimal, localcontext
from fractions import Fraction

import numpy as np

from .errors import ConfigError, check

METHODS = ("gain", "poles", "lqr")
_DIGITS = 60  # Hewer's steps in decimal: settled to 1e-45 relative, far below a float's 1e-16
_HEWER_STEPS = 12  # from scipy's solution, 3 or 4 steps settle it (each squares the error)


def _exact(m, number=Fraction) -> list[list]:
    """A float matrix as exact rationals (Fraction) or decimals (Decimal): every float is both exactly."""
    return [[number(float(v)) for v in row] for row in np.atleast_2d(np.asarray(m, dtype=float))]


def _mul(x, y) -> list[list]:
    return [[sum((a * b for a, b in zip(row, col)), start=0 * row[0]) for col in zip(*y)] for row in x]


def _sub(x, y) -> list[list]:
    return [[a - b for a, b in zip(r, s)] for r, s in zip(x, y)]


def _t(x) -> list[list]:
    return [list(col) for col in zip(*x)]


def _triangular(rows: list[list]) -> tuple[list[list], int] | None:
    """Gaussian elimination with the largest pivot, in place: the upper triangular rows and the sign of the row
    swaps, or None where the leading square part is singular."""
    sign = 1
    for c in range(len(rows)):
        pivot = max(range(c, len(rows)), key=lambda i: abs(rows[i][c]))
        if rows[pivot][c] == 0:
            return None
        if pivot != c:
            rows[c], rows[pivot], sign = rows[pivot], rows[c], -sign
        for i in range(c + 1, len(rows)):
            f = rows[i][c] / rows[c][c]
            rows[i] = [a - f * b for a, b in zip(rows[i], rows[c])]
    return rows, sign


def _solve(m, rhs) -> list | None:
    """m z = rhs (exact or decimal); None where m is singular."""
    n = len(m)
    done = _triangular([list(row) + [v] for row, v in zip(m, rhs)])
    if done is None:
        return None
    rows, _ = done
    z = [0 * rhs[0]] * n
    for i in reversed(range(n)):
        z[i] = (rows[i][n] - sum((rows[i][j] * z[j] for j in range(i + 1, n)), start=0 * rhs[0])) / rows[i][i]
    return z


def _det(m) -> Fraction:
    """The determinant of an exact (Fraction) matrix."""
    done = _triangular([list(r) for r in m])
    if done is None:
        return Fraction(0)
    rows, sign = done
    det = Fraction(sign)
    for i, row in enumerate(rows):
        det *= row[i]
    return det


def positive_semidefinite(q) -> bool:
    """Whether the symmetric part of q is positive semi-definite, exactly: every principal minor >= 0 (an
    eigenvalue solver says -1e-17 or +1e-17 for a singular one, by CPU)."""
    e = _exact(q)
    n = len(e)
    sym = [[(e[i][j] + e[j][i]) / 2 for j in range(n)] for i in range(n)]
    return all(_det([[sym[i][j] for j in idx] for i in idx]) >= 0
               for size in range(1, n + 1) for idx in itertools.combinations(range(n), size))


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
    # Ackermann: K = e_n' C^-1 phi(A), C = [B, AB, ..., A^(n-1) B], phi(A) = prod_i (A - p_i I), all exact
    a, column = (_exact(m) for m in plant.linearised())
    columns = []  # C's columns A^i B, each an n x 1 matrix
    for _ in range(n):
        columns.append([v for (v,) in column])
        column = _mul(a, column)
    w = _solve(columns, [Fraction(0)] * (n - 1) + [Fraction(1)])  # C' w = e_n, C' rows are the columns
    check(w is not None, "tutor.poles", poles.tolist(), f"{allowed}, for a plant whose linearisation is "
          "controllable (this one's is not: no gain places its poles)")
    eye = [[Fraction(int(i == j)) for j in range(n)] for i in range(n)]
    phi = eye
    for p in poles.tolist():
        phi = _mul(phi, _sub(a, [[Fraction(p) * v for v in row] for row in eye]))
    return np.array([float(v) for v in _mul([w], phi)[0]])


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
    check(positive_semidefinite(q), "tutor.q", q.tolist(), f"a {n}x{n} positive semi-definite matrix")
    check(r.shape == (1, 1) and bool(np.isfinite(r[0, 0])) and r[0, 0] > 0, "tutor.r", given_r,
          "a finite number > 0")
    import scipy.linalg

    a, b = plant.linearised()
    try:
        p = scipy.linalg.solve_discrete_are(a, b, q, r)
    except (np.linalg.LinAlgError, ValueError) as err:
        raise ConfigError("tutor.q", q.tolist(),
                          f"weights for which the Riccati equation has a solution ({err})") from None
    start = np.linalg.solve(r + b.T @ p @ b, b.T @ p @ a).ravel()
    k = _hewer(a, b, q, float(r[0, 0]), start)
    if k is None:  # the modulus for the message only: Hewer's steps decide
        radius = float(np.abs(np.linalg.eigvals(a - b @ start[None, :])).max())
        raise ConfigError("tutor.q", q.tolist(), "weights for which the Riccati equation has a stabilising "
                          f"solution (with these the closed loop keeps an eigenvalue of modulus "
                          f"{radius:.6g}: a mode Q does not weigh)")
    return k


def _hewer(a, b, q, r: float, k0) -> np.ndarray | None:
    """Hewer's Newton steps for the discrete LQR gain in decimal arithmetic, from a stabilising gain k0: the
    closed loop's cost P solves P = Ac' P Ac + Q + K' r K (Ac = A - B K), then K = (r + B'PB)^-1 B'PA. None
    where they do not settle."""
    with localcontext() as ctx:
        ctx.prec = _DIGITS
        a_, b_, q_ = _exact(a, Decimal), _exact(b, Decimal), _exact(q, Decimal)
        r_, n = Decimal(r), len(a_)
        k = [Decimal(float(v)) for v in k0]
        tolerance = Decimal(10) ** (15 - _DIGITS)
        for _ in range(_HEWER_STEPS):
            ac = _sub(a_, _mul(b_, [k]))
            rhs = [q_[i][j] + k[i] * r_ * k[j] for i in range(n) for j in range(n)]
            # the Stein equation row by row: P_ij - sum_kl Ac_ki P_kl Ac_lj = rhs_ij
            m = [[int(i * n + j == kk * n + ll) - ac[kk][i] * ac[ll][j] for kk in range(n) for ll in range(n)]
                 for i in range(n) for j in range(n)]
            vec = _solve(m, rhs)
            if vec is None:
                return None
            p = [vec[i * n:(i + 1) * n] for i in range(n)]
            pb = _mul(p, b_)
            denominator = r_ + sum(b_[i][0] * pb[i][0] for i in range(n))
            new = [v / denominator for v in _mul(_t(pb), a_)[0]]
            change = max(abs(x - y) for x, y in zip(new, k))
            k = new
            if change <= tolerance * max(abs(v) for v in k):
                return np.array([float(v) for v in k])
    return None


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

