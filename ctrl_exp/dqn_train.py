"""DQN, CT-DQN and pCT-DQN in JAX: every session of a set-up trained at once, then its greedy evaluation.

Read top to bottom: the plants (float64, the compiled kernel's operations in its order, so that a greedy rollout
replays in gymnasium), what the network sees, the network, one step of every session, one update, the session
loop, the greedy evaluation. The sessions of a block are one ``jax.vmap`` inside one jitted loop: a step of ten
sessions costs little more than a step of one (docs/dqn.md, benchmarks/bench_dqn.py).

A session draws only from its own key, made from ``SeedSequence([seed, session])`` as the tabular sessions'
streams are; sessions run in blocks of BLOCK (the last one padded with sessions nobody stores), so a session's
bits are those of its place in a block of that size whatever the number of sessions asked for, and sessions can
be added one at a time.

The tutoring schemes are the kernel's (docs/model.md#agents): DQN never asks the tutor; CT-DQN asks it where
max_u Q(x, u) <= agent.state_threshold; pCT-DQN with probability omega (the RL branch with beta). The tutor's
continuous action v(x) is the kernel's (``kernel.tutor_action``), taken as the nearest action of the grid.
"""

from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass

# No fused multiply-add (AVX2's FMA): XLA would contract the plant's a * b + c into one rounding, so that a greedy
# rollout no longer replays bit for bit in gymnasium (measured: 14% of pendulum steps one ulp off), and a machine
# without FMA would compute other bits. Set before JAX starts its CPU backend; a user's own XLA_FLAGS are kept.
if "xla_cpu_max_isa" not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = " ".join(filter(None, [os.environ.get("XLA_FLAGS"), "--xla_cpu_max_isa=AVX"]))

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)  # the plant in float64, as gymnasium's; the network stays float32


def _use_compilation_cache() -> None:
    """Keep the compiled programs between processes, in ctrl-exp's cache folder (evaluation.cache_dir), as numba
    keeps the kernel: a later command loads a set-up's program instead of compiling it (seconds each). JAX keys an
    entry on the program, the flags and its own version; a folder that cannot be written only leaves it uncached."""
    from .evaluation import cache_dir

    folder = cache_dir()
    if folder is None or jax.config.jax_compilation_cache_dir:  # none, or the user's own
        return
    try:
        (folder / "jax").mkdir(parents=True, exist_ok=True)
    except OSError:
        return
    jax.config.update("jax_compilation_cache_dir", str(folder / "jax"))


_use_compilation_cache()

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import optax  # noqa: E402
from jax.flatten_util import ravel_pytree  # noqa: E402

from . import codes  # noqa: E402
from .dqn import BLOCK  # noqa: E402

F32 = jnp.float32


# ---- the plants: kernel.pendulum_step, kernel.cartpole_step, observe, terminal, distance, norm ------------------
def pendulum_step(s, u, P):
    m, l, g, dt, max_speed, max_torque, integrator = P[0], P[1], P[2], P[3], P[4], P[5], P[6]
    u = jnp.minimum(jnp.maximum(u, -max_torque), max_torque)
    new_theta_dot = s[1] + (3 * g / (2 * l) * jnp.sin(s[0]) + 3.0 / (m * l**2) * u) * dt
    new_theta_dot = jnp.minimum(jnp.maximum(new_theta_dot, -max_speed), max_speed)
    theta = jnp.where(integrator == 0, s[0] + new_theta_dot * dt, s[0] + s[1] * dt)
    return jnp.stack([theta, new_theta_dot, s[2], s[3]])


def cartpole_step(s, u, P):
    gravity, masscart, masspole, length, force_mag, tau = P[0], P[1], P[2], P[3], P[4], P[5]
    x, x_dot, theta, theta_dot = s[0], s[1], s[2], s[3]
    force = jnp.minimum(jnp.maximum(u, -force_mag), force_mag)
    total_mass = masspole + masscart
    polemass_length = masspole * length
    costheta, sintheta = jnp.cos(theta), jnp.sin(theta)
    temp = (force + polemass_length * (theta_dot * theta_dot) * sintheta) / total_mass
    thetaacc = (gravity * sintheta - costheta * temp) / (length * (4.0 / 3.0 - masspole * (costheta * costheta)
                                                                    / total_mass))
    xacc = temp - polemass_length * thetaacc * costheta / total_mass
    return jnp.stack([x + tau * x_dot, x_dot + tau * xacc, theta + tau * theta_dot, theta_dot + tau * thetaacc])


def observe(plant, s):
    """What the tutor, the reward and the metrics see: the pendulum's angle wrapped to [-pi, pi)."""
    if plant == codes.PLANTS["pendulum"]:
        return jnp.stack([jnp.mod(s[0] + math.pi, 2 * math.pi) - math.pi, s[1], s[2], s[3]])
    return s


def scaled(plant, o, P):
    """The cart-pole's coordinates over their bounds (its distances and norm); the pendulum's as they are."""
    if plant == codes.PLANTS["pendulum"]:
        return o
    return jnp.stack([o[0] / P[6], o[1] / P[8], o[2] / P[7], o[3] / P[9]])


def terminal(plant, s, P):
    if plant == codes.PLANTS["pendulum"]:
        return jnp.bool_(False)
    return (s[0] < -P[6]) | (s[0] > P[6]) | (s[2] < -P[7]) | (s[2] > P[7])


def distance(plant, o, P, w):
    z = scaled(plant, o, P)
    if plant == codes.PLANTS["pendulum"]:
        return z[0] * z[0] + w * z[1] * z[1]
    return z[0] * z[0] + w * z[1] * z[1] + z[2] * z[2] + w * z[3] * z[3]


def norm(plant, o, P):
    z = scaled(plant, o, P)
    if plant == codes.PLANTS["pendulum"]:
        return jnp.sqrt(z[0] * z[0] + z[1] * z[1])
    return jnp.sqrt(z[0] * z[0] + z[1] * z[1] + z[2] * z[2] + z[3] * z[3])


def features(plant, o, P):
    """The network's input: the pendulum's (cos theta, sin theta, theta_dot / max_speed), the cart-pole's four
    coordinates over their bounds; float32."""
    if plant == codes.PLANTS["pendulum"]:
        return jnp.stack([jnp.cos(o[0]), jnp.sin(o[0]), o[1] / P[4]]).astype(F32)
    return scaled(plant, o, P).astype(F32)


# ---- the tutor: kernel.tutor_action, then the nearest grid action ------------------------------------------------
def tutor_action(c: Constants, o):
    """v(x) of the set-up's tutor; which tutor (c.tutor, c.pumped) is an argument of the compiled program, so every
    kind is computed and the set-up's is selected."""
    ndims = c.ndims
    linear = -(c.k[0] * o[0] + c.k[1] * o[1]) if ndims == 2 else -(c.k[0] * o[0] + c.k[1] * o[1] + c.k[2] * o[2]
                                                                     + c.k[3] * o[3])
    m, l, g = c.model
    short = m * g * l / 2 - (0.5 * (m * l * l / 3) * o[1] * o[1] + m * g * l / 2 * jnp.cos(o[0]))
    bound = c.action_bound
    pumped = jnp.minimum(jnp.maximum(c.pump_gain * short * o[1], -bound), bound)
    bang = jnp.where(short * o[1] >= 0, bound, -bound)
    far = jnp.where(c.tutor == codes.TUTORS["near_top"], 0.0, jnp.where(c.pumped, pumped, bang))
    return jnp.where(c.tutor == codes.TUTORS["linear"], linear, jnp.where(jnp.abs(o[0]) <= c.switch_angle, linear,
                                                                          far))


def nearest(actions, v):
    """The grid action nearest to v (ties: the lower index), as kernel.nearest."""
    x = jnp.minimum(jnp.maximum(v, actions[0]), actions[-1])
    return jnp.argmin(jnp.abs(actions - x))


# ---- the network ------------------------------------------------------------------------------------------------
def init_network(key, sizes):
    """An MLP's weights (LeCun normal, as flax's Dense) and zero biases, float32."""
    params = []
    for n_in, n_out in zip(sizes[:-1], sizes[1:]):
        key, sub = jax.random.split(key)
        params.append((jax.nn.initializers.lecun_normal()(sub, (n_in, n_out), F32), jnp.zeros(n_out, F32)))
    return params


def q_values(params, x):
    """Q(x, .) for one input or a batch of them: ReLU hidden layers, a linear output per action."""
    for w, b in params[:-1]:
        x = jax.nn.relu(x @ w + b)
    w, b = params[-1]
    return x @ w + b


# ---- what a set-up fixes: the constants of the compiled program -----------------------------------------------------
@dataclass(frozen=True)
class Constants:
    plant: int
    ndims: int
    scheme: int
    reward: int
    tutor: int
    continuous_tutor: bool
    pumped: bool  # the energy tutor: a gain times the energy error, else bang-bang
    steps: int
    episodes: int
    n_minus: int
    sizes: tuple
    gamma: float
    eps_start: float
    eps_end: float
    decay_steps: float
    eps_c: float
    beta: float
    threshold: float
    eta: float
    velocity_weight: float
    torque_weight: float
    prize: float
    prize_radius: float
    k: tuple
    switch_angle: float
    pump_gain: float
    model: tuple
    action_bound: float
    batch: int
    buffer: int
    train_every: int
    learning_starts: int
    target_period: int
    learning_rate: float
    max_grad_norm: float
    huber_delta: float
    tau: float  # the target network's step (1: a copy; part of the structure, as double)
    double: bool  # Double DQN's target (part of the program's structure: without it, the program is DQN's alone)


def constants(setup) -> Constants:
    d, p = setup.dqn, setup.plant
    ndims = len(p.state)
    return Constants(
        plant=codes.PLANTS[p.name], ndims=ndims, scheme=codes.AGENTS[setup.agent], reward=codes.REWARDS[
            setup.reward.name], tutor=codes.TUTORS[setup.tutor], continuous_tutor=setup.tutor_action == "continuous",
        pumped=bool(setup.pump_gain),
        steps=setup.steps, episodes=setup.episodes, n_minus=setup.n_minus,
        sizes=d.sizes(p, len(setup.grid.actions)), gamma=setup.gamma,
        eps_start=d.eps_start, eps_end=setup.eps_rl, decay_steps=max(1.0, d.eps_decay * setup.episodes * setup.steps),
        eps_c=setup.eps_c, beta=setup.beta if setup.agent == "pctql" else 1.0, threshold=setup.state_threshold,
        eta=setup.eta, velocity_weight=setup.reward.velocity_weight, torque_weight=setup.reward.torque_weight,
        prize=setup.reward.prize, prize_radius=setup.reward.prize_radius, k=(*setup.k, 0.0, 0.0, 0.0)[:4],
        switch_angle=setup.switch_angle, pump_gain=setup.pump_gain or 0.0, model=tuple(setup.believed),
        action_bound=p.action_bound, batch=d.batch, buffer=d.buffer, train_every=d.train_every,
        learning_starts=d.learning_starts, target_period=d.target_period, learning_rate=d.learning_rate,
        max_grad_norm=d.max_grad_norm, huber_delta=d.huber_delta, tau=d.tau, double=d.double)


def optimiser(c: Constants):
    return optax.chain(optax.clip_by_global_norm(c.max_grad_norm), optax.adam(c.learning_rate))


# ---- one session's state, and one step of it ----------------------------------------------------------------------
def initial_state(c: Constants, key, s0):
    key, sub = jax.random.split(key)
    params = init_network(sub, c.sizes)
    n_f = c.sizes[0]
    return {
        "key": key, "params": params, "target": params, "opt": optimiser(c).init(params),
        "obs": jnp.zeros((c.buffer, n_f), F32), "next_obs": jnp.zeros((c.buffer, n_f), F32),
        "action": jnp.zeros(c.buffer, jnp.int32), "r": jnp.zeros(c.buffer, F32),
        "terminal": jnp.zeros(c.buffer, jnp.bool_), "count": jnp.int64(0), "pos": jnp.int64(0),
        "s": s0, "j": jnp.float64(0.0), "tutor_steps": jnp.int64(0), "taken": jnp.int64(c.steps),
        "last_out": jnp.int64(-1), "d_prev": jnp.float64(0.0), "dead": jnp.bool_(False),
    }


def reset(c: Constants, st, s0, P):
    """An episode's start: the plant at the initial state; the episode's sums at zero."""
    o = observe(c.plant, s0)
    return {**st, "s": s0, "j": jnp.float64(0.0), "tutor_steps": jnp.int64(0), "taken": jnp.int64(c.steps),
            "last_out": jnp.where(norm(c.plant, o, P) > c.eta, 0, -1).astype(jnp.int64),
            "d_prev": distance(c.plant, o, P, c.velocity_weight), "dead": jnp.bool_(False)}


def epsilon(c: Constants, t):
    """The RL policy's exploration at step t of the session: linear from eps_start to agent.eps_rl."""
    return jnp.maximum(c.eps_end, c.eps_start + (c.eps_end - c.eps_start) * t / c.decay_steps)


def act(c: Constants, st, k, t, P, actions):
    """One step of one session: the scheme picks the tutor or the RL policy, the plant moves, the transition is
    kept. A session whose episode has terminated (the cart-pole) idles until the next episode."""
    key, sub = jax.random.split(st["key"])
    draw = jax.random.uniform(sub, (3,), jnp.float64)
    o = observe(c.plant, st["s"])
    x = features(c.plant, o, P)
    q = q_values(st["params"], x)
    best = jnp.argmax(q)  # the lowest index among equal values, as the kernel's
    by_tutor = jnp.where(c.scheme == codes.AGENTS["ctql"], ~(q[best] > c.threshold),
                         (c.scheme == codes.AGENTS["pctql"]) & ~(draw[0] < c.beta))
    n_actions = actions.shape[0]
    uniform = jnp.floor(draw[2] * n_actions).astype(jnp.int32)
    v = tutor_action(c, o)  # read only where the tutor acts (never under DQN)
    a_tutor = nearest(actions, v).astype(jnp.int32)
    a = jnp.where(by_tutor, jnp.where(draw[1] < c.eps_c, uniform, a_tutor),
                  jnp.where(draw[1] < epsilon(c, t), uniform, best.astype(jnp.int32)))
    # a continuous tutor's own saturated action acts where the tutor acts, its nearest grid action is credited
    u = jnp.where(c.continuous_tutor & by_tutor & ~(draw[1] < c.eps_c),
                  jnp.minimum(jnp.maximum(v, -c.action_bound), c.action_bound), actions[a])
    s = pendulum_step(st["s"], u, P) if c.plant == codes.PLANTS["pendulum"] else cartpole_step(st["s"], u, P)
    o_new = observe(c.plant, s)
    done = terminal(c.plant, s, P)
    n_k = norm(c.plant, o_new, P)
    shaped = c.reward == codes.REWARDS["distance"]
    d_new = distance(c.plant, o_new, P, c.velocity_weight)
    d = jnp.where(shaped, d_new, st["d_prev"])
    if c.plant == codes.PLANTS["pendulum"]:
        r_gym = -(o_new[0] * o_new[0] + c.velocity_weight * o_new[1] * o_new[1] + c.torque_weight * u * u)
    else:
        r_gym = jnp.float64(1.0)
    r = jnp.where(shaped, st["d_prev"] - d_new + jnp.where(n_k < c.prize_radius, c.prize, 0.0), r_gym)
    live = ~st["dead"]
    pos = st["pos"]

    def kept(buffer, value):  # the transition written at pos, only by a live session
        return buffer.at[pos].set(jnp.where(live, value, buffer[pos]))

    return {
        **st, "key": key,
        "obs": kept(st["obs"], x), "next_obs": kept(st["next_obs"], features(c.plant, o_new, P)),
        "action": kept(st["action"], a), "r": kept(st["r"], r.astype(F32)), "terminal": kept(st["terminal"], done),
        "pos": jnp.where(live, (pos + 1) % c.buffer, pos),
        "count": jnp.where(live, jnp.minimum(st["count"] + 1, c.buffer), st["count"]),
        "s": jnp.where(live, s, st["s"]), "j": st["j"] + jnp.where(live, r, 0.0),
        "tutor_steps": st["tutor_steps"] + (live & by_tutor),
        "last_out": jnp.where(live & (n_k > c.eta), k + 1, st["last_out"]),
        "d_prev": jnp.where(live, d, st["d_prev"]),
        "taken": jnp.where(live & done, k + 1, st["taken"]), "dead": st["dead"] | done,
    }


def update(c: Constants, st):
    """One gradient step of the Huber loss of Q(x, a) against r + gamma max_u Q_target(x', u) (r alone at a
    terminal state) on a batch drawn uniformly from the buffer; with ``double``, against r + gamma Q_target(x', u*)
    where u* = argmax_u Q(x', u), the network's own greedy action (Double DQN)."""
    key, sub = jax.random.split(st["key"])
    i = jax.random.randint(sub, (c.batch,), 0, jnp.maximum(st["count"], 1))
    obs, a, r, nxt, term = st["obs"][i], st["action"][i], st["r"][i], st["next_obs"][i], st["terminal"][i]
    q_next = q_values(st["target"], nxt)
    if c.double:
        greedy = jnp.argmax(q_values(st["params"], nxt), axis=1)
        value = jnp.take_along_axis(q_next, greedy[:, None], axis=1)[:, 0]
    else:
        value = q_next.max(axis=1)
    target = r + jnp.where(term, 0.0, c.gamma * value).astype(F32)

    def loss(params):
        q = jnp.take_along_axis(q_values(params, obs), a[:, None], axis=1)[:, 0]
        return optax.huber_loss(q, target, delta=c.huber_delta).mean()

    grads = jax.grad(loss)(st["params"])
    steps, opt = optimiser(c).update(grads, st["opt"], st["params"])
    return {**st, "key": key, "params": optax.apply_updates(st["params"], steps), "opt": opt}


def towards(c: Constants, st):
    """The target network after its update: the network itself (tau = 1, DQN's copy), else tau of the way to it."""
    if c.tau == 1.0:
        return st["params"]
    return jax.tree_util.tree_map(lambda p, t: (c.tau * p + (1.0 - c.tau) * t).astype(t.dtype), st["params"],
                                  st["target"])


# ---- the session loop: episodes of N steps, every session of the block at once ---------------------------------
def episodes_program(shape: Constants):
    """A jitted run(states, e0, e1, outputs, s0, P, actions, numbers) of episodes e0 .. e1 - 1 for a block of
    sessions (states batched on their first axis); returns the states and the per-episode outputs [block, episodes].
    ``shape`` fixes the program (``structure``); the set-up's numbers (``numbers``) are its arguments, so that
    set-ups differing only in them (omega, a gain, the learning rate, ...) share one compiled program."""

    def run(states, e0, e1, out, s0, P, actions, numbers):
        c = dataclasses.replace(shape, **numbers)
        Ps = per_session(P, states["j"].shape[0])

        def one_episode(e, carry):
            states, out = carry
            states = jax.vmap(lambda st, P: reset(c, st, s0, P))(states, Ps)

            def one_step(states, k):
                t = e * c.steps + k  # the session's step: the same in every session of the block
                states = jax.vmap(lambda st, P: act(c, st, k, t, P, actions))(states, Ps)
                states = jax.lax.cond((t + 1 >= c.learning_starts) & ((t + 1) % c.train_every == 0),
                                      jax.vmap(lambda st: update(c, st)), lambda st: st, states)
                states = jax.lax.cond((t + 1) % c.target_period == 0, lambda st: {**st, "target": towards(c, st)},
                                      lambda st: st, states)
                return states, None

            states, _ = jax.lax.scan(one_step, states, jnp.arange(c.steps, dtype=jnp.int64))
            k_g = states["last_out"] + 1
            goal = (k_g <= c.n_minus) & ~states["dead"]
            out = {"j": out["j"].at[:, e].set(states["j"]),
                   "tutor_fraction": out["tutor_fraction"].at[:, e].set(states["tutor_steps"] / states["taken"]),
                   "goal": out["goal"].at[:, e].set(goal),
                   "settling": out["settling"].at[:, e].set(jnp.where(goal, k_g, -1))}
            return states, out

        return jax.lax.fori_loop(e0, e1, one_episode, (states, out))

    return jax.jit(run)


def per_session(P, n: int):
    """The plant's parameters once per session, as an array of their own. XLA computes a vectorised division by a
    broadcast value (a bound shared by the block) as a multiplication by its reciprocal, one ulp off x / bound in
    about a tenth of the cases (measured); divided by an array of the same shape it divides. The barrier keeps XLA
    from seeing the copies as the broadcast they are."""
    return jax.lax.optimization_barrier(jnp.broadcast_to(P, (n, P.shape[0])))


# the numbers of a set-up: arguments of its compiled programs, not constants in them, so that set-ups differing
# only in them (the scheme, the reward, the tutor, omega, a gain, the schedule, ...) share one compiled program
CHOICES = ("scheme", "reward", "tutor", "n_minus", "train_every", "learning_starts", "target_period")  # int64
FLAGS = ("continuous_tutor", "pumped")
NETWORK_NUMBERS = ("gamma", "learning_rate", "max_grad_norm", "huber_delta")  # they meet float32: float32 too
NUMBERS = (*CHOICES, *FLAGS, *NETWORK_NUMBERS, "eps_start", "eps_end", "decay_steps", "eps_c", "beta", "threshold",
           "eta", "velocity_weight", "torque_weight", "prize", "prize_radius", "k", "switch_angle", "pump_gain",
           "model", "action_bound")


def structure(c: Constants) -> Constants:
    """What the compiled program depends on: c without its numbers (the key of the programs made): the plant, the
    sizes of the network, the buffer and the batch, the episodes and their steps."""
    return dataclasses.replace(c, **{n: None for n in NUMBERS})


def numbers(c: Constants) -> dict:
    def typed(n):
        dtype = jnp.int64 if n in CHOICES else jnp.bool_ if n in FLAGS else jnp.float32 if n in NETWORK_NUMBERS \
            else jnp.float64
        return jnp.asarray(getattr(c, n), dtype)

    return {n: typed(n) for n in NUMBERS}


_PROGRAMS: dict = {}


def program(c: Constants):
    """The compiled session loop of c's structure, made once per process (and kept on disk by JAX's cache)."""
    shape = structure(c)
    if shape not in _PROGRAMS:
        _PROGRAMS[shape] = episodes_program(shape)
    return _PROGRAMS[shape]


_INITIAL: dict = {}


def initial_states(c: Constants):
    """A jitted states(keys, s0, numbers) of a block's sessions (run op by op, the first one took 3 s)."""
    shape = structure(c)
    if shape not in _INITIAL:
        _INITIAL[shape] = jax.jit(jax.vmap(
            lambda k, s0, values: initial_state(dataclasses.replace(shape, **values), k, s0), in_axes=(0, None, None)))
    return _INITIAL[shape]


def session_key(seed: int, session: int):
    """Session s's key, from the stream the tabular sessions draw from (SeedSequence([seed, s]))."""
    words = np.random.SeedSequence([seed, session]).generate_state(2, dtype=np.uint32)
    return jax.random.wrap_key_data(jnp.asarray(words, dtype=jnp.uint32), impl="threefry2x32")


@dataclass
class Trained:
    j: np.ndarray  # [sessions, episodes]
    tutor_fraction: np.ndarray
    goal: np.ndarray
    settling: np.ndarray
    params: list  # one parameter vector (float32, flat) per session
    unravel: object  # flat vector -> the network's parameters


def train(setup, seed: int, sessions: list[int], progress=None) -> Trained:
    """Train the given sessions of a set-up, in blocks of BLOCK (the last padded): progress(n) after every chunk
    of episodes with the number of session-episodes done."""
    c = constants(setup)
    run, values = program(c), numbers(c)
    s0 = jnp.asarray((*setup.plant.initial, 0.0, 0.0, 0.0)[:4], jnp.float64)
    P = jnp.asarray(plant_vector(setup), jnp.float64)
    actions = jnp.asarray(setup.grid.actions, jnp.float64)
    out = {f: [] for f in ("j", "tutor_fraction", "goal", "settling")}
    params, unravel = [], None
    chunk = c.episodes if progress is None else max(1, c.episodes // 20)
    for first in range(0, len(sessions), BLOCK):
        block = sessions[first:first + BLOCK]
        padded = block + [block[-1]] * (BLOCK - len(block))  # the padding's results are dropped
        keys = jnp.stack([session_key(seed, s) for s in padded])
        states = initial_states(c)(keys, s0, values)
        o = {"j": jnp.zeros((BLOCK, c.episodes)), "tutor_fraction": jnp.zeros((BLOCK, c.episodes)),
             "goal": jnp.zeros((BLOCK, c.episodes), jnp.bool_), "settling": jnp.zeros((BLOCK, c.episodes), jnp.int64)}
        for e0 in range(0, c.episodes, chunk):
            e1 = min(e0 + chunk, c.episodes)
            states, o = run(states, jnp.int64(e0), jnp.int64(e1), o, s0, P, actions, values)
            if progress is not None:
                jax.block_until_ready(o)
                progress(len(block) * (e1 - e0))
        for f in out:
            out[f].append(np.asarray(o[f])[:len(block)])
        for b in range(len(block)):
            flat, unravel = ravel_pytree(jax.tree_util.tree_map(lambda x, b=b: x[b], states["params"]))
            params.append(np.asarray(flat))
    return Trained(*(np.concatenate(out[f]) for f in out), params, unravel)


def plant_vector(setup) -> np.ndarray:
    """The plant's parameters in the kernel's order (kernel.PLANT_PARAMS), padded as kernel.pack_plant pads."""
    from .kernel import pack_plant

    return pack_plant(setup.plant.name, setup.plant.kernel_params())


# ---- the greedy evaluation -----------------------------------------------------------------------------------------
def evaluation_program(c, perturbed: tuple):
    """A jitted rollouts(params, rows, P, actions) -> (norms [rows, N + 1], trajectory of row 0 [N + 1, d + 1]) of
    the greedy policy argmax_u Q(x, u) (no exploration, no tutor) from each row (perturbed constants, then the
    initial state); a norm is inf after a termination. c: what it reads (plant, ndims, steps), the same for every
    scheme and tutor of a plant."""

    def rollout(params, row, P, actions):
        P = P.at[jnp.array(perturbed)].set(row[:len(perturbed)])
        s = jnp.zeros(4, jnp.float64).at[:c.ndims].set(row[len(perturbed):])
        o = observe(c.plant, s)

        def one_step(carry, _):
            s, dead = carry
            o = observe(c.plant, s)
            a = jnp.argmax(q_values(params, features(c.plant, o, P)))
            u = actions[a]
            s_new = pendulum_step(s, u, P) if c.plant == codes.PLANTS["pendulum"] else cartpole_step(s, u, P)
            dead_new = dead | terminal(c.plant, s_new, P)
            o_new = observe(c.plant, s_new)
            n = jnp.where(dead_new, jnp.inf, norm(c.plant, o_new, P))
            row_out = jnp.where(dead, jnp.nan, jnp.concatenate([o[:c.ndims], u[None]]))
            return (jnp.where(dead, s, s_new), dead_new), (n, row_out, jnp.where(dead_new, jnp.nan, o_new[:c.ndims]))

        (s_end, dead), (norms, rows, last) = jax.lax.scan(one_step, (s, jnp.bool_(False)), None, length=c.steps)
        norms = jnp.concatenate([norm(c.plant, o, P)[None], norms])
        final = jnp.concatenate([last[-1], jnp.array([jnp.nan])])
        return norms, jnp.concatenate([rows, final[None]])

    vmapped = jax.vmap(rollout, in_axes=(None, 0, 0, None))
    return jax.jit(lambda params, rows, P, actions: vmapped(params, rows, per_session(P, rows.shape[0]), actions))


def rollouts(setup, params_flat: np.ndarray, unravel, rows: np.ndarray, trajectory: bool = True):
    """Greedy rollouts of one session's network from each row: (k_g, e_g / x_max, goal, trajectory of row 0),
    as evaluation.rollouts gives for a Q-table (the settling step and error by kernel.settle)."""
    from . import kernel

    c = constants(setup)
    shape = Evaluated(c.plant, c.ndims, c.steps)
    key = (shape, setup.plant.perturbed)
    if key not in _EVALUATIONS:
        params_index = kernel.PLANT_PARAMS[setup.plant.name]
        _EVALUATIONS[key] = evaluation_program(shape, tuple(params_index.index(n) for n in setup.plant.perturbed))
    params = unravel(jnp.asarray(params_flat))
    norms, traj = _EVALUATIONS[key](params, jnp.asarray(rows, jnp.float64), jnp.asarray(plant_vector(setup)),
                                    jnp.asarray(setup.grid.actions, jnp.float64))
    norms = np.asarray(norms)
    n = rows.shape[0]
    k_g, e_g, goal = np.empty(n, dtype=np.int64), np.empty(n), np.empty(n, dtype=np.bool_)
    for i in range(n):
        kernel.settle(norms[i], c.eta, c.n_minus, i, k_g, e_g, goal)
    return k_g, e_g / setup.plant.x_max, goal, (np.asarray(traj[0]) if trajectory else None)


_EVALUATIONS: dict = {}


@dataclass(frozen=True)
class Evaluated:
    """What the greedy evaluation's program depends on."""

    plant: int
    ndims: int
    steps: int
