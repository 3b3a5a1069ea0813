"""hydra/launcher=cores (hydra_plugins/ctrl_exp_launcher): Hydra's own job configs, and the joblib launcher's
bits, with one pool of sessions for every job."""

import os

import pytest
from hydra import initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from hydra.types import RunMode
from omegaconf import OmegaConf

from ctrl_exp.config import CONF_DIR, sweep_configs

from .helpers import TINY, cli, store_digest

SWEEPS = {
    "a preset's cells": (["experiment=paper"], [[f"cell={i}"] for i in range(13)]),
    "groups and values": ([], [[f"agent={a}", f"omega={w}"] for a in ("ctql", "pctql") for w in (0.001, 0.01)]),
    "values beside fixed additions": (["+learning.extra=1", "~learning.q_init", "hydra.job.name=x"],
                                      [[f"seed={s}", "reward=gym", f"sessions={n}"] for s in (0, 1) for n in (2, 3)]),
    "keys that differ between jobs": ([], [["seed=1"], ["sessions=2"], ["seed=1", "sessions=2"], ["seed=2"]]),
    "a cart-pole sweep": (["env=cartpole"], [[f"agent={a}", "discretization.actions=[-10,0,10]"]
                                             for a in ("ql", "ctql")]),
}


@pytest.mark.parametrize("name", SWEEPS)
def test_sweep_configs_are_hydras(name):
    """Every job's config as config.sweep_configs composes it (once per set of group choices) is the one Hydra's
    load_sweep_config composes for that job alone: values, hydra.overrides.task, override_dirname, all of it."""
    common, jobs = SWEEPS[name]
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        loader = GlobalHydra.instance().hydra.config_loader
        master = loader.load_configuration("config", common, run_mode=RunMode.MULTIRUN)
        overrides = [common + job for job in jobs]
        got = sweep_configs(loader, master, overrides)
        for o, g in zip(overrides, got, strict=True):
            want = loader.load_sweep_config(master, o)
            with_runtime = OmegaConf.to_container(g, resolve=False), OmegaConf.to_container(want, resolve=False)
            assert with_runtime[0] == with_runtime[1], o
            assert list(g.hydra.overrides.task) == [x for x in o if not x.startswith("hydra.")]
            assert OmegaConf.is_struct(g) == OmegaConf.is_struct(want)


def _nodes(node, path="", out=None):
    """(path, node) for every node of a config, the root first."""
    from omegaconf import DictConfig, ListConfig

    out = [] if out is None else out
    out.append((path, node))
    if isinstance(node, (DictConfig, ListConfig)) and not node._is_none() and not node._is_missing():
        for k in (node.keys() if isinstance(node, DictConfig) else range(len(node))):
            _nodes(node._get_node(k), f"{path}.{k}", out)
    return out


def test_a_thawed_config_is_its_deepcopy_node_by_node():
    """The caches of composed configs (config.frozen / thawed: a pickle) hand out copies that are copy.deepcopy's:
    the same node types, metadata (flags, types, keys), values and parents at every node, on a job's whole config
    (Hydra's structured node, read-only, and all) and on a config read from a YAML file."""
    import copy

    from omegaconf import ValueNode

    from ctrl_exp.config import frozen, thawed

    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        loader = GlobalHydra.instance().hydra.config_loader
        master = loader.load_configuration("config", ["experiment=paper"], run_mode=RunMode.MULTIRUN)
        job = loader.load_sweep_config(master, ["experiment=paper", "cell=4"])
    OmegaConf.set_readonly(job.hydra, True)
    read = OmegaConf.load(CONF_DIR / "experiment" / "paper.yaml")
    # a value pickle cannot take (a Python-made config may hold one): kept and deep-copied, as before
    odd = OmegaConf.create({"f": lambda x: x, "n": {"a": 1}}, flags={"allow_objects": True})
    assert not isinstance(frozen(odd), bytes) and thawed(frozen(odd)).f is odd.f
    for cfg in (job, master, read, odd):
        want, got = copy.deepcopy(cfg), thawed(frozen(cfg))
        a, b = _nodes(want), _nodes(got)
        assert [p for p, _ in a] == [p for p, _ in b]
        twin = {id(x): y for (_, x), (_, y) in zip(a, b)}
        for (path, x), (_, y) in zip(a, b):
            assert type(x) is type(y) and x._metadata == y._metadata, path
            px, py = x._get_parent(), y._get_parent()
            assert (px is None and py is None) or twin[id(px)] is py, path
            if isinstance(x, ValueNode):
                assert type(x._value()) is type(y._value()) and x._value() == y._value(), path
        if cfg is not odd:  # (YAML has no lambda)
            assert OmegaConf.to_yaml(got) == OmegaConf.to_yaml(cfg)
        assert got is not cfg and got == cfg


def test_without_hydra_is_to_container_of_the_rest():
    """What the launcher plans a job's sessions from: OmegaConf's own to_container of the config without its hydra
    node (masked_copy), on a job's real config (hydra node and all) and on interpolations of every kind."""
    from ctrl_exp.config import without_hydra

    made = OmegaConf.create({"a": "???", "f": 3, "b": {"x": 1, "y": "${f}", "m": "???"}, "c": "${b}", "d": "${b.x}",
                             "e": [1, "${d}", {"z": "${f}"}], "g": "x${f}", "h": None, "hydra": {"z": "${nope}"}})
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        loader = GlobalHydra.instance().hydra.config_loader
        master = loader.load_configuration("config", ["experiment=paper"], run_mode=RunMode.MULTIRUN)
        job = loader.load_sweep_config(master, ["experiment=paper", "cell=4"])
        for cfg in (made, job):
            want = OmegaConf.to_container(OmegaConf.masked_copy(cfg, [k for k in cfg if k != "hydra"]), resolve=True)
            assert without_hydra(cfg) == want


def test_parsed_overrides_are_hydras_and_each_callers_own():
    from hydra.core.override_parser.overrides_parser import OverridesParser

    from ctrl_exp.config import parse_overrides

    lines = ["seed=1", "+learning.x=[1,2]", "~learning.q_init", "agent=ctql", "omega=range(0,3)", "hydra.job.name=x",
             "reward@x=gym", "seed=1"]
    assert parse_overrides(lines) == OverridesParser.create().parse_overrides(lines)
    parse_overrides(["seed=1"])[0].key_or_group = "changed"
    assert parse_overrides(["seed=1"])[0].key_or_group == "seed"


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
    from ctrl_exp.runner import draft, estimated_seconds, workers_for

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
    if "${now" not in " ".join(args):  # a results_dir of its time is new in every command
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
              "app._no_second_check = stop\n"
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
    assert proc.returncode == 130 and err.strip().startswith("interrupted:") and len(err.strip().splitlines()) == 1, err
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
    assert err.strip().splitlines() == [err.strip()] and err.startswith("interrupted:"), err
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


_READ_ONCE = r"""
import json, os, shutil, sys
from pathlib import Path
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf
import ctrl_exp.__main__ as app
from ctrl_exp import CONF_DIR

conf = Path(sys.argv[1]) / "conf"
shutil.copytree(CONF_DIR, conf)
JOBS = [[], ["agent=pctql", "omega=0.01"], ["experiment=paper", "cell=3"], ["env=cartpole", "agent=ctql"],
        ["reward=gym", "+learning.extra=1", "~learning.q_init"]]

def composed():
    with initialize_config_dir(config_dir=str(conf), version_base="1.3"):
        return [OmegaConf.to_yaml(compose("config", overrides=j, return_hydra_config=True)) for j in JOBS]

before = composed()
from collections import Counter
from hydra._internal.core_plugins.importlib_resources_config_source import ImportlibResourcesConfigSource as Pkg
reads, pkg_read = Counter(), Pkg.load_config
def counted(self, config_path):
    reads[config_path] += 1
    return pkg_read(self, config_path)
Pkg.load_config = counted  # Hydra's own files (pkg://hydra.conf), as read before the patch
app._configs_read_once()
first, again = composed(), composed()
ql = conf / "agent" / "ql.yaml"
ql.write_text(ql.read_text() + "\nedited_in_place: 1\n")  # a larger file: read anew
with initialize_config_dir(config_dir=str(conf), version_base="1.3"):
    edited = OmegaConf.select(compose("config", overrides=["agent=ql"]), "agent.edited_in_place")
print(json.dumps({"same": before == first == again, "edited": edited,
                  "hydra's read once": bool(reads) and set(reads.values()) == {1}}))
"""


def test_configs_read_once_compose_as_hydra_does(tmp_path):
    """__main__._configs_read_once parses each YAML of conf/ and of Hydra's package once per process: compositions of
    groups, values, additions, deletions and a preset are Hydra's own text, also the second time (each reader gets
    its own copy, from which Hydra takes the defaults list out), and a file edited since is read anew."""
    import json
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", _READ_ONCE, str(tmp_path)], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout.strip().splitlines()[-1]) == {"same": True, "edited": 1, "hydra's read once": True}


_RUN_REUSED = r"""
import json, os, sys
from hydra._internal.config_loader_impl import ConfigLoaderImpl
from hydra.types import RunMode
from omegaconf import DictConfig, ListConfig, OmegaConf
import ctrl_exp.__main__ as app

import copy
def nodes(node, path="", out=None):
    out = [] if out is None else out
    meta = copy.copy(node._metadata)
    # ${now:} as resolved when the config was composed: the preflight's time, a moment before Hydra's (compared apart)
    meta.resolver_cache = {k: (sorted(v) if k == "now" else v) for k, v in meta.resolver_cache.items()}
    out.append((path, type(node).__name__, meta, None if isinstance(node, (DictConfig, ListConfig))
                else repr(node._value())))
    if isinstance(node, (DictConfig, ListConfig)) and not node._is_none() and not node._is_missing():
        for k in (node.keys() if isinstance(node, DictConfig) else range(len(node))):
            nodes(node._get_node(k), f"{path}.{k}", out)
    return out

hydras = ConfigLoaderImpl.load_configuration
runs, same = [], []
def counted(self, **kw):
    runs.append(kw["run_mode"].name)
    return hydras(self, **kw)
ConfigLoaderImpl.load_configuration = counted
install = app._run_config_known
def known(k):
    install(k)
    reused = ConfigLoaderImpl.load_configuration
    def compared(self, **kw):
        got = reused(self, **kw)
        want = hydras(self, **kw)  # Hydra's own composition of the same call, not counted
        now = lambda c: c._metadata.resolver_cache.get("now", {})
        same.append(nodes(got) == nodes(want) and OmegaConf.to_yaml(got) == OmegaConf.to_yaml(want)
                    and now(got).keys() == now(want).keys() and all(now(got)[k] <= now(want)[k] for k in now(got)))
        return got
    ConfigLoaderImpl.load_configuration = compared
app._run_config_known = known
sys.argv = ["ctrl_exp", *sys.argv[1:]]
try:
    app.cli()
finally:
    with open(os.environ["SEEN"], "w") as f:
        json.dump({"compositions": {m: runs.count(m) for m in ("RUN", "MULTIRUN")}, "same": same}, f)
"""


@pytest.mark.parametrize("args,runs", [  # runs: of a single run, the RUN compositions (the preflight's)
    (["agent=ql"], 1), (["hydra.mode=RUN", "agent=ctql", "reward=gym"], 1),
    (["seed=3", "agent=pctql", "omega=0.05", "hydra.job.name=x", "++learning.gamma=0.9"], 1),
    (["experiment=smoke"], 6),  # and its 5 cells
    (["-m", "experiment=smoke"], None),
    (["-m", "experiment=smoke", "hydra.mode=MULTIRUN", "hydra/launcher=joblib"], None),
])
def test_the_command_lines_config_is_the_preflights_as_hydra_composes_it(tmp_path, args, runs):
    """A single run, or a multirun that sweeps nothing on its command line: Hydra's composition of the command line's
    config is the preflight's (__main__._run_config_known), made with the same inputs: node by node (types,
    metadata, values) and as YAML the config Hydra's own composition of the same call gives, hydra.mode (which Hydra
    adds) and the job's name included, save that ``${now:}`` holds the time of the preflight's composition (a
    moment earlier); Hydra does not compose it again."""
    import json
    import os
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", _RUN_REUSED, *args, *TINY,
                          f"results_dir={tmp_path}/r", f"hydra.run.dir={tmp_path}/h", f"hydra.sweep.dir={tmp_path}/s"],
                         cwd=tmp_path, capture_output=True, text=True, timeout=240,
                         env=dict(os.environ, SEEN=str(tmp_path / "seen.json")))
    assert out.returncode == 0, out.stderr
    seen = json.loads((tmp_path / "seen.json").read_text())
    multirun = "-m" in args
    assert seen["compositions"]["MULTIRUN" if multirun else "RUN"] == (0 if multirun else runs), seen
    assert seen["same"] and all(seen["same"]) and (multirun or len(seen["same"]) == 1), seen


@pytest.mark.parametrize("mode_args,multirun", [([], False), (["hydra.mode=MULTIRUN"], True)])
def test_hydra_mode_of_the_config_is_kept(tmp_path, mode_args, multirun):
    """The preflight tells Hydra the mode it composed (Hydra would compose the config once more to read it):
    hydra.mode=MULTIRUN without -m still runs a multirun, into hydra.sweep.dir, as Hydra alone does."""
    args = ["agent=ql", *TINY, f"results_dir={tmp_path}/store", f"hydra.run.dir={tmp_path}/run",
            f"hydra.sweep.dir={tmp_path}/sweep", *mode_args]
    out = cli(args, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert (tmp_path / "sweep" / "0" / ".hydra" / "config.yaml").exists() == multirun
    assert (tmp_path / "run" / ".hydra" / "config.yaml").exists() == (not multirun)


@pytest.mark.parametrize("experiment,multirun", [("mm", True), ("mm,rr", None), ("rr,mm", None)])
def test_hydra_mode_of_a_swept_preset_is_hydras(tmp_path, experiment, multirun):
    """Without -m, a preset that sets hydra.mode=MULTIRUN runs a multirun, as with Hydra alone; a sweep of presets
    (one of them setting the mode) is refused whichever comes first, as Hydra refuses it, nothing run (found by a
    review: the preflight's first job had told Hydra MULTIRUN)."""
    presets = tmp_path / "cd" / "experiment"
    presets.mkdir(parents=True)
    for name, mode in (("mm", "MULTIRUN"), ("rr", "RUN")):
        (presets / f"{name}.yaml").write_text(f"# @package _global_\nsessions: 1\nhydra:\n  mode: {mode}\n")
    args = ["-cd", str(tmp_path / "cd"), "agent=ql", *[a for a in TINY if not a.startswith("sessions=")],
            f"results_dir={tmp_path}/store", f"hydra.run.dir={tmp_path}/run", f"hydra.sweep.dir={tmp_path}/sweep",
            f"experiment={experiment}"]
    out = cli(args, cwd=tmp_path)
    if multirun is None:
        assert out.returncode == 2 and out.stderr.strip() == (
            f"error: experiment={experiment} is a sweep (several values), which runs only as a multirun (-m); for a "
            "list write experiment=[a,b], for a string with a comma quote it: experiment='a,b'"), out.stderr
        assert not (tmp_path / "sweep").exists() and not (tmp_path / "store").exists()
    else:
        assert out.returncode == 0, out.stderr
        assert (tmp_path / "sweep" / "0" / ".hydra" / "config.yaml").exists()


@pytest.mark.parametrize("sweep", ["seed=1,2", "seed=range(0,2)", "omega=glob(*)"])
def test_a_sweep_without_multirun_is_one_line_before_anything(tmp_path, sweep):
    """Hydra refuses a sweep without -m in several lines with exit 1, after the preflight had made the results
    folder; now one line naming it and the ways out, exit 2, nothing made."""
    out = cli(["agent=ql", *TINY, f"results_dir={tmp_path}/store", f"hydra.run.dir={tmp_path}/run", sweep],
              cwd=tmp_path)
    assert out.returncode == 2 and len(out.stderr.strip().splitlines()) == 1, out.stderr
    assert out.stderr.startswith(f"error: {sweep} is a sweep (several values), which runs only as a multirun (-m)")
    assert not (tmp_path / "store").exists() and not (tmp_path / "run").exists()
