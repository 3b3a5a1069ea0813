"""The resources a command needs, estimated before anything is allocated."""

import math

import numpy as np
import pytest

from ctrl_exp import resources
from ctrl_exp.agents import Setup
from ctrl_exp.evaluation import robustness_design
from ctrl_exp.session import run_session

from .helpers import cli


def test_the_estimate_is_the_hand_computed_sum_and_bounds_what_a_session_holds():
    setup = Setup(agent="ctql", episodes=30, steps=50, n_minus=30)
    cells = math.prod(setup.grid.shape)
    assert cells == 38 * 37 * 25  # the paper's table: 38 angle cells x 37 velocities x 25 torques
    e = resources.estimate([setup], sessions=2, design_rows=5, workers=3)
    assert e.q_tables == 2 * 8 * cells
    assert e.rows == 2 * (30 * 64 + 6 * 96 + 51 * 56)
    assert e.design == 2 * 8 * 5 * 4 and e.workers == 3 * 180e6 and e.sessions == 2
    assert e.memory == e.q_tables + e.rows + e.design + e.workers
    out = run_session(setup, 0, 0, robustness_design(5, 2022, setup.plant))
    held = sum(np.asarray(a).nbytes for a in (out.j, out.tutor_fraction, out.goal, out.settling, out.q,
                                               *out.control, out.trajectory))
    assert held <= resources.estimate([setup], 1, 5, workers=0).memory  # an upper estimate of what it holds
    assert (resources.estimate([setup], 1, 5, workers=0) + resources.estimate([setup], 1, 5, workers=0)).q_tables \
        == e.q_tables


def test_a_note_above_a_gigabyte_and_a_refusal_above_the_fraction():
    small = resources.Estimate(1e6, 1e6, 0.0, 0.0, 2e6, 1)
    assert resources.check_memory(small, 0.5) is None
    big = resources.Estimate(2e9, 1e8, 0.0, 0.0, 2.1e9, 10_000)
    note = resources.check_memory(big, 0.5)
    assert note.startswith("note: about 2.0 GiB of memory for 10000 session(s) (Q-tables 1.9 GiB"), note
    with pytest.raises(resources.ConfigError, match="above memory_fraction=1e-06 of this machine's"):
        resources.check_memory(big, 1e-6)
    for bad in (0, 1.5, -1, "half"):
        with pytest.raises(resources.ConfigError, match=f"memory_fraction={bad!r} is not allowed"):
            resources.check_memory(small, bad)


@pytest.mark.parametrize("args,needle", [
    (["robustness.setups=100000000"], "the command needs about 95.7 GiB of memory (Q-tables 2.7 MiB, episodes/rollouts"
                                      "/trajectories 89.4 GiB, robustness designs 6.0 GiB"),
    (["-m", "sessions=3000", "episodes=10", "steps=10", "metrics.n_minus=5", "omega=0.1,0.2,0.3,0.4,0.5,0.6",
      "memory_fraction=0.05"], "the command needs about"),  # six jobs' sessions, held at once by one pool
])
def test_a_command_beyond_memory_is_refused_before_anything_is_made(args, needle, tmp_path):
    res = cli([*args, f"results_dir={tmp_path}/s", f"hydra.sweep.dir={tmp_path}/w", f"hydra.run.dir={tmp_path}/h",
               "progress=false"], cwd=tmp_path, timeout=60)
    assert res.returncode == 2 and "Traceback" not in res.stderr
    line = res.stderr.strip()
    assert "\n" not in line and line.startswith(f"error: {needle}"), line
    assert not (tmp_path / "s").exists() and not (tmp_path / "w").exists()
