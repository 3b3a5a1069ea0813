"""Metrics on hand-built trajectories and episode sequences whose answers are worked out by hand."""

import math
import subprocess
import sys

import numpy as np

from ctrl_exp import metrics

ETA = 0.5


def test_settling_step_and_error_by_hand():
    # k:      0    1    2    3    4    5
    norms = [3.0, 1.0, 0.4, 0.6, 0.3, 0.2]
    assert metrics.settling_step(norms, ETA, n_minus=4) == 4  # 0.6 at k=3 is the last excursion
    assert metrics.steady_state_error(norms, 4) == (0.3 + 0.2) / 2
    assert metrics.settling_step(norms, ETA, n_minus=3) is None  # would need k_bar <= 3
    assert math.isnan(metrics.steady_state_error(norms, None))
    assert metrics.settling_step([0.1, 0.2, 0.5], ETA, n_minus=0) == 0  # within eta from the start (<= eta)
    assert metrics.settling_step([0.1, 0.2, 0.51], ETA, n_minus=2) is None  # the last state is outside


def test_terminal_episode_by_hand():
    goal = np.zeros(100, bool)
    goal[10:40] = True  # 30 in a row: not enough
    goal[50:81] = True  # episodes 51 ... 81 (1-based): 31 in a row
    assert metrics.terminal_episode(goal) == 81
    assert metrics.terminal_episode(np.ones(31, bool)) == 31
    assert metrics.terminal_episode(np.ones(30, bool)) is None  # censored
    assert metrics.terminal_episode(goal[:80]) is None


def test_learning_metrics_with_and_without_censoring():
    j = np.arange(1.0, 101.0)  # J_e = e
    goal = np.zeros(100, bool)
    goal[59:] = True  # episodes 60 ... 100: E_t = 90
    m = metrics.learning_metrics(j, goal)
    assert m["E_t"] == 90 and not m["censored"]
    assert m["J_avg"] == 50.5 and m["J_avg_t"] == np.mean(np.arange(90.0, 101.0)) == 95.0
    m = metrics.learning_metrics(j, np.zeros(100, bool))
    assert m["censored"] and math.isnan(m["E_t"]) and math.isnan(m["J_avg_t"]) and m["J_avg"] == 50.5


def test_kernel_goal_flags_agree_with_metrics():
    """The kernel's per-episode goal and settling step, recomputed from the greedy rollout's norms."""
    from ctrl_exp.agents import Setup, train
    from ctrl_exp.plants.pendulum import Pendulum
    setup = Setup(agent="pctql", omega=0.9, episodes=20, steps=80, n_minus=50, plant=Pendulum(theta0=0.05))
    out = train(setup, 3, 0)
    assert out.goal.any()
    assert np.array_equal(out.settling >= 0, out.goal) and (out.settling[out.goal] <= 50).all()


def test_second_process_loads_the_compiled_kernel_from_disk():
    """Every plant's compiled session and rollouts (closures of the plant's code) come from the cache."""
    code = ("import numpy as np; from ctrl_exp.agents import Setup, train; from ctrl_exp import kernel;"
            "from ctrl_exp.plants import CartPole; from ctrl_exp.grid import Grid;"
            "from ctrl_exp.evaluation import nominal_setup, rollouts;"
            "cp = CartPole(); small = dict(episodes=2, steps=5, n_minus=2);"
            "setups = [Setup(**small), Setup(plant=cp, grid=Grid.of(cp), k=(0.0,) * 4, **small)];"
            "[rollouts(s, train(s, 0, 0).q, nominal_setup(s)) for s in setups];"
            "fs = [*kernel.TRAIN_SESSION.values(), *kernel.ROLLOUTS.values()];"
            "print(*(sum(sum(getattr(f.stats, k).values()) for f in fs) for k in ('cache_hits', 'cache_misses')))")
    for _ in range(2):  # the first run may have to compile and write the cache
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    hits, misses = map(int, out.split())
    assert hits >= 4 and misses == 0
