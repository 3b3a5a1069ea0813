"""hydra/launcher=cores (hydra_plugins/ctrl_exp_launcher): one pool of sessions for every job of a multirun, started
as the work pays for and queued by the preflight; the joblib launcher's bits; Ctrl-C and refusals leave no worker."""

import os
import re

import pytest
from hydra import initialize_config_dir
from omegaconf import OmegaConf

from ctrl_exp.config import CONF_DIR

from .helpers import TINY, cli, own_lines, store_digest

_EVENTS = r"""
import json, os, sys
import ctrl_exp.__main__ as app
from ctrl_exp import pool, preflight
events = []
def logged(cls, name, event):
    f = getattr(cls, name)
    def wrapped(self, *a, **k):
        events.append(event)
        return f(self, *a, **k)
    setattr(cls, name, wrapped)
logged(preflight.Validator, "__call__", "check")
logged(pool.SessionPool, "__init__", "pool")
logged(pool.SessionPool, "submit", "queue")
logged(pool.SessionPool, "take", "take")
sizes = []  # each pool's workers, in the order the pools start
start = pool.SessionPool.__init__
def sized(self, workers, warm_up=None):
    sizes.append(workers)
    start(self, workers, warm_up)
pool.SessionPool.__init__ = sized
if "WORKER_START_SECONDS" in os.environ:  # the span of estimated computing that pays for a worker
    pool.WORKER_START_SECONDS = float(os.environ["WORKER_START_SECONDS"])
sys.argv = ["ctrl_exp", *sys.argv[1:]]
try:
    app.cli()
finally:
    with open(os.environ["EVENTS"], "w") as f:
        json.dump(events, f)
    if "SIZES" in os.environ:
        with open(os.environ["SIZES"], "w") as f:
            json.dump(sizes, f)
"""


def _pools(tmp_path, args: list[str], **env) -> tuple[list[int], str]:
    """The workers of each pool a command starts (through the _EVENTS script), and its output."""
    import json
    import os
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", _EVENTS, *args, f"hydra.sweep.dir={tmp_path}/s",
                          f"hydra.run.dir={tmp_path}/run"], cwd=tmp_path, capture_output=True, text=True, timeout=240,
                         env=dict(os.environ, EVENTS=str(tmp_path / "events.json"), SIZES=str(tmp_path / "sizes.json"),
                                  **env))
    assert out.returncode == 0, out.stderr
    return json.loads((tmp_path / "sizes.json").read_text()), out.stdout + out.stderr


def test_workers_are_started_as_the_work_pays_for(tmp_path):
    """Hand-computed cases of pool.worth and runner.estimated_seconds: a worker per WORKER_START_SECONDS of estimated
    computing, at least one, at most one per session and the most allowed; every learning and rollout step counted."""
    from hydra import compose

    from ctrl_exp import pool
    from ctrl_exp.runner import draft, estimated_seconds, sessions_to_compute, workers_for

    assert pool.worth(2, 13, 0.0001) == 1  # tiny: one worker
    assert pool.worth(2, 130, 36.0) == 2  # the paper grid: every core
    assert pool.worth(8, 3, 100.0) == 3  # no more than sessions
    assert pool.worth(8, 40, 2.5) == 2  # one per second of computing
    assert pool.worth(1, 40, 100.0) == 1
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        sizes = ["sessions=3", "episodes=20", "steps=50", "metrics.n_minus=30", "robustness.setups=4",
                 f"results_dir={tmp_path}/r"]
        tutored = draft(compose("config", ["agent=ctql", "baseline=false", *sizes]))
        with_baseline = draft(compose("config", ["agent=ctql", *sizes]))
        alone = draft(compose("config", ["agent=ql", *sizes]))
        paper = draft(compose("config", ["agent=ql", f"results_dir={tmp_path}/r"]))  # 10 x 10000 x 400: ~2.8 s
    # sessions x steps x (episodes + nominal + design rows), and the tutor alone once per tutored set-up
    assert estimated_seconds([tutored]) == pytest.approx((3 * 50 * (20 + 5) + 50 * 5) * 70e-9)
    assert estimated_seconds([alone]) == pytest.approx(3 * 50 * (20 + 5) * 70e-9)
    both = estimated_seconds([tutored]) + estimated_seconds([alone])
    assert estimated_seconds([tutored, alone]) == pytest.approx(both)
    assert estimated_seconds([with_baseline]) == pytest.approx(both)  # CTQL and its QL baseline
    # a set-up in two jobs (their shared baseline; CTQL in a sweep of omega) is computed once: counted once
    assert estimated_seconds([with_baseline, alone]) == pytest.approx(both)
    assert sessions_to_compute([with_baseline, alone, alone]) == sessions_to_compute([with_baseline]) == 6
    assert workers_for([paper], 2, automatic=True) == 2 and workers_for([alone], 2, automatic=True) == 1
    assert workers_for([alone], 5, automatic=False) == 5  # an integer n_jobs / jobs is kept


@pytest.mark.parametrize("args, sizes", [
    ([], [1]),  # n_jobs null: a tiny sweep on one worker
    (["hydra.launcher.n_jobs=-1"], [os.cpu_count()]),
    (["hydra.launcher.n_jobs=3"], [3]),
])
def test_a_tiny_multirun_starts_one_worker_unless_told(tmp_path, args, sizes):
    got, out = _pools(tmp_path, ["-m", "experiment=smoke", *TINY, f"results_dir={tmp_path}/r", *args])
    assert got == sizes
    assert ("session(s) to compute, estimated at" in out) == (args == []), out  # the launcher's log line says why


def test_a_pool_started_for_the_first_job_grows_for_the_others(tmp_path):
    """The workers start after the first job's check, as many as its work times the jobs pays for; when every job's
    work pays for more (a later job is larger), that pool is replaced before anything is queued in it."""
    tiny = [a for a in TINY if not a.startswith(("episodes=", "sessions=", "robustness.setups="))]
    args = ["-m", "agent=ql", *tiny, "sessions=2", "robustness.setups=0", "episodes=2,400", f"results_dir={tmp_path}/r"]
    # the first job's two sessions, twice, are ~1e-5 s; both jobs ~6e-4 s: with 1e-4 s a worker, one early then two
    got, _ = _pools(tmp_path, args, WORKER_START_SECONDS="1e-4")
    assert got == [1, min(2, os.cpu_count())]
    events = __import__("json").loads((tmp_path / "events.json").read_text())
    assert events.count("queue") == 2 and events.count("take") == 2
    assert _pools(tmp_path, [*args, "force=true"])[0] == [1]  # at 1 s a worker: one, from the first check


def test_a_seed_sweeps_jobs_all_count(tmp_path):
    """A seed sweep is one configuration to check and as many jobs to compute: the pool is sized by all of them (each
    job ~2.5e-4 s: with 2e-4 s a worker, one job pays for one and two for two), and the log line counts them all."""
    args = ["-m", "agent=ql", "seed=0,1", *TINY, f"results_dir={tmp_path}/r"]
    got, out = _pools(tmp_path, args, WORKER_START_SECONDS="2e-4")
    assert got == [min(2, os.cpu_count())]
    assert "4 session(s) to compute" in out, out


def test_a_tiny_single_run_computes_in_the_process_unless_told(tmp_path):
    """A single run with jobs null computes tiny sessions in its own process (no worker to start); jobs=2 uses two."""
    base = ["agent=ql", *[a for a in TINY if a != "sessions=2"], "sessions=3", f"results_dir={tmp_path}/r",
            "force=true"]
    assert _pools(tmp_path, base)[0] == []
    assert _pools(tmp_path, [*base, "jobs=2"])[0] == [2]


@pytest.mark.parametrize("args, setups", [([], 5), (["hydra.launcher.n_jobs=1"], 5), (["seed=1,2"], 10),
                                          (["results_dir=r${now:%H%M%S%f}"], 8)])  # a store per job: the
# three tutored jobs' QL baseline in each of their stores
def test_the_preflights_pool_is_the_launchers_and_each_set_up_is_queued_once(tmp_path, args, setups):
    """A cores multirun's sessions are queued by the preflight into the pool the launcher then takes: one pool,
    each set-up queued and taken once (a set-up queued twice, or a second pool, would compute sessions twice)."""
    import json
    import os
    import subprocess
    import sys

    given = [] if any(a.startswith("results_dir=") for a in args) else [f"results_dir={tmp_path}/r"]
    cmd = [sys.executable, "-c", _EVENTS, "-m", "experiment=smoke", *TINY, *given, f"hydra.sweep.dir={tmp_path}/s",
           *args]
    env = dict(os.environ, EVENTS=str(tmp_path / "events.json"))
    out = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=240, env=env)
    assert out.returncode == 0, out.stderr
    events = json.loads((tmp_path / "events.json").read_text())
    assert {e: events.count(e) for e in ("pool", "queue", "take")} == {"pool": 1, "queue": setups, "take": setups}
    if args in ([], ["seed=1,2"]):  # the rerun of a stored multirun queues nothing (n_jobs and a store per job
        # change nothing there: one process start saved each)
        again = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=240, env=env)  # all stored
        assert again.returncode == 0, again.stderr
        assert "queue" not in json.loads((tmp_path / "events.json").read_text())


def test_the_preflight_as_a_function_starts_no_pool(tmp_path):
    from ctrl_exp import pool
    from ctrl_exp.preflight import preflight

    preflight(["-m", "experiment=smoke", *TINY, f"results_dir={tmp_path}/r"], "config")
    assert pool._EARLY is None


def _children(pid: int) -> set[int]:
    """The child processes of pid now (none once it has ended); a thread that ends while it is read is skipped."""
    from pathlib import Path

    out = set()
    for thread in Path(f"/proc/{pid}/task").glob("*"):
        try:
            out |= {int(c) for c in (thread / "children").read_text().split()}
        except OSError:
            continue
    return out


def _alive(pids) -> list[int]:
    from pathlib import Path

    return [c for c in pids if Path(f"/proc/{c}").exists()
            and Path(f"/proc/{c}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"]


def test_ctrl_c_after_the_preflights_pool_started_ends_at_once(tmp_path):
    """A Ctrl-C (or any error) after the preflight queued the sessions and before the jobs run: exit 130 with the one
    line, at once, no worker left (loky would otherwise finish every queued session before the process exits)."""
    import subprocess
    import sys
    import time

    script = ("import sys, ctrl_exp.__main__ as app\n"
              "def stop(): raise KeyboardInterrupt\n"
              "app.hydra_compat.no_second_check = stop\n"
              "sys.argv = ['ctrl_exp', *sys.argv[1:]]\napp.cli()\n")
    proc = subprocess.Popen([sys.executable, "-c", script, "-m", "experiment=smoke", "sessions=2", "episodes=50000",
                             "steps=1000", "metrics.n_minus=60", "robustness.setups=5", "progress=false",
                             f"results_dir={tmp_path}/r", f"hydra.sweep.dir={tmp_path}/s"], cwd=tmp_path,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    t = time.perf_counter()
    children = set()
    while proc.poll() is None and time.perf_counter() - t < 120:
        children |= _children(proc.pid)
        time.sleep(0.02)
    err = proc.communicate(timeout=60)[1]
    assert proc.returncode == 130 and len(own_lines(err)) == 1 and own_lines(err)[0].startswith("interrupted:"), err
    assert time.perf_counter() - t < 30  # the queued sessions need minutes of CPU
    time.sleep(0.5)
    assert not _alive(children)


def test_the_workers_start_once_the_first_job_is_checked(tmp_path):
    """A cores multirun's workers start (and load the kernel) as soon as its first job has passed its check, while
    the other jobs are checked; its sessions are queued once every job has. A stored first job starts no worker."""
    import json
    import os
    import subprocess
    import sys

    cmd = [sys.executable, "-c", _EVENTS, "-m", "experiment=smoke", *TINY, f"results_dir={tmp_path}/r",
           f"hydra.sweep.dir={tmp_path}/s"]
    env = dict(os.environ, EVENTS=str(tmp_path / "events.json"))
    out = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=240, env=env)
    assert out.returncode == 0, out.stderr
    events = json.loads((tmp_path / "events.json").read_text())
    assert events == ["check", "pool", *["check"] * 4, *["queue"] * 5, *["take"] * 5], events
    again = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=240, env=env)
    assert again.returncode == 0, again.stderr
    events = json.loads((tmp_path / "events.json").read_text())  # the launcher's pool, nothing queued: no worker
    assert events[:5] == ["check"] * 5 and "queue" not in events, events


def test_a_job_refused_after_the_workers_started_is_one_line_and_leaves_no_worker(tmp_path):
    """The workers started after the first job's check; a later job is refused: the one line, exit 2, the workers
    killed, and nothing made (no results folder, no job folder), as when no worker had started."""
    import json
    import os
    import subprocess
    import sys
    import time

    tiny = [a for a in TINY if not a.startswith("episodes=")]
    proc = subprocess.Popen([sys.executable, "-c", _EVENTS, "-m", "experiment=smoke", *tiny, "episodes=30,-1",
                             f"results_dir={tmp_path}/r", f"hydra.sweep.dir={tmp_path}/s"], cwd=tmp_path,
                            env=dict(os.environ, EVENTS=str(tmp_path / "events.json")),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    t, children = time.perf_counter(), set()
    while proc.poll() is None and time.perf_counter() - t < 120:
        children |= _children(proc.pid)
        time.sleep(0.01)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 2 and err.strip().splitlines() == [err.strip().splitlines()[0]], err
    assert err.startswith("error: episodes=-1 is not allowed"), err
    events = json.loads((tmp_path / "events.json").read_text())
    assert events[:2] == ["check", "pool"] and "queue" not in events, events
    assert children  # the workers had started
    time.sleep(0.5)
    assert not _alive(children)
    assert not (tmp_path / "r").exists() and not (tmp_path / "s").exists() and out == ""


def test_cores_gives_the_joblib_launchers_store(tmp_path):
    """The same multirun through Hydra's joblib launcher (each job whole in a worker), through Hydra's basic one (the
    jobs in turn in this process) and through cores (all the jobs' sessions in one pool): the same store, bit for bit;
    one line per set-up, in the jobs' order."""
    runs = {}
    for launcher in ("joblib", "basic", "cores"):
        res = cli(["-m", "experiment=smoke", *TINY, f"hydra/launcher={launcher}", f"results_dir={tmp_path}/{launcher}",
                   f"hydra.sweep.dir={tmp_path}/sweep-{launcher}"], cwd=tmp_path)
        assert res.returncode == 0, res.stderr[-3000:]
        runs[launcher] = res
    assert store_digest(tmp_path / "joblib") == store_digest(tmp_path / "basic") == store_digest(tmp_path / "cores")
    lines = [line.split("[")[0].split()[1] for line in runs["cores"].stdout.splitlines() if line.startswith("computed")]
    assert lines == ["QL", "CTQL", "pCTQL", "QL", "pCTQL"]
    rewards = [re.search(r" (\w+) +E_t ", line).group(1) for line in runs["cores"].stdout.splitlines()]
    assert rewards == ["distance"] * 3 + ["gym"] * 2  # a label is one for both rewards: each line says its reward
    # each job has Hydra's output folder: its config, its overrides, its log
    for num in range(5):
        job = tmp_path / "sweep-cores" / str(num)
        assert OmegaConf.load(job / ".hydra" / "overrides.yaml")[0] == f"cell={num}"
        assert "[INFO] - wrote " in (job / "__main__.log").read_text()


@pytest.mark.parametrize("args,message", [
    (["jobs=2"], "error: jobs=2 is not allowed: expected null in a multirun through hydra/launcher=cores"),
    (["jobs=null,2"], "error: jobs=2 is not allowed: expected null in a multirun through hydra/launcher=cores"),
    (["hydra.launcher.n_jobs=0"], "error: hydra.launcher.n_jobs=0 is not allowed: expected null (as many workers as "
     "the work pays for), -1 (every core) or an integer >= 1"),
])
def test_cores_refuses_before_any_job_runs(args, message, tmp_path):
    """The cores launcher's refusals come from the preflight: one line, exit 2, before any folder is made (a later
    job's ``jobs`` too, which only the launcher refused before, after both folders were made)."""
    import json
    import os
    import subprocess
    import sys

    res = subprocess.run([sys.executable, "-c", _EVENTS, "-m", "agent=ql,ctql", *TINY, *args,
                          f"results_dir={tmp_path}/s", f"hydra.sweep.dir={tmp_path}/sw"], cwd=tmp_path, timeout=60,
                         capture_output=True, text=True, env=dict(os.environ, EVENTS=str(tmp_path / "events.json")))
    assert res.returncode == 2 and res.stderr.strip() == res.stderr.strip().splitlines()[0], res.stderr
    assert res.stderr.startswith(message), res.stderr
    assert not (tmp_path / "s").exists() and not (tmp_path / "sw").exists()
    # refused at the first job: no worker started; at a later job, after the workers started with the first one's
    # check (killed at the refusal: test_a_job_refused_after_the_workers_started_...)
    assert ("pool" in json.loads((tmp_path / "events.json").read_text())) == (args == ["jobs=null,2"])


def test_a_session_that_fails_in_the_pool_raises_its_own_error(tmp_path):
    """A session whose numbers are not finite (a plant no validated config gives), computed in a pool worker:
    taking it raises the runner's NonFiniteError with its one-line message, as computing it inline does."""
    import numpy as np

    from ctrl_exp.agents import Setup
    from ctrl_exp.plants.pendulum import Pendulum
    from ctrl_exp.pool import SessionPool
    from ctrl_exp.session import NonFiniteError, run_session

    plant = Pendulum()
    object.__setattr__(plant, "g", float("nan"))
    bad, good = Setup(agent="ql", episodes=5, steps=20, n_minus=10), Setup(agent="ql", episodes=5, steps=20, n_minus=10)
    object.__setattr__(bad, "plant", plant)
    pool = SessionPool(2)
    empty = np.empty((0, 4))
    pool.submit(tmp_path, "good", [(run_session, good, 0, s, empty) for s in range(2)])
    pool.submit(tmp_path, "bad", [(run_session, bad, 0, 0, empty)])
    assert pool.queued(tmp_path, "good") and pool.queued(tmp_path, "bad")
    (future,) = pool.take(tmp_path, "bad")
    with pytest.raises(NonFiniteError, match=r"QL \(distance\), session 0: episode 1 has J = nan"):
        future.result()
    assert [f.result().session for f in pool.take(tmp_path, "good")] == [0, 1]  # the pool still works
    assert not pool.queued(tmp_path, "good")
    pool.close()


@pytest.mark.parametrize("to_group", [False, True])  # Ctrl-C in a terminal reaches the workers too
def test_ctrl_c_of_a_cores_multirun_stops_its_workers(tmp_path, to_group):
    """SIGINT mid-multirun: exit 130, the one "interrupted" line, nothing half-written, and the pool's workers
    gone (they would go on with the sessions they hold)."""
    import os
    import signal
    import subprocess
    import sys
    import time
    from pathlib import Path

    results = tmp_path / "s"
    proc = subprocess.Popen([sys.executable, "-m", "ctrl_exp", "-m", "experiment=smoke", "sessions=2", "episodes=50000",
                             "steps=1000", "metrics.n_minus=60", "robustness.setups=5", "progress=false",
                             f"results_dir={results}", f"hydra.sweep.dir={tmp_path}/sw"], cwd=tmp_path,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, start_new_session=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.time() + 60
    while time.time() < deadline and not (results / ".locks").is_dir():  # the first job computes
        time.sleep(0.05)
    time.sleep(1.0)
    children = {int(c) for t in Path(f"/proc/{proc.pid}/task").iterdir()
                for c in (t / "children").read_text().split()}
    os.killpg(proc.pid, signal.SIGINT) if to_group else proc.send_signal(signal.SIGINT)
    err = proc.communicate(timeout=60)[1]  # returns only once no process holds the pipe: the workers are gone
    assert proc.returncode == 130, err
    assert len(own_lines(err)) == 1 and own_lines(err)[0].startswith("interrupted:"), err
    # a set-up is written whole or not at all (sessions of ~3 s each: SIGINT comes before the first is written)
    assert not [p for p in results.iterdir() if not p.name.startswith(".")]

    def running(pid):  # a zombie (reparented, not yet reaped) has ended
        try:
            stat = Path(f"/proc/{pid}/stat").read_text()
            return stat.rsplit(")", 1)[1].split()[0] != "Z", Path(f"/proc/{pid}/cmdline").read_text()
        except OSError:
            return False, ""

    time.sleep(0.5)
    assert not [(c, running(c)[1]) for c in children if running(c)[0]], "a worker outlived the command"


