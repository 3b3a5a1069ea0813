"""Speed of learner=dqn: S = 10 sessions of one set-up trained at once (one jitted loop, jax.vmap over sessions),
beside a CleanRL-style loop (one session over gymnasium's Pendulum-v1, a jitted action choice and a jitted update
per step, the replay buffer in numpy) with the same network, update, batch and schedule, timed in the same run.

    python benchmarks/bench_dqn.py [--steps 50000] [--loop-steps 10000] [--repeats 3]

Prints, per repeat, the batched run's wall time for 10 sessions of --steps steps in a fresh process (Python, JAX
and the compilation included; ctrl-exp's compilation cache off, so it compiles), its microseconds per session-step,
and the loop's microseconds per step; then the medians and the ratio. Targets (docs/dqn.md): at least 10x per
session-step, and 10 sessions of 50,000 steps in at most 2 minutes on the 2 cores.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time

BATCHED = """
import sys, time
start = time.perf_counter()
from ctrl_exp.agents import Reward, Setup
from ctrl_exp import dqn_train
episodes = int(sys.argv[1]) // 200
setup = Setup(agent="ql", learner="dqn", episodes=episodes, steps=200, n_minus=150, reward=Reward(name="gym"))
trained = dqn_train.train(setup, 0, list(range(10)))
print(time.perf_counter() - start, trained.j[:, -10:].mean())
"""


def batched(steps: int) -> tuple[float, float]:
    """Seconds for 10 sessions of ``steps`` steps in a fresh process (its compilation uncached), and their last ten
    episodes' mean J."""
    env = {**os.environ, "CTRL_EXP_CACHE_DIR": tempfile.mkdtemp()}  # JAX's compilation cache: empty
    out = subprocess.run([sys.executable, "-c", BATCHED, str(steps)], capture_output=True, text=True, env=env,
                         check=True).stdout.split()
    return float(out[0]), float(out[1])


def cleanrl_loop(steps: int) -> float:
    """Microseconds per step of a CleanRL-style DQN loop over gymnasium's Pendulum-v1 (the paper's 25 torques), with
    ctrl-exp's network, loss, optimiser and schedule (learner=dqn's defaults); the jitted functions compiled before
    the clock starts."""
    import gymnasium as gym
    import jax
    import jax.numpy as jnp
    import numpy as np
    import optax

    from ctrl_exp import dqn_train
    from ctrl_exp.agents import Reward, Setup

    setup = Setup(agent="ql", learner="dqn", episodes=steps // 200, steps=200, n_minus=150, reward=Reward(name="gym"))
    c = dqn_train.constants(setup)
    actions = setup.grid.actions
    params = dqn_train.init_network(jax.random.key(0), c.sizes)
    target = params
    tx = dqn_train.optimiser(c)
    opt = tx.init(params)

    @jax.jit
    def greedy(params, x):
        return jnp.argmax(dqn_train.q_values(params, x))

    @jax.jit
    def train_step(params, target, opt, obs, a, r, nxt, term):
        y = r + jnp.where(term, 0.0, c.gamma * dqn_train.q_values(target, nxt).max(axis=1)).astype(jnp.float32)

        def loss(p):
            q = jnp.take_along_axis(dqn_train.q_values(p, obs), a[:, None], axis=1)[:, 0]
            return optax.huber_loss(q, y, delta=c.huber_delta).mean()

        updates, opt = tx.update(jax.grad(loss)(params), opt, params)
        return optax.apply_updates(params, updates), opt

    n = c.buffer
    buf = {"obs": np.zeros((n, 3), np.float32), "next": np.zeros((n, 3), np.float32), "a": np.zeros(n, np.int32),
           "r": np.zeros(n, np.float32), "term": np.zeros(n, bool)}
    rng = np.random.default_rng(0)
    env = gym.make("Pendulum-v1").unwrapped
    obs, _ = env.reset(seed=0)
    i = 0
    x = jnp.zeros(3, jnp.float32)
    greedy(params, x)  # compiled before the clock
    train_step(params, target, opt, buf["obs"][:c.batch], buf["a"][:c.batch], buf["r"][:c.batch],
               buf["next"][:c.batch], buf["term"][:c.batch])
    start = time.perf_counter()
    for t in range(steps):
        if t % 200 == 0:
            env.state = np.array([np.pi, 0.0])
            obs = env._get_obs()
        x = np.array([obs[0], obs[1], obs[2] / 8.0], np.float32)
        eps = max(c.eps_end, c.eps_start + (c.eps_end - c.eps_start) * t / c.decay_steps)
        a = int(rng.random() * len(actions)) if rng.random() < eps else int(greedy(params, x))
        obs, r, terminated, _, _ = env.step(np.array([actions[a]]))
        buf["obs"][i % n], buf["a"][i % n], buf["r"][i % n] = x, a, r
        buf["next"][i % n], buf["term"][i % n] = np.array([obs[0], obs[1], obs[2] / 8.0], np.float32), terminated
        i += 1
        if t + 1 >= c.learning_starts and (t + 1) % c.train_every == 0:
            idx = rng.integers(0, min(i, n), c.batch)
            params, opt = train_step(params, target, opt, buf["obs"][idx], buf["a"][idx], buf["r"][idx],
                                     buf["next"][idx], buf["term"][idx])
        if (t + 1) % c.target_period == 0:
            target = params
    jax.block_until_ready(params)
    return (time.perf_counter() - start) / steps * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=50_000, help="steps per batched session (a multiple of 200)")
    ap.add_argument("--loop-steps", type=int, default=10_000, help="steps of the CleanRL-style loop")
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    walls, per_batched, per_loop = [], [], []
    for r in range(a.repeats):
        wall, j = batched(a.steps)
        loop = cleanrl_loop(a.loop_steps)
        walls.append(wall)
        per_batched.append(wall / (10 * a.steps) * 1e6)
        per_loop.append(loop)
        print(f"repeat {r + 1}: batched 10 x {a.steps} steps {wall:.1f} s wall (fresh process, compilation included), "
              f"{per_batched[-1]:.1f} us per session-step, last-10-episode J {j:.0f}; CleanRL-style loop "
              f"{loop:.0f} us per step", flush=True)
    b, loop = statistics.median(per_batched), statistics.median(per_loop)
    print(f"median: batched {statistics.median(walls):.1f} s for 10 sessions x {a.steps} steps (target <= 120 s), "
          f"{b:.1f} us per session-step; loop {loop:.0f} us per step; {loop / b:.1f}x per session-step "
          "(target >= 10x)")


if __name__ == "__main__":
    main()
