import hashlib
import subprocess
import sys
from pathlib import Path

from . import zygote

ROOT = Path(__file__).resolve().parent.parent
TINY = ["sessions=2", "episodes=30", "steps=50", "metrics.n_minus=30", "robustness.setups=5", "progress=false"]


def cli(args, cwd, module="ctrl_exp", timeout=240, **kw):
    """``python -m <module> <args>`` in cwd: its exit status and what it printed. A process of its own, forked from
    one that has imported the command line already (tests/zygote.py) unless it must start fresh."""
    env = zygote.command_env(HYDRA_FULL_ERROR="0")
    if not kw:
        done = zygote.run(args, cwd, env, module, timeout)
        if done is not None:
            return done
    return subprocess.run([sys.executable, "-m", module, *args], cwd=cwd, capture_output=True, text=True,
                          timeout=timeout, env=env, **kw)


def in_process(entry, args, cwd, monkeypatch, prog="ctrl-exp") -> subprocess.CompletedProcess:
    """A command line's entry point (ctrl_exp.__main__.cli, ctrl_exp.report.main) called in this process with args,
    in cwd: its exit status and what it printed, as ``cli`` gives them. For refusals, which end before anything
    runs: a process start costs the suite about a second each; each command keeps one test in its own process."""
    import contextlib
    import io
    import signal

    # Hydra's job logging would reconfigure this process's loggers, pytest's own among them: left to the process tests
    args = [*args, "hydra/job_logging=none", "hydra/hydra_logging=none"]
    monkeypatch.setattr(sys, "argv", [prog, *args])
    monkeypatch.chdir(cwd)
    monkeypatch.setenv("HYDRA_FULL_ERROR", "0")
    out, err, code = io.StringIO(), io.StringIO(), 0
    handler = signal.getsignal(signal.SIGTERM)
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            entry()
    except SystemExit as stop:
        code = stop.code if isinstance(stop.code, int) else (0 if stop.code is None else 1)
    finally:
        signal.signal(signal.SIGTERM, handler)
    return subprocess.CompletedProcess([prog, *args], code, out.getvalue(), err.getvalue())


def run_in_process(args) -> None:
    """What the command line runs after its preflight, for one job of these overrides, in this process (the kernel
    compiled once for all the tests of a worker)."""
    from hydra import compose, initialize_config_dir

    from ctrl_exp.config import CONF_DIR
    from ctrl_exp.runner import run

    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        run(compose(config_name="config", overrides=list(args)), overrides=list(args))


def store_digest(results_dir) -> dict:
    """Every file's hash by its path in its set-up folder (session parts included), meta.json included: what changes
    from run to run (timings, host, workers, git commit) is in the store's hidden .provenance/ folder, left out like
    the other hidden entries."""
    out = {}
    for d in sorted(Path(results_dir).iterdir()):
        if d.name.startswith("."):
            continue
        out[d.name] = {str(f.relative_to(d)): hashlib.sha256(f.read_bytes()).hexdigest()
                       for f in sorted(d.rglob("*")) if f.is_file()} if d.is_dir() else "a file"
    return out


def part_table(setup_dir, name: str):
    """A part table of every stored session of a set-up, as one pandas frame (the rows the runner writes)."""
    from ctrl_exp import store

    return store.read_sessions(setup_dir, name, store.stored_sessions(setup_dir)).to_pandas()


def synthetic_store(results_dir, specs, episodes=40, steps=50, sessions=None, reached=True):
    """A store written by hand, for tests of the report: each spec is (agent, reward, omega, J, goal)
    with J and goal arrays of shape (sessions, episodes); the control rollouts reach the goal at
    k_g = 10 + session with e_g / x_max = 0.01 (session + 1), or (reached=False) never."""
    import time as _time

    import numpy as np

    from ctrl_exp import identity, store
    from ctrl_exp.agents import Reward, Setup
    from ctrl_exp.config import Options
    from ctrl_exp.runner import meta_for, part_tables, tutor_table
    from ctrl_exp.session import SessionOutput

    results_dir = store.prepare(results_dir)
    for agent, reward, omega, j, goal in specs:
        j, goal = np.asarray(j, float), np.asarray(goal, bool)
        s_count = j.shape[0]
        setup = Setup(agent=agent, omega=omega, reward=Reward(reward), episodes=j.shape[1], steps=steps,
                      n_minus=steps - 10)
        opts = Options(sessions=s_count, seed=0, robustness_setups=0, robustness_seed=0, perturbation=0.05)
        outs = []
        for s in range(s_count):
            traj = np.zeros((steps + 1, 3))
            outs.append(SessionOutput(s, j[s], np.zeros(j.shape[1]), goal[s], np.where(goal[s], 5, -1),
                                      np.zeros(setup.grid.shape),
                                      (np.array([10 + s]), np.array([0.01 * (s + 1)]), np.array([True])) if reached
                                      else (np.array([-1]), np.array([np.nan]), np.array([False])),
                                      traj, 0.0))
        k = identity.key(setup, identity.of(setup, 0, opts.robustness))
        design = np.empty((0, 4))
        store.write_setup(results_dir, k, {"agent": agent}, tutor_table(setup, design),
                          {o.session: (part_tables(setup, o, design), o.q) for o in outs},
                          meta_for(setup, k, opts, outs, _time.time(), 1), replace=False)
    return results_dir


def assert_kernel_equals_reference(setup, seed: int, session: int):
    """One session of the compiled kernel against the plain-Python reference (tests/reference.py): every
    episode's (J, tutor fraction, goal, settling step) and the final Q-table (unvisited cells keep q_init) equal
    bit for bit. Returns the kernel's Session and the reference's Q-table."""
    import numpy as np

    from ctrl_exp.agents import session_rng, train

    from . import reference

    fast = train(setup, seed, session)
    episodes, rows = reference.session(setup, session_rng(seed, session))
    assert [tuple(e) for e in episodes] == list(zip(fast.j, fast.tutor_fraction, fast.goal, fast.settling))
    q_ref = np.full(fast.q.shape, float(setup.q_init))
    for key, row in rows.items():
        q_ref[key] = row
    assert np.array_equal(fast.q, q_ref)
    return fast, q_ref


def own_lines(stderr: str) -> list[str]:
    """A command's stderr without Hydra's own log lines (a multirun's "[...][HYDRA] #3 : ..."), which go there so
    that stdout holds the result lines alone: what the command itself said, line by line."""
    return [line for line in stderr.splitlines() if line.strip() and "][HYDRA] " not in line]
