"""The compiled hot loop: one learning session, and greedy rollouts. Small and boring on purpose.

Every line here has a plain-Python twin in ``tests/reference.py``; the tests demand equal bits.
Random draws come from one ``numpy.random.Generator`` per session and only through ``rng.random()``,
in this fixed order per step:
  pCTQL: one draw for zeta (RL with probability beta);
  then the chosen policy: one draw for its epsilon, and one more for a uniform action when it explores.
A uniform action is ``floor(u * n_actions)``.
"""

from __future__ import annotations

import logging
import math
import os
import tempfile
from pathlib import Path

import numpy as np
from numba import njit


def _cache_usable() -> bool:
    """numba caches next to this file, in NUMBA_CACHE_DIR, or in the user's cache folder; where none can be
    written it raises at import. Then run uncached (slower start, same bits) and say so once."""
    from numba.misc.appdirs import user_cache_dir

    places = [os.environ.get("NUMBA_CACHE_DIR"), Path(__file__).parent / "__pycache__"]
    if os.environ.get("HOME") or os.environ.get("XDG_CACHE_HOME"):
        places.append(user_cache_dir(appname="numba"))
    for place in filter(None, places):
        try:
            Path(place).mkdir(parents=True, exist_ok=True)
            with tempfile.TemporaryFile(dir=place):
                return True
        except OSError:
            continue
    logging.getLogger(__name__).warning(
        "numba cannot write its cache (%s): the kernel is compiled in every process; set NUMBA_CACHE_DIR to a "
        "writable folder to avoid that", ", ".join(map(str, filter(None, places))))
    return False


CACHE = _cache_usable()

AGENTS = {"ql": 0, "ctql": 1, "pctql": 2}
REWARDS = {"distance": 0, "gym": 1}


@njit(cache=CACHE, inline="always", error_model="numpy")
def wrap(theta):
    return ((theta + math.pi) % (2 * math.pi)) - math.pi


@njit(cache=CACHE, inline="always", error_model="numpy")
def nearest(values, lut, x):
    """Nearest value's index (ties: the lower). The bucket table (``Grid.lut``: equal buckets from
    values[0] to values[-1]) gives a start that is never past the answer; the walk then moves up while
    the next value is strictly closer."""
    # beyond the ends the end is nearest; the distances below would round to equal for huge |x|
    if x <= values[0]:
        return 0
    if x >= values[-1]:
        return values.shape[0] - 1
    b = int((x - values[0]) * (lut.shape[0] / (values[-1] - values[0])))
    b = min(max(b, 0), lut.shape[0] - 1)
    i = lut[b]
    while i + 1 < values.shape[0] and abs(values[i + 1] - x) < abs(x - values[i]):
        i += 1
    return i


@njit(cache=CACHE, inline="always", error_model="numpy")
def cell(angles, angle_lut, velocities, velocity_lut, theta_w, theta_dot):
    i = nearest(angles, angle_lut, theta_w)
    if i == angles.shape[0] - 1:
        i = 0
    return i * velocities.shape[0] + nearest(velocities, velocity_lut, theta_dot)


@njit(cache=CACHE, inline="always", error_model="numpy")
def step(theta, theta_dot, u, m, l, g, dt, max_speed, max_torque, integrator):
    u = min(max(u, -max_torque), max_torque)
    new_theta_dot = theta_dot + (3 * g / (2 * l) * math.sin(theta) + 3.0 / (m * l**2) * u) * dt
    new_theta_dot = min(max(new_theta_dot, -max_speed), max_speed)
    if integrator == 0:
        return theta + new_theta_dot * dt, new_theta_dot
    return theta + theta_dot * dt, new_theta_dot


@njit(cache=CACHE, inline="always", error_model="numpy")
def argmax_row(q, s):
    best = 0
    for a in range(1, q.shape[1]):
        if q[s, a] > q[s, best]:
            best = a
    return best


@njit(cache=CACHE, error_model="numpy")
def train_session(q, angles, angle_lut, velocities, velocity_lut, actions, action_lut, agent, reward, integrator,
                  m, l, g, dt, max_speed, max_torque, theta0, theta_dot0,
                  gamma, alpha_scale, eps_rl, eps_c, beta, k_theta, k_theta_dot,
                  velocity_weight, torque_weight, prize, prize_radius, eta, n_minus, steps, first_episode,
                  rng, j_out, tutor_out, goal_out, settle_out):
    """Runs len(j_out) episodes of `steps` on the flat Q-table q (cells x actions), in place, the first
    being episode `first_episode` of the session (for the learning rate).

    Per episode e it writes J_e, the fraction of steps that used the tutor, the goal flag and the
    settling step (-1 when the goal is not reached).
    """
    n_actions = actions.shape[0]
    # best[c] = argmax_u q[c, u] (lowest index on ties), kept up to date so a step costs no row scan
    best = np.empty(q.shape[0], dtype=np.int64)
    for c in range(q.shape[0]):
        best[c] = argmax_row(q, c)
    for e in range(j_out.shape[0]):
        alpha = (1.0 + (first_episode + e) / alpha_scale) ** -0.5
        theta, theta_dot = theta0, theta_dot0
        th_w = wrap(theta)
        s = cell(angles, angle_lut, velocities, velocity_lut, th_w, theta_dot)
        total = 0.0
        tutor_steps = 0
        last_out = -1  # last k with ||x_k|| > eta
        d_prev = th_w * th_w + velocity_weight * theta_dot * theta_dot  # distance reward's d(x_k)
        if math.sqrt(th_w * th_w + theta_dot * theta_dot) > eta:
            last_out = 0
        for k in range(steps):
            use_tutor = False
            if agent == 1:
                use_tutor = not (q[s, best[s]] > 0.0)
            elif agent == 2:
                use_tutor = not (rng.random() < beta)
            if use_tutor:
                tutor_steps += 1
                if rng.random() < eps_c:
                    a = int(rng.random() * n_actions)
                else:
                    a = nearest(actions, action_lut, -(k_theta * th_w + k_theta_dot * theta_dot))
            else:
                if rng.random() < eps_rl:
                    a = int(rng.random() * n_actions)
                else:
                    a = best[s]
            u = actions[a]
            theta, theta_dot = step(theta, theta_dot, u, m, l, g, dt, max_speed, max_torque, integrator)
            th_w = wrap(theta)
            norm = math.sqrt(th_w * th_w + theta_dot * theta_dot)
            if norm > eta:
                last_out = k + 1
            if reward == 0:
                d = th_w * th_w + velocity_weight * theta_dot * theta_dot
                r = d_prev - d
                d_prev = d
                if norm < prize_radius:
                    r += prize
            else:
                r = -(th_w * th_w + velocity_weight * theta_dot * theta_dot + torque_weight * u * u)
            s_next = cell(angles, angle_lut, velocities, velocity_lut, th_w, theta_dot)
            target = r + gamma * q[s_next, best[s_next]]
            old = q[s, a]
            new = (1.0 - alpha) * old + alpha * target
            q[s, a] = new
            b = best[s]
            if a == b:
                if new < old:
                    best[s] = argmax_row(q, s)
            elif new > q[s, b] or (new == q[s, b] and a < b):
                best[s] = a
            s = s_next
            total += r
        j_out[e] = total
        tutor_out[e] = tutor_steps / steps
        k_g = last_out + 1
        goal_out[e] = k_g <= n_minus
        settle_out[e] = k_g if k_g <= n_minus else -1


@njit(cache=CACHE, error_model="numpy")
def greedy_rollouts(q, angles, angle_lut, velocities, velocity_lut, actions, setups, integrator, g, dt, max_speed,
                    max_torque,
                    steps, eta, n_minus, k_out, e_out, goal_out, trajectory):
    """Greedy policy argmax_u Q (no exploration, no tutor) from each set-up row (m, l, theta0, theta_dot0).

    Writes the settling step k_g (-1 if the goal is not reached), the steady-state error e_g (NaN
    then) and the goal flag. When trajectory has rows, set-up 0's rollout goes there as
    (theta wrapped, theta_dot, u) per k = 0..steps (u of the last row is NaN).
    """
    norms = np.empty(steps + 1)
    record = trajectory.shape[0] > 0
    for i in range(setups.shape[0]):
        m, l, theta, theta_dot = setups[i, 0], setups[i, 1], setups[i, 2], setups[i, 3]
        th_w = wrap(theta)
        norms[0] = math.sqrt(th_w * th_w + theta_dot * theta_dot)
        for k in range(steps):
            a = argmax_row(q, cell(angles, angle_lut, velocities, velocity_lut, th_w, theta_dot))
            if record and i == 0:
                trajectory[k, 0], trajectory[k, 1], trajectory[k, 2] = th_w, theta_dot, actions[a]
            theta, theta_dot = step(theta, theta_dot, actions[a], m, l, g, dt, max_speed, max_torque,
                                    integrator)
            th_w = wrap(theta)
            norms[k + 1] = math.sqrt(th_w * th_w + theta_dot * theta_dot)
        if record and i == 0:
            trajectory[steps, 0], trajectory[steps, 1], trajectory[steps, 2] = th_w, theta_dot, np.nan
        k_g = steps + 1
        while k_g > 0 and norms[k_g - 1] <= eta:
            k_g -= 1
        if k_g <= n_minus:
            k_out[i] = k_g
            e_out[i] = norms[k_g:].mean()
            goal_out[i] = True
        else:
            k_out[i] = -1
            e_out[i] = np.nan
            goal_out[i] = False
