"""Learning and control metrics (docs/model.md#metrics) as small pure functions over arrays.

Episodes are 1-based in what users see (E_t), 0-based in arrays.
"""

from __future__ import annotations

import numpy as np

GOAL_WINDOW = 31  # E_t needs the goal in episodes E_t-30 ... E_t


def settling_step(norms: np.ndarray, eta: float, n_minus: int) -> int | None:
    """Smallest k_bar in [0, n_minus] with norms[k] <= eta for all k >= k_bar; None if there is none.

    norms: ||x_k|| for k = 0 ... N.
    """
    outside = np.flatnonzero(np.asarray(norms) > eta)
    k_bar = 0 if outside.size == 0 else int(outside[-1]) + 1
    return k_bar if k_bar <= n_minus else None


def steady_state_error(norms: np.ndarray, k_g: int | None) -> float:
    """e_g: mean of ||x_k|| over k in [k_g, N]; NaN when the goal is not reached."""
    return float("nan") if k_g is None else float(np.mean(np.asarray(norms)[k_g:]))


def terminal_episode(goal: np.ndarray, window: int = GOAL_WINDOW) -> int | None:
    """E_t (1-based): the first episode closing `window` goal episodes in a row; None when censored."""
    run = 0
    for e, ok in enumerate(np.asarray(goal, dtype=bool), start=1):
        run = run + 1 if ok else 0
        if run >= window:
            return e
    return None


def j_avg(j: np.ndarray) -> float:
    return float(np.mean(j))


def j_avg_t(j: np.ndarray, e_t: int | None) -> float:
    """Mean of J_e over episodes E_t ... E (1-based); NaN when E_t is censored."""
    return float("nan") if e_t is None else float(np.mean(np.asarray(j)[e_t - 1:]))


def learning_metrics(j: np.ndarray, goal: np.ndarray) -> dict:
    e_t = terminal_episode(goal)
    return {"J_avg": j_avg(j), "E_t": float("nan") if e_t is None else float(e_t),
            "censored": e_t is None, "J_avg_t": j_avg_t(j, e_t)}
