"""Speed of one paper-size session (E = 10000, N = 400, pCTQL, distance reward) against a plain-Python
Q-learning loop over gymnasium's Pendulum-v1 with the same grid (the way such papers' code is written).

    python benchmarks/bench_session.py [--repeats 5] [--python-episodes 20] [--baseline DIR]

Prints ns per step for both, the medians over repeats, and the ratio; then the learners (SARSA, Expected
SARSA) and the energy tutor beside the linear one (CTQL, which asks its tutor most); then a cart-pole session
beside a plain-Python loop over gymnasium's CartPole-v1 with the same grid. With --baseline DIR (a
checkout of an earlier commit, e.g. ``git worktree add /tmp/before <commit>``) the same paper-size session
of that code is timed in turn with this one, A B A B, and the ratio of medians printed. Runs on one core.
"""

import argparse
import math
import os
import statistics
import subprocess
import sys
import time

import gymnasium as gym
import numpy as np

from ctrl_exp.agents import Reward, Setup, train
from ctrl_exp.grid import Grid
from ctrl_exp.plants import CartPole


def plain_python_ql(episodes: int, steps: int, seed: int = 0) -> float:
    """Seconds for a textbook tabular Q-learning loop over gymnasium's Pendulum-v1."""
    g = Grid.paper()
    env = gym.make("Pendulum-v1", max_episode_steps=steps).unwrapped
    q = np.zeros((math.prod(g.shape[:-1]), g.shape[-1]))
    rng = np.random.default_rng(seed)

    def obs_cell(obs):
        return g.cell((math.atan2(obs[1], obs[0]), obs[2]))

    start = time.perf_counter()
    for e in range(episodes):
        alpha = (1 + e / 1000) ** -0.5
        obs, _ = env.reset(seed=seed + e)
        env.state = np.array([math.pi, 0.0])
        obs = env._get_obs()
        s = obs_cell(obs)
        for _ in range(steps):
            a = int(rng.integers(25)) if rng.random() < 0.03 else int(np.argmax(q[s]))
            obs, r, _, _, _ = env.step(np.array([g.actions[a]]))
            s2 = obs_cell(obs)
            q[s][a] = (1 - alpha) * q[s][a] + alpha * (r + 0.97 * q[s2].max())
            s = s2
    return time.perf_counter() - start


def plain_python_cartpole(episodes: int, seed: int = 0) -> tuple[float, int]:
    """Seconds and steps for a textbook tabular Q-learning loop over gymnasium's CartPole-v1, the same grid."""
    p = CartPole()
    g = Grid.of(p)
    env = gym.make("CartPole-v1").unwrapped
    q = np.zeros((math.prod(g.shape[:-1]), 2))
    rng = np.random.default_rng(seed)
    steps = 0
    start = time.perf_counter()
    for e in range(episodes):
        alpha = (1 + e / 1000) ** -0.5
        env.reset(seed=seed + e)
        env.state = np.array(p.initial)
        s = g.cell(env.state)
        for _ in range(500):
            a = int(rng.integers(2)) if rng.random() < 0.03 else int(np.argmax(q[s]))
            _, r, terminated, _, _ = env.step(a)
            s2 = g.cell(env.state)
            q[s, a] = (1 - alpha) * q[s, a] + alpha * (r + (0.0 if terminated else 0.99 * q[s2].max()))
            s = s2
            steps += 1
            if terminated:
                break
    return time.perf_counter() - start, steps


def cartpole_session(episodes: int, session: int) -> tuple[float, int]:
    """Seconds and steps of one compiled QL session on the cart-pole (gym reward: J is the steps taken)."""
    p = CartPole()
    setup = Setup(agent="ql", reward=Reward("gym"), plant=p, grid=Grid.of(p), k=(0.0,) * 4, episodes=episodes,
                  steps=500, n_minus=300, gamma=0.99, eta_fraction=0.25)
    t = time.perf_counter()
    out = train(setup, 0, session)
    return time.perf_counter() - t, int(out.j.sum())


BASELINE = """
import sys, time
sys.path.insert(0, sys.argv[1])
from ctrl_exp.agents import Setup, train
setup = Setup(agent="pctql", omega=0.01, episodes=10000, steps=400)
train(Setup(episodes=2, steps=10, n_minus=5), 0, 0)
t = time.perf_counter(); train(setup, 0, int(sys.argv[2])); print(time.perf_counter() - t)
"""


def timed(setup, session: int) -> float:
    t = time.perf_counter()
    train(setup, 0, session)
    return time.perf_counter() - t


def per_step(setup, repeats: int) -> float:
    train(Setup(episodes=2, steps=10, n_minus=5, learner=setup.learner, tutor=setup.tutor, agent=setup.agent),
          0, 0)
    return statistics.median(timed(setup, i) for i in range(repeats)) / (setup.episodes * setup.steps) * 1e9


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--python-episodes", type=int, default=20)
    ap.add_argument("--baseline", help="a checkout of an earlier commit to time beside this code")
    args = ap.parse_args()
    setup = Setup(agent="pctql", omega=0.01, episodes=10000, steps=400)
    train(Setup(episodes=2, steps=10, n_minus=5), 0, 0)  # load the compiled kernel from the cache
    fast = []
    for i in range(args.repeats):
        t = time.perf_counter()
        train(setup, 0, i)
        fast.append(time.perf_counter() - t)
    slow = [plain_python_ql(args.python_episodes, 400, seed=i) for i in range(max(1, args.repeats // 2))]
    fast_ns = statistics.median(fast) / (10000 * 400) * 1e9
    slow_ns = statistics.median(slow) / (args.python_episodes * 400) * 1e9
    print(f"compiled session (E=10000, N=400, pCTQL, distance): median {statistics.median(fast):.3f} s "
          f"over {len(fast)} runs = {fast_ns:.1f} ns/step")
    print(f"plain-Python loop over gymnasium Pendulum-v1: median {slow_ns:.0f} ns/step "
          f"({args.python_episodes} episodes x 400 steps, {len(slow)} runs)")
    print(f"speed-up per step: {slow_ns / fast_ns:.0f}x")
    for learner in ("q", "sarsa", "expected_sarsa"):
        ns = per_step(Setup(agent="pctql", omega=0.01, learner=learner, episodes=10000, steps=400), args.repeats)
        print(f"learner {learner:<15} pCTQL omega=0.01, distance: {ns:.1f} ns/step")
    linear = per_step(Setup(agent="ctql", episodes=10000, steps=400), args.repeats)
    energy = per_step(Setup(agent="ctql", tutor="energy", episodes=10000, steps=400), args.repeats)
    print(f"CTQL, linear tutor: {linear:.1f} ns/step; energy tutor: {energy:.1f} ns/step "
          f"({100 * (energy / linear - 1):+.1f}%)")
    cartpole_session(5, 0)
    runs = [cartpole_session(10000, i) for i in range(args.repeats)]
    cp_ns = statistics.median(t / n for t, n in runs) * 1e9
    plain = [plain_python_cartpole(args.python_episodes * 10, seed=i) for i in range(max(1, args.repeats // 2))]
    plain_ns = statistics.median(t / n for t, n in plain) * 1e9
    print(f"cart-pole, compiled QL session (E=10000, N<=500, gym reward, {runs[0][1]} steps): "
          f"median {cp_ns:.1f} ns/step")
    print(f"cart-pole, plain-Python QL loop over gymnasium CartPole-v1 (same grid, {plain[0][1]} steps): "
          f"median {plain_ns:.0f} ns/step; speed-up {plain_ns / cp_ns:.0f}x (target >= 200x)")
    if args.baseline:
        now, before = [], []
        env = dict(os.environ, NUMBA_CACHE_DIR=os.path.join(args.baseline, ".numba-cache"))
        for i in range(args.repeats):
            now.append(timed(setup, i))
            out = subprocess.run([sys.executable, "-c", BASELINE, args.baseline, str(i)], capture_output=True,
                                 text=True, check=True, env=env).stdout
            before.append(float(out.split()[-1]))
        a, b = statistics.median(now), statistics.median(before)
        print(f"paper-size session, this code {a:.3f} s vs {args.baseline} {b:.3f} s (medians of {args.repeats}, "
              f"in turn): {100 * (a / b - 1):+.1f}%")


if __name__ == "__main__":
    main()
