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

# the components' codes (plain Python, so that validating a set-up needs no numba), re-exported here
from .codes import AGENTS, LEARNERS, MAX_DIMS, PLANTS, REWARDS, TUTORS  # noqa: F401
from .plants import PLANTS as PLANT_CLASSES  # their state sizes (plain Python modules: no import back here)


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

# ---- named parameters: float arrays fp (learning) and pp (plant), int array ip; packed by name only -------
FLOATS = ("s0", "s1", "s2", "s3", "action_bound", "gamma", "alpha_scale", "eps_rl", "eps_c", "beta", "k0", "k1",
          "k2", "k3", "velocity_weight", "torque_weight", "prize", "prize_radius", "eta", "switch_angle",
          "pump_gain", "model_m", "model_l", "model_g", "state_threshold")
INTS = ("plant", "circular", "scheme", "learner", "reward", "tutor", "n_minus", "steps", "first_episode",
        "continuous_tutor")
(F_S0, F_S1, F_S2, F_S3, F_ACTION_BOUND, F_GAMMA, F_ALPHA_SCALE, F_EPS_RL, F_EPS_C, F_BETA, F_K0, F_K1, F_K2, F_K3,
 F_VELOCITY_WEIGHT, F_TORQUE_WEIGHT, F_PRIZE, F_PRIZE_RADIUS, F_ETA, F_SWITCH_ANGLE, F_PUMP_GAIN, F_MODEL_M,
 F_MODEL_L, F_MODEL_G, F_STATE_THRESHOLD) = range(len(FLOATS))
(I_PLANT, I_CIRCULAR, I_SCHEME, I_LEARNER, I_REWARD, I_TUTOR, I_N_MINUS, I_STEPS, I_FIRST_EPISODE,
 I_CONTINUOUS_TUTOR) = range(len(INTS))
MAX_PLANT_PARAMS = 10
PLANT_PARAMS = {
    "pendulum": ("m", "l", "g", "dt", "max_speed", "max_torque", "integrator"),
    "cartpole": ("gravity", "masscart", "masspole", "length", "force_mag", "tau", "x_threshold",
                 "theta_threshold", "x_dot_scale", "theta_dot_scale"),
}
P_M, P_L, P_G, P_DT, P_MAX_SPEED, P_MAX_TORQUE, P_INTEGRATOR = range(7)
(C_GRAVITY, C_MASSCART, C_MASSPOLE, C_LENGTH, C_FORCE_MAG, C_TAU, C_X_THRESHOLD, C_THETA_THRESHOLD, C_X_DOT_SCALE,
 C_THETA_DOT_SCALE) = range(10)


def pack(floats: dict, ints: dict) -> tuple[np.ndarray, np.ndarray]:
    """The kernel's parameter arrays, every entry given by name: a missing or unknown name raises."""
    for given, names in ((floats, FLOATS), (ints, INTS)):
        if set(given) != set(names):
            raise TypeError(f"kernel parameters: missing {sorted(set(names) - set(given))}, "
                            f"unknown {sorted(set(given) - set(names))}")
    return (np.array([float(floats[n]) for n in FLOATS], dtype=np.float64),
            np.array([int(ints[n]) for n in INTS], dtype=np.int64))


def pack_plant(plant: str, params: dict) -> np.ndarray:
    names = PLANT_PARAMS[plant]
    if set(params) != set(names):
        raise TypeError(f"{plant} parameters: missing {sorted(set(names) - set(params))}, "
                        f"unknown {sorted(set(params) - set(names))}")
    values = [float(params[n]) for n in names]
    return np.array(values + [0.0] * (MAX_PLANT_PARAMS - len(values)), dtype=np.float64)


@njit(cache=CACHE, inline="always", error_model="numpy")
def plant_tuple(pp):
    """The plant's parameters as a tuple of floats: passed by value to the plant's functions in the loop (an
    array passed there costs reference counting at every call)."""
    return (pp[0], pp[1], pp[2], pp[3], pp[4], pp[5], pp[6], pp[7], pp[8], pp[9])


TWO_PI = 2 * math.pi


# ---- the plants' compiled dynamics. They live here, not in the plants' modules: numba's cache is keyed on
# the caller's source file, so a compiled function imported from another file would be served stale ------
@njit(cache=CACHE, inline="always", error_model="numpy")
def wrap(theta):
    """Python's ((theta + pi) % 2pi) - pi, bit for bit. Its float modulo calls fmod, a sixth of a session's time;
    within two turns of the range the remainder is one exact subtraction (Sterbenz: t - 2pi is exact for t in
    [pi, 4pi]) or, below zero, Python's own correction (t + 2pi, rounded). Farther angles take the modulo."""
    t = theta + math.pi
    if t >= 0.0:
        if t < TWO_PI:
            r = t
        elif t < 2 * TWO_PI:
            r = t - TWO_PI
        else:
            r = t % TWO_PI
    elif t >= -TWO_PI:
        r = t + TWO_PI
    elif t >= -2 * TWO_PI:
        r = (t + TWO_PI) + TWO_PI
    else:
        r = t % TWO_PI
    return r - math.pi


@njit(cache=CACHE, inline="always", error_model="numpy")
def pendulum_step(theta, theta_dot, u, m, l, g, dt, max_speed, max_torque, integrator):
    """Gym's Pendulum-v1 (ctrl_exp/plants/pendulum.py)."""
    u = min(max(u, -max_torque), max_torque)
    new_theta_dot = theta_dot + (3 * g / (2 * l) * math.sin(theta) + 3.0 / (m * l**2) * u) * dt
    new_theta_dot = min(max(new_theta_dot, -max_speed), max_speed)
    if integrator == 0:
        return theta + new_theta_dot * dt, new_theta_dot
    return theta + theta_dot * dt, new_theta_dot


@njit(cache=CACHE, inline="always", error_model="numpy")
def cartpole_step(P, x, x_dot, theta, theta_dot, u):
    """Gymnasium's CartPole-v1 with a force u clipped to +-force_mag (ctrl_exp/plants/cartpole.py); its
    operations in its order, so that the bits agree."""
    force = min(max(u, -P[C_FORCE_MAG]), P[C_FORCE_MAG])
    total_mass = P[C_MASSPOLE] + P[C_MASSCART]
    polemass_length = P[C_MASSPOLE] * P[C_LENGTH]
    costheta = math.cos(theta)
    sintheta = math.sin(theta)
    temp = (force + polemass_length * (theta_dot * theta_dot) * sintheta) / total_mass
    thetaacc = (P[C_GRAVITY] * sintheta - costheta * temp) / (
        P[C_LENGTH] * (4.0 / 3.0 - P[C_MASSPOLE] * (costheta * costheta) / total_mass))
    xacc = temp - polemass_length * thetaacc * costheta / total_mass
    tau = P[C_TAU]
    return x + tau * x_dot, x_dot + tau * xacc, theta + tau * theta_dot, theta_dot + tau * thetaacc


@njit(cache=CACHE, inline="always", error_model="numpy")
def advance(plant, P, s0, s1, s2, s3, u):
    """One sampling period of the plant."""
    if plant == 0:
        a, b = pendulum_step(s0, s1, u, P[P_M], P[P_L], P[P_G], P[P_DT], P[P_MAX_SPEED], P[P_MAX_TORQUE],
                             int(P[P_INTEGRATOR]))
        return a, b, 0.0, 0.0
    return cartpole_step(P, s0, s1, s2, s3, u)


@njit(cache=CACHE, inline="always", error_model="numpy")
def observe(plant, s0, s1, s2, s3):
    """What the learner and the tutor see: the pendulum's angle wrapped to [-pi, pi)."""
    if plant == 0:
        return wrap(s0), s1, 0.0, 0.0
    return s0, s1, s2, s3


@njit(cache=CACHE, inline="always", error_model="numpy")
def terminal(plant, P, s0, s1, s2, s3):
    """The pendulum never terminates; the cart-pole when |x| > x_threshold or |theta| > theta_threshold."""
    if plant == 0:
        return False
    return (s0 < -P[C_X_THRESHOLD] or s0 > P[C_X_THRESHOLD] or s2 < -P[C_THETA_THRESHOLD]
            or s2 > P[C_THETA_THRESHOLD])


@njit(cache=CACHE, inline="always", error_model="numpy")
def distance(plant, P, w, o0, o1, o2, o3):
    """The distance reward's d(x): squared angle plus w times squared velocity (the cart-pole's coordinates
    scaled by their bounds first)."""
    if plant == 0:
        return o0 * o0 + w * o1 * o1
    z0, z1 = o0 / P[C_X_THRESHOLD], o1 / P[C_X_DOT_SCALE]
    z2, z3 = o2 / P[C_THETA_THRESHOLD], o3 / P[C_THETA_DOT_SCALE]
    return z0 * z0 + w * z1 * z1 + z2 * z2 + w * z3 * z3


@njit(cache=CACHE, inline="always", error_model="numpy")
def norm(plant, P, o0, o1, o2, o3):
    """||x||, for the goal set and the prize (the cart-pole's coordinates scaled by their bounds)."""
    if plant == 0:
        return math.sqrt(o0 * o0 + o1 * o1)
    z0, z1 = o0 / P[C_X_THRESHOLD], o1 / P[C_X_DOT_SCALE]
    z2, z3 = o2 / P[C_THETA_THRESHOLD], o3 / P[C_THETA_DOT_SCALE]
    return math.sqrt(z0 * z0 + z1 * z1 + z2 * z2 + z3 * z3)


@njit(cache=CACHE, inline="always", error_model="numpy")
def gym_reward(plant, w, torque_weight, o0, o1, u):
    """Gym's reward of the plant: the pendulum's -(theta^2 + w theta_dot^2 + torque_weight u^2) at the new state;
    the cart-pole's +1 for every step (the terminating one included, as gymnasium gives it)."""
    if plant == 0:
        return -(o0 * o0 + w * o1 * o1 + torque_weight * u * u)
    return 1.0


# ---- the grid ---------------------------------------------------------------------------------------------
@njit(cache=CACHE, inline="always", error_model="numpy")
def bucket_scale(values, lut):
    """Buckets per unit of x in ``nearest``'s bucket table. Computed once per session and passed in: inside the
    loop the compiler cannot tell that q's writes leave values alone, so it divided again at every call."""
    return lut.shape[0] / (values[-1] - values[0])


@njit(cache=CACHE, inline="always", error_model="numpy")
def nearest(values, lut, scale, x):
    """Nearest value's index (ties: the lower). The bucket table (``Grid.lut``: equal buckets from
    values[0] to values[-1], ``bucket_scale`` of them per unit) gives a start that is never past the answer; the
    walk then moves up while the next value is strictly closer."""
    # beyond the ends the end is nearest: clamping x there keeps the walk's distances exact for huge |x| (they
    # would round to equal) and is branch-free (early returns here cost ~40% of a session's time)
    x = min(max(x, values[0]), values[-1])
    b = int((x - values[0]) * scale)
    b = min(max(b, 0), lut.shape[0] - 1)
    i = lut[b]
    while i + 1 < values.shape[0] and abs(values[i + 1] - x) < abs(x - values[i]):
        i += 1
    return i


@njit(cache=CACHE, inline="always", error_model="numpy")
def cell2(v0, l0, v1, l1, scales, wrap_index, o0, o1):
    """The Q-table row of a 2-variable observation: nearest value of each, row-major. v0, l0, v1, l1: the value
    arrays and their bucket tables; scales: their ``bucket_scale``s. The first variable's last value maps to
    wrap_index: 0 for an angle whose two ends (-pi and pi) are one cell, else itself."""
    i = nearest(v0, l0, scales[0], o0)
    if i == v0.shape[0] - 1:
        i = wrap_index
    return i * v1.shape[0] + nearest(v1, l1, scales[1], o1)


@njit(cache=CACHE, inline="always", error_model="numpy")
def cell4(v0, l0, v1, l1, v2, l2, v3, l3, scales, wrap_index, o0, o1, o2, o3):
    """As cell2, for 4 variables."""
    c = cell2(v0, l0, v1, l1, scales, wrap_index, o0, o1)
    c = c * v2.shape[0] + nearest(v2, l2, scales[2], o2)
    return c * v3.shape[0] + nearest(v3, l3, scales[3], o3)


@njit(cache=CACHE, inline="always", error_model="numpy")
def cell(v0, l0, v1, l1, v2, l2, v3, l3, scales, ndims, wrap_index, o0, o1, o2, o3):
    """cell2 or cell4 by the plant's number of variables, a constant of the compiled session (with ndims read at run
    time, one mapping for both made a pendulum session 80% slower, measured). The callers unpack
    ``Grid.kernel_arrays`` once (arrays read out of a tuple in the loop cost reference counting) and compute the
    scales once (``grid_scales``)."""
    if ndims == 2:
        return cell2(v0, l0, v1, l1, scales, wrap_index, o0, o1)
    return cell4(v0, l0, v1, l1, v2, l2, v3, l3, scales, wrap_index, o0, o1, o2, o3)


@njit(cache=CACHE, inline="always", error_model="numpy")
def grid_scales(v0, l0, v1, l1, v2, l2, v3, l3):
    """The four variables' ``bucket_scale``s (an unused variable's is inf and never read)."""
    return bucket_scale(v0, l0), bucket_scale(v1, l1), bucket_scale(v2, l2), bucket_scale(v3, l3)


@njit(cache=CACHE, inline="always", error_model="numpy")
def argmax_row(q, s):
    best, top = 0, q[s, 0]
    for a in range(1, q.shape[1]):
        v = q[s, a]
        if v > top:
            best, top = a, v
    return best


# ---- the tutor ----------------------------------------------------------------------------------------------
@njit(cache=CACHE, inline="always", error_model="numpy")
def tutor_action(fp, ndims, tutor, o0, o1, o2, o3):
    """The tutor's continuous action: linear feedback -K x; or (pendulum) within switch_angle of the top -K x,
    and farther away energy pumping (torque sign (E* - E) theta_dot, saturated; or a gain times it) or nothing
    (near_top)."""
    if tutor == 0 or abs(o0) <= fp[F_SWITCH_ANGLE]:
        if ndims == 2:
            return -(fp[F_K0] * o0 + fp[F_K1] * o1)
        return -(fp[F_K0] * o0 + fp[F_K1] * o1 + fp[F_K2] * o2 + fp[F_K3] * o3)
    if tutor == 2:
        return 0.0
    m, l, g = fp[F_MODEL_M], fp[F_MODEL_L], fp[F_MODEL_G]
    short = m * g * l / 2 - (0.5 * (m * l * l / 3) * o1 * o1 + m * g * l / 2 * math.cos(o0))
    bound = fp[F_ACTION_BOUND]
    if fp[F_PUMP_GAIN] > 0:
        return min(max(fp[F_PUMP_GAIN] * short * o1, -bound), bound)
    return bound if short * o1 >= 0 else -bound


# ---- one learning session -------------------------------------------------------------------------------------
def _train_session_for(PLANT, NDIMS):
    """One compiled session per plant: PLANT (its kernel code) and NDIMS are constants of the closure, so the
    compiler drops the other plants' code (one session function for all plants ran a pendulum session 40% slower)."""

    @njit(cache=CACHE, error_model="numpy")
    def train_session(q, dims, luts, actions, action_lut, fp, ip, pp, rng, j_out, tutor_out, goal_out, settle_out):
        """Runs len(j_out) episodes of at most ip[I_STEPS] steps on the flat Q-table q (cells x actions), in place,
        the first being episode ip[I_FIRST_EPISODE] of the session (for the learning rate). fp, ip: ``pack``;
        pp: ``pack_plant``; dims, luts: see ``cell``.

        Learners: Q-learning (target max_u Q(s', u)), SARSA (target Q(s', a'), a' the next action taken, chosen
        before the update) and Expected SARSA (target the mean of Q(s', .) under the epsilon-greedy RL policy); at a
        terminal state the target is the reward alone. Per episode e it writes J_e, the fraction of its steps that
        used the tutor, the goal flag and the settling step (-1 when the goal is not reached; always after a
        termination).
        """
        plant, ndims, circular = PLANT, NDIMS, ip[I_CIRCULAR]
        scheme, learner, reward, tutor = ip[I_SCHEME], ip[I_LEARNER], ip[I_REWARD], ip[I_TUTOR]
        n_minus, steps, first_episode = ip[I_N_MINUS], ip[I_STEPS], ip[I_FIRST_EPISODE]
        continuous = ip[I_CONTINUOUS_TUTOR]
        # scalars, not array reads in the loop: q is written every step and could alias fp for the compiler
        beta, eps_c, threshold, bound = fp[F_BETA], fp[F_EPS_C], fp[F_STATE_THRESHOLD], fp[F_ACTION_BOUND]
        gamma, alpha_scale, eps_rl, eta = fp[F_GAMMA], fp[F_ALPHA_SCALE], fp[F_EPS_RL], fp[F_ETA]
        velocity_weight, torque_weight = fp[F_VELOCITY_WEIGHT], fp[F_TORQUE_WEIGHT]
        prize, prize_radius = fp[F_PRIZE], fp[F_PRIZE_RADIUS]
        n_actions = actions.shape[0]
        v0, v1, v2, v3 = dims
        l0, l1, l2, l3 = luts
        P = plant_tuple(pp)
        wrap_index = 0 if circular == 1 else v0.shape[0] - 1
        scales = grid_scales(v0, l0, v1, l1, v2, l2, v3, l3)
        action_scale = bucket_scale(actions, action_lut)
        # best[c] = argmax_u q[c, u] (lowest index on ties), kept up to date so a step costs no row scan
        best = np.empty(q.shape[0], dtype=np.int64)
        for c in range(q.shape[0]):
            best[c] = argmax_row(q, c)
        for e in range(j_out.shape[0]):
            alpha = (1.0 + (first_episode + e) / alpha_scale) ** -0.5
            s0, s1, s2, s3 = fp[F_S0], fp[F_S1], fp[F_S2], fp[F_S3]
            o0, o1, o2, o3 = observe(plant, s0, s1, s2, s3)
            s = cell(v0, l0, v1, l1, v2, l2, v3, l3, scales, ndims, wrap_index, o0, o1, o2, o3)
            total = 0.0
            tutor_steps = 0
            taken = steps
            done = False
            last_out = -1  # last k with ||x_k|| > eta
            d_prev = distance(plant, P, velocity_weight, o0, o1, o2, o3)  # distance reward's d(x_k)
            if norm(plant, P, o0, o1, o2, o3) > eta:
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
                        v = tutor_action(fp, ndims, tutor, o0, o1, o2, o3)
                        a = nearest(actions, action_lut, action_scale, v)
                        # continuous: the tutor's own saturated action acts, its nearest grid action is credited
                        u = min(max(v, -bound), bound) if continuous == 1 else actions[a]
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
                s0, s1, s2, s3 = advance(plant, P, s0, s1, s2, s3, u)
                o0, o1, o2, o3 = observe(plant, s0, s1, s2, s3)
                done = terminal(plant, P, s0, s1, s2, s3)
                n_k = norm(plant, P, o0, o1, o2, o3)
                if n_k > eta:
                    last_out = k + 1
                if reward == 0:
                    d = distance(plant, P, velocity_weight, o0, o1, o2, o3)
                    r = d_prev - d
                    d_prev = d
                    if n_k < prize_radius:
                        r += prize
                else:
                    r = gym_reward(plant, velocity_weight, torque_weight, o0, o1, u)
                s_next = cell(v0, l0, v1, l1, v2, l2, v3, l3, scales, ndims, wrap_index, o0, o1, o2, o3)
                if learner == 1 and not done:
                    s_prev, a_prev, r_prev = s, a, r
                else:
                    if done:
                        target = r
                    elif learner == 0:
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
                if done:
                    taken = k + 1
                    break
            j_out[e] = total
            tutor_out[e] = tutor_steps / taken
            k_g = last_out + 1
            goal_out[e] = k_g <= n_minus and not done
            settle_out[e] = k_g if k_g <= n_minus and not done else -1

    return train_session


@njit(cache=CACHE, error_model="numpy")
def settle(norms, eta, n_minus, i, k_out, e_out, goal_out):
    """Row i of a rollout's results from its norms ||x_k||, k = 0..N (inf after a termination): the settling step
    k_g (the first k from which every norm is <= eta; -1 when that is after n_minus), the steady-state error (the
    mean norm from k_g on; NaN then) and the goal flag."""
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


def _rollouts_for(PLANT, NDIMS):
    """The rollouts compiled per plant, as the session."""

    @njit(cache=CACHE, error_model="numpy")
    def rollouts(q, dims, luts, actions, action_lut, fp, ip, pp, perturbed, rows, by_tutor, k_out, e_out, goal_out,
                 trajectory):
        """From each row of rows, ip[I_STEPS] steps of the greedy policy argmax_u Q (no exploration, no tutor) or,
        with by_tutor, of the tutor alone (its nominal action: the grid action nearest to it). A row holds the
        plant parameters perturbed[0], perturbed[1], ... (indices into pp) and then the initial state.

        Writes the settling step k_g (-1 if the goal is not reached, always after a termination), the steady-state
        error e_g (NaN then) and the goal flag. When trajectory has rows, row 0's rollout goes there as (observed
        state, u) per k = 0..steps (u of the last row is NaN; after a termination every entry is NaN).
        """
        plant, ndims, circular, steps, n_minus, tutor = (PLANT, NDIMS, ip[I_CIRCULAR], ip[I_STEPS], ip[I_N_MINUS],
                                                         ip[I_TUTOR])
        eta = fp[F_ETA]
        norms = np.empty(steps + 1)
        record = trajectory.shape[0] > 0
        local = pp.copy()
        n_p = perturbed.shape[0]
        v0, v1, v2, v3 = dims
        l0, l1, l2, l3 = luts
        wrap_index = 0 if circular == 1 else v0.shape[0] - 1
        scales = grid_scales(v0, l0, v1, l1, v2, l2, v3, l3)
        action_scale = bucket_scale(actions, action_lut)
        # the greedy action of every cell, found once: q does not change here (a row scan per step was 38% of
        # the rollouts' time)
        greedy = np.zeros(0 if by_tutor else q.shape[0], dtype=np.int64)
        for c in range(greedy.shape[0]):
            greedy[c] = argmax_row(q, c)
        for i in range(rows.shape[0]):
            for j in range(n_p):
                local[perturbed[j]] = rows[i, j]
            P = plant_tuple(local)
            s0 = rows[i, n_p]
            s1 = rows[i, n_p + 1]
            s2 = rows[i, n_p + 2] if ndims > 2 else 0.0
            s3 = rows[i, n_p + 3] if ndims > 3 else 0.0
            o0, o1, o2, o3 = observe(plant, s0, s1, s2, s3)
            norms[0] = norm(plant, P, o0, o1, o2, o3)
            dead = False
            for k in range(steps):
                if dead:
                    norms[k + 1] = np.inf
                    if record and i == 0:
                        trajectory[k + 1, :] = np.nan
                    continue
                if by_tutor:
                    a = nearest(actions, action_lut, action_scale, tutor_action(fp, ndims, tutor, o0, o1, o2, o3))
                else:
                    a = greedy[cell(v0, l0, v1, l1, v2, l2, v3, l3, scales, ndims, wrap_index, o0, o1, o2, o3)]
                if record and i == 0:
                    _record(trajectory, k, ndims, o0, o1, o2, o3, actions[a])
                s0, s1, s2, s3 = advance(plant, P, s0, s1, s2, s3, actions[a])
                o0, o1, o2, o3 = observe(plant, s0, s1, s2, s3)
                norms[k + 1] = norm(plant, P, o0, o1, o2, o3)
                if terminal(plant, P, s0, s1, s2, s3):
                    dead = True
                    norms[k + 1] = np.inf
                    if record and i == 0:
                        trajectory[k + 1, :] = np.nan
            if record and i == 0 and not dead:
                _record(trajectory, steps, ndims, o0, o1, o2, o3, np.nan)
            settle(norms, eta, n_minus, i, k_out, e_out, goal_out)

    return rollouts


@njit(cache=CACHE, inline="always", error_model="numpy")
def _record(trajectory, k, ndims, o0, o1, o2, o3, u):
    trajectory[k, 0], trajectory[k, 1] = o0, o1
    if ndims > 2:
        trajectory[k, 2] = o2
    if ndims > 3:
        trajectory[k, 3] = o3
    trajectory[k, ndims] = u


# the compiled session and rollouts of each plant, by its kernel code (compiled on first use, then cached)
TRAIN_SESSION = {PLANTS[n]: _train_session_for(PLANTS[n], len(cls.state)) for n, cls in PLANT_CLASSES.items()}
ROLLOUTS = {PLANTS[n]: _rollouts_for(PLANTS[n], len(cls.state)) for n, cls in PLANT_CLASSES.items()}


def train_session(q, dims, luts, actions, action_lut, fp, ip, pp, rng, j_out, tutor_out, goal_out, settle_out):
    """One session (see ``_train_session_for``) with the compiled code of the plant ip[I_PLANT]."""
    TRAIN_SESSION[int(ip[I_PLANT])](q, dims, luts, actions, action_lut, fp, ip, pp, rng, j_out, tutor_out, goal_out,
                                    settle_out)


def rollouts(q, dims, luts, actions, action_lut, fp, ip, pp, perturbed, rows, by_tutor, k_out, e_out, goal_out,
             trajectory):
    """Rollouts (see ``_rollouts_for``) with the compiled code of the plant ip[I_PLANT]."""
    ROLLOUTS[int(ip[I_PLANT])](q, dims, luts, actions, action_lut, fp, ip, pp, perturbed, rows, by_tutor, k_out, e_out,
                               goal_out, trajectory)
