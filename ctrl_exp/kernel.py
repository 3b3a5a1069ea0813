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

REWARDS = {"distance": 0, "gym": 1}


@njit(cache=CACHE, inline="always", error_model="numpy")
def wrap(theta):
    return ((theta + math.pi) % (2 * math.pi)) - math.pi


@njit(cache=CACHE, inline="always", error_model="numpy")
def nearest(values, lut, x):
    """Nearest value's index (ties: the lower). The bucket table (``Grid.lut``: equal buckets from
    values[0] to values[-1]) gives a start that is never past the answer; the walk then moves up while
    the next value is strictly closer."""
    # beyond the ends the end is nearest: clamping x there keeps the walk's distances exact for huge |x| (they
    # would round to equal) and is branch-free (early returns here cost ~40% of a session's time)
    x = min(max(x, values[0]), values[-1])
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


# ---- named parameters of a session: one float array and one int array, packed by name only -------------
FLOATS = ("m", "l", "g", "dt", "max_speed", "max_torque", "theta0", "theta_dot0", "gamma", "alpha_scale", "eps_rl",
          "eps_c", "beta", "k_theta", "k_theta_dot", "velocity_weight", "torque_weight", "prize", "prize_radius",
          "eta", "switch_angle", "pump_gain", "model_m", "model_l", "model_g", "state_threshold")
INTS = ("scheme", "learner", "reward", "integrator", "tutor", "n_minus", "steps", "first_episode",
        "continuous_tutor")
(F_M, F_L, F_G, F_DT, F_MAX_SPEED, F_MAX_TORQUE, F_THETA0, F_THETA_DOT0, F_GAMMA, F_ALPHA_SCALE, F_EPS_RL, F_EPS_C,
 F_BETA, F_K_THETA, F_K_THETA_DOT, F_VELOCITY_WEIGHT, F_TORQUE_WEIGHT, F_PRIZE, F_PRIZE_RADIUS, F_ETA,
 F_SWITCH_ANGLE, F_PUMP_GAIN, F_MODEL_M, F_MODEL_L, F_MODEL_G, F_STATE_THRESHOLD) = range(len(FLOATS))
(I_SCHEME, I_LEARNER, I_REWARD, I_INTEGRATOR, I_TUTOR, I_N_MINUS, I_STEPS, I_FIRST_EPISODE,
 I_CONTINUOUS_TUTOR) = range(len(INTS))

# the tutoring schemes, by the paper's names: never the tutor (QL), where max Q <= 0 (CTQL), with 1 - beta (pCTQL)
AGENTS = {"ql": 0, "ctql": 1, "pctql": 2}
LEARNERS = {"q": 0, "sarsa": 1, "expected_sarsa": 2}
TUTORS = {"linear": 0, "energy": 1, "near_top": 2}  # near_top: -K x within switch_angle of the top, 0 elsewhere


def pack(floats: dict, ints: dict) -> tuple[np.ndarray, np.ndarray]:
    """The kernel's parameter arrays, every entry given by name: a missing or unknown name raises."""
    for given, names in ((floats, FLOATS), (ints, INTS)):
        if set(given) != set(names):
            raise TypeError(f"kernel parameters: missing {sorted(set(names) - set(given))}, "
                            f"unknown {sorted(set(given) - set(names))}")
    return (np.array([float(floats[n]) for n in FLOATS], dtype=np.float64),
            np.array([int(ints[n]) for n in INTS], dtype=np.int64))


@njit(cache=CACHE, inline="always", error_model="numpy")
def tutor_torque(fp, tutor, th_w, theta_dot):
    """The tutor's continuous torque: linear feedback -K x; or within switch_angle of the top -K x, and
    farther away energy pumping (torque sign (E* - E) theta_dot, saturated; or a gain times it) or nothing
    (near_top)."""
    if tutor == 0 or abs(th_w) <= fp[F_SWITCH_ANGLE]:
        return -(fp[F_K_THETA] * th_w + fp[F_K_THETA_DOT] * theta_dot)
    if tutor == 2:
        return 0.0
    m, l, g = fp[F_MODEL_M], fp[F_MODEL_L], fp[F_MODEL_G]
    short = m * g * l / 2 - (0.5 * (m * l * l / 3) * theta_dot * theta_dot + m * g * l / 2 * math.cos(th_w))
    if fp[F_PUMP_GAIN] > 0:
        return min(max(fp[F_PUMP_GAIN] * short * theta_dot, -fp[F_MAX_TORQUE]), fp[F_MAX_TORQUE])
    return fp[F_MAX_TORQUE] if short * theta_dot >= 0 else -fp[F_MAX_TORQUE]


@njit(cache=CACHE, error_model="numpy")
def train_session(q, angles, angle_lut, velocities, velocity_lut, actions, action_lut, fp, ip, rng,
                  j_out, tutor_out, goal_out, settle_out):
    """Runs len(j_out) episodes of ip[I_STEPS] steps on the flat Q-table q (cells x actions), in place, the
    first being episode ip[I_FIRST_EPISODE] of the session (for the learning rate). fp, ip: ``pack``.

    Learners: Q-learning (target max_u Q(s', u)), SARSA (target Q(s', a'), a' the next action taken, chosen
    before the update) and Expected SARSA (target the mean of Q(s', .) under the epsilon-greedy RL policy).
    Per episode e it writes J_e, the fraction of steps that used the tutor, the goal flag and the
    settling step (-1 when the goal is not reached).
    """
    scheme, learner, reward, tutor = ip[I_SCHEME], ip[I_LEARNER], ip[I_REWARD], ip[I_TUTOR]
    integrator, n_minus, steps, first_episode = ip[I_INTEGRATOR], ip[I_N_MINUS], ip[I_STEPS], ip[I_FIRST_EPISODE]
    continuous = ip[I_CONTINUOUS_TUTOR]
    # scalars, not array reads in the loop: q is written every step and could alias fp for the compiler
    beta, eps_c, threshold = fp[F_BETA], fp[F_EPS_C], fp[F_STATE_THRESHOLD]
    m, l, g, dt, max_speed, max_torque = fp[F_M], fp[F_L], fp[F_G], fp[F_DT], fp[F_MAX_SPEED], fp[F_MAX_TORQUE]
    gamma, alpha_scale, eps_rl, eta = fp[F_GAMMA], fp[F_ALPHA_SCALE], fp[F_EPS_RL], fp[F_ETA]
    velocity_weight, torque_weight = fp[F_VELOCITY_WEIGHT], fp[F_TORQUE_WEIGHT]
    prize, prize_radius = fp[F_PRIZE], fp[F_PRIZE_RADIUS]
    n_actions = actions.shape[0]
    # best[c] = argmax_u q[c, u] (lowest index on ties), kept up to date so a step costs no row scan
    best = np.empty(q.shape[0], dtype=np.int64)
    for c in range(q.shape[0]):
        best[c] = argmax_row(q, c)
    for e in range(j_out.shape[0]):
        alpha = (1.0 + (first_episode + e) / alpha_scale) ** -0.5
        theta, theta_dot = fp[F_THETA0], fp[F_THETA_DOT0]
        th_w = wrap(theta)
        s = cell(angles, angle_lut, velocities, velocity_lut, th_w, theta_dot)
        total = 0.0
        tutor_steps = 0
        last_out = -1  # last k with ||x_k|| > eta
        d_prev = th_w * th_w + velocity_weight * theta_dot * theta_dot  # distance reward's d(x_k)
        if math.sqrt(th_w * th_w + theta_dot * theta_dot) > eta:
            last_out = 0
        s_prev, a_prev, r_prev = 0, 0, 0.0
        # SARSA's update of step k-1 needs the action of step k: it waits until that action is chosen (before
        # Q changes), and one more choice at the last state closes the episode
        for k in range(steps + (1 if learner == 1 else 0)):
            # the behaviour policy; draws: pCTQL's zeta, then the chosen policy's epsilon, then a uniform action
            # when it explores
            by_tutor = False
            if scheme == 1:
                by_tutor = not (q[s, best[s]] > threshold)
            elif scheme == 2:
                by_tutor = not (rng.random() < beta)
            if by_tutor:
                if rng.random() < eps_c:
                    a = int(rng.random() * n_actions)
                    u = actions[a]
                else:
                    v = tutor_torque(fp, tutor, th_w, theta_dot)
                    a = nearest(actions, action_lut, v)
                    # continuous: the tutor's own saturated torque acts, its nearest grid action is credited
                    u = min(max(v, -max_torque), max_torque) if continuous == 1 else actions[a]
            elif rng.random() < eps_rl:
                a = int(rng.random() * n_actions)
                u = actions[a]
            else:
                a = best[s]
                u = actions[a]
            if learner == 1 and k > 0:  # SARSA's update of the previous step (written out: see below)
                target = r_prev + gamma * q[s, a]
                old = q[s_prev, a_prev]
                new = (1.0 - alpha) * old + alpha * target
                q[s_prev, a_prev] = new
                b = best[s_prev]
                if a_prev == b:
                    if new < old:
                        best[s_prev] = argmax_row(q, s_prev)
                elif new > q[s_prev, b] or (new == q[s_prev, b] and a_prev < b):
                    best[s_prev] = a_prev
            if k == steps:
                break
            if by_tutor:
                tutor_steps += 1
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
            if learner == 1:
                s_prev, a_prev, r_prev = s, a, r
            else:
                if learner == 0:
                    target = r + gamma * q[s_next, best[s_next]]
                else:  # Expected SARSA under the epsilon-greedy RL policy
                    mean = 0.0
                    for b_ in range(n_actions):
                        mean += q[s_next, b_]
                    mean /= n_actions
                    target = r + gamma * ((1.0 - eps_rl) * q[s_next, best[s_next]] + eps_rl * mean)
                # Q(s, a) a step alpha towards the target; best[s] follows. Written out twice (SARSA's above):
                # as an inlined function it costs 12% of a session's time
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
def settle(norms, eta, n_minus, i, k_out, e_out, goal_out):
    """Row i of a rollout's results from its norms ||x_k||, k = 0..N: the settling step k_g (the first k from
    which every norm is <= eta; -1 when that is after n_minus), the steady-state error (the mean norm from
    k_g on; NaN then) and the goal flag."""
    k_g = norms.shape[0]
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
        settle(norms, eta, n_minus, i, k_out, e_out, goal_out)


@njit(cache=CACHE, error_model="numpy")
def tutor_rollouts(angles, angle_lut, velocities, velocity_lut, actions, action_lut, fp, tutor, integrator, setups,
                   steps, eta, n_minus, k_out, e_out, goal_out):
    """The tutor alone (its nominal action, no exploration) from each set-up row (m, l, theta0, theta_dot0):
    the same settling step, steady-state error and goal as ``greedy_rollouts``. The tutor keeps its own
    model and gain; the plant's m and l are the row's."""
    norms = np.empty(steps + 1)
    g, dt, max_speed, max_torque = fp[F_G], fp[F_DT], fp[F_MAX_SPEED], fp[F_MAX_TORQUE]
    for i in range(setups.shape[0]):
        m, l, theta, theta_dot = setups[i, 0], setups[i, 1], setups[i, 2], setups[i, 3]
        th_w = wrap(theta)
        norms[0] = math.sqrt(th_w * th_w + theta_dot * theta_dot)
        for k in range(steps):
            a = nearest(actions, action_lut, tutor_torque(fp, tutor, th_w, theta_dot))
            theta, theta_dot = step(theta, theta_dot, actions[a], m, l, g, dt, max_speed, max_torque, integrator)
            th_w = wrap(theta)
            norms[k + 1] = math.sqrt(th_w * th_w + theta_dot * theta_dot)
        settle(norms, eta, n_minus, i, k_out, e_out, goal_out)
