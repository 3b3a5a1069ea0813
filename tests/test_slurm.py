"""The cluster path on a real Slurm: a single-node cluster of this machine (tests/slurm/start.sh, stopped
by tests/slurm/stop.sh when the session ends) runs multiruns through `hydra/launcher=slurm`, i.e.
submitit's sbatch array tasks, with sacct (slurmdbd) answering submitit's status polls.

Skipped with one line where Slurm is not installed (.ci/run installs it) or without root.
"""

from __future__ import annotations

import fcntl
import functools
import os
import re
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from .helpers import own_lines

SLURM_DIR = Path(__file__).resolve().parent / "slurm"
ROOT = SLURM_DIR.parent.parent  # the clone under test: commands and Slurm tasks import its ctrl_exp
PARTITION = "ctrlexp"
DAEMONS = ("munged", "mariadbd", "slurmdbd", "slurmctld", "slurmd")
# baseline=false: these tests count set-ups and tasks (the smoke grid holds its QL baselines anyway)
SMALL = ["sessions=2", "episodes=200", "steps=100", "metrics.n_minus=60", "robustness.setups=5", "progress=false",
         "baseline=false"]
PATH = os.pathsep.join([os.environ.get("PATH", ""), "/usr/sbin", "/sbin"])  # the daemons live in sbin
MISSING = [c for c in (*DAEMONS, "mungekey", "sbatch", "sacct", "scancel", "sinfo") if not shutil.which(c, path=PATH)]

if MISSING:  # one line for the whole file
    pytest.skip(f"Slurm is not installed (no {', '.join(MISSING)}): "
                "apt-get install slurm-wlm slurmdbd munge mariadb-server-core", allow_module_level=True)
if os.geteuid() != 0:
    pytest.skip("a single-node Slurm needs root (slurmd starts the jobs)", allow_module_level=True)
pytestmark = pytest.mark.slurm


@dataclass
class Cluster:
    dir: Path
    env: dict

    def cmd(self, *args: str) -> str:
        return subprocess.run(args, env=self.env, capture_output=True, text=True, check=True, timeout=60).stdout


def _alive(pid: int) -> bool:
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    return "\nState:\tZ" not in status  # a zombie has ended


@pytest.fixture(scope="session")
def slurm():
    """A single-node Slurm of this host for the whole session; its daemons are gone afterwards."""
    folder = Path(tempfile.mkdtemp(prefix="ctrlexp-slurm-"))  # short: munge's socket path must stay < 108
    env = dict(os.environ, PATH=PATH, SLURM_CONF=str(folder / "slurm.conf"), KILL_WAIT="1", HYDRA_FULL_ERROR="0",
               PYTHONPATH=os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])))  # this ctrl_exp
    try:
        started = subprocess.run(["bash", str(SLURM_DIR / "start.sh"), str(folder), PARTITION], env=env,
                                 capture_output=True, text=True, timeout=180)
        assert started.returncode == 0, started.stdout + started.stderr
        yield Cluster(folder, env)
    finally:
        pids = {p.stem: int(p.read_text().split()[0]) for p in (folder / "run").glob("*.pid") if p.read_text().strip()}
        stopped = subprocess.run(["bash", str(SLURM_DIR / "stop.sh"), str(folder)], env=env, capture_output=True,
                                 text=True, timeout=120)
        left = {name: pid for name, pid in pids.items() if _alive(pid)}
        shutil.rmtree(folder, ignore_errors=True)
        assert stopped.returncode == 0 and not left, f"daemons still running: {left}\n{stopped.stderr}"


def _command(args: list[str], results: Path, sweep: Path, launcher: str) -> list[str]:
    extra = ["hydra/launcher=slurm", f"hydra.launcher.partition={PARTITION}"] if launcher == "slurm" else []
    return [sys.executable, "-m", "ctrl_exp", "-m", *args, *extra, f"results_dir={results}", f"hydra.sweep.dir={sweep}"]


def ctrl_exp(cluster: Cluster, args, results: Path, sweep: Path, launcher="slurm", timeout=240):
    return subprocess.run(_command(args, results, sweep, launcher), cwd=sweep.parent, env=cluster.env,
                          capture_output=True, text=True, timeout=timeout)


def visible(results: Path) -> list[str]:
    """The set-up folders a reader sees (temporary ones start with '.')."""
    return sorted(p.name for p in results.iterdir() if not p.name.startswith(".")) if results.is_dir() else []


def _bits(table: pa.Table) -> bytes:
    """A table's schema and values, bit for bit (NaN included, which Table.equals calls unequal)."""
    sink = pa.BufferOutputStream()
    with pa.ipc.new_stream(sink, table.schema) as writer:
        writer.write_table(table.combine_chunks())
    return sink.getvalue().to_pybytes()


def contents(results: Path, names=None) -> dict:
    """Each set-up's results by path in its folder (its session parts included), decoded: Parquet tables as bits,
    .npy arrays as dtype, shape and bytes, other files as text; meta.json and the manifests (the files' bytes)
    left out."""
    out = {}
    for name in names or visible(results):
        out[name] = {}
        for f in sorted(p for p in (results / name).rglob("*") if p.is_file()):
            key = str(f.relative_to(results / name))
            if f.suffix == ".parquet":
                out[name][key] = _bits(pq.read_table(f))
            elif f.suffix == ".npy":
                a = np.load(f)
                out[name][key] = (a.dtype.str, a.shape, a.tobytes())
            elif f.name not in ("meta.json", "manifest.json"):
                out[name][key] = f.read_text()
    return out


def result_lines(sweep: Path) -> list[tuple[str, str]]:
    """(computed|stored, set-up folder) from every task's log: in a Slurm multirun the runner's lines are
    written by the array tasks, into the sweep's .submitit/<job>/<job>_0_log.out."""
    out = []
    for log in sorted(sweep.glob(".submitit/*/*_log.out")):
        for line in log.read_text().splitlines():
            m = re.match(r"(computed|stored)\b.*\[(.+)\]\s*$", line)
            if m:
                out.append((m.group(1), Path(m.group(2)).name))
    return out


def task_ids(sweep: Path) -> list[str]:
    """The sweep's Slurm array tasks, from submitit's folders .submitit/<array job>_<index>."""
    return sorted((p.name for p in sweep.glob(".submitit/*") if re.fullmatch(r"\d+_\d+", p.name)),
                  key=lambda t: int(t.split("_")[1]))


def sacct(cluster: Cluster, job: str, fields: str = "State", tasks: int = 1) -> dict[str, list[str]]:
    """Slurm's own record (slurmdbd) of a job's tasks, task id -> fields, once every task has ended: a
    task's result file is there a moment before the task exits and its end is accounted, and slurmdbd may
    list the last tasks a moment later (so wait for `tasks` rows)."""
    deadline = time.time() + 60
    while True:
        out = cluster.cmd("sacct", "-X", "-n", "-P", "-o", f"JobID,State,{fields}", "-j", job)
        rows = {r[0]: r[1:] for r in (line.split("|") for line in out.splitlines() if line)}
        if len(rows) >= tasks and all(r[0] not in ("PENDING", "RUNNING", "COMPLETING", "REQUEUED")
                                      for r in rows.values()):
            return {task: r[1:] for task, r in rows.items()}
        assert time.time() < deadline, f"tasks of {job} still running: {rows}"
        time.sleep(0.5)


def array_tasks(cluster: Cluster, sweep: Path) -> dict[str, str]:
    """The states of a sweep's array tasks (one sbatch --array per sweep)."""
    ids = task_ids(sweep)
    (job,) = {t.split("_")[0] for t in ids}
    return {task: state for task, (state,) in sacct(cluster, job, tasks=len(ids)).items()}


@pytest.fixture(scope="module")
def reference(slurm, tmp_path_factory):
    """The smoke grid through the default (joblib) launcher: the store every launcher must reproduce,
    computed once for the module, in the background while the first test's Slurm run goes on;
    reference() waits for it and returns the store."""
    tmp = tmp_path_factory.mktemp("joblib")
    proc = subprocess.Popen(_command(["experiment=smoke", *SMALL], tmp / "store", tmp / "sweep", "cores"), cwd=tmp,
                            env=slurm.env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)

    @functools.cache
    def store() -> Path:
        err = proc.communicate(timeout=300)[1]
        assert proc.returncode == 0, err[-3000:]
        assert len(visible(tmp / "store")) == 5
        return tmp / "store"

    yield store
    if proc.poll() is None:  # a test failed before it was needed
        proc.kill()
        proc.wait()


def test_smoke_grid_through_sbatch_array_equals_joblib(slurm, reference, tmp_path):
    res = ctrl_exp(slurm, ["experiment=smoke", *SMALL], tmp_path / "store", tmp_path / "sweep")
    assert res.returncode == 0, res.stderr[-3000:]
    assert "Bypassing sacct error" not in res.stdout + res.stderr  # submitit's status polls were answered
    sweep = tmp_path / "sweep"
    script = next(sweep.glob(".submitit/*/*_submission.sh")).read_text()
    assert "#SBATCH --array=0-4%" in script and f"#SBATCH --partition={PARTITION}" in script
    tasks = array_tasks(slurm, sweep)
    job = next(iter(tasks)).split("_")[0]
    assert sorted(tasks) == sorted(f"{job}_{i}" for i in range(5))
    assert set(tasks.values()) == {"COMPLETED"}, tasks
    lines = result_lines(sweep)
    assert sorted(name for origin, name in lines if origin == "computed") == visible(reference())
    assert contents(tmp_path / "store") == contents(reference())


class _Watcher(threading.Thread):
    """Looks at the store every few milliseconds and records the files of every visible set-up folder it sees
    (``seen``): each must be those of the complete set-up, meta.json (written last, before the folder is
    renamed into place) included."""

    def __init__(self, results: Path):
        super().__init__(daemon=True)
        self.results, self.looks, self.seen, self.halt = results, 0, set(), threading.Event()

    def run(self):
        while not self.halt.is_set():
            for name in visible(self.results):
                try:
                    self.seen.add((name, frozenset(f.name for f in (self.results / name).iterdir())))
                except FileNotFoundError:
                    continue
            self.looks += 1
            time.sleep(0.005)

    def partial(self) -> list:
        """What it saw that was not a complete set-up, judged by the store as it is now."""
        return sorted((name, sorted(files)) for name, files in self.seen
                      if not (self.results / name / "meta.json").is_file()
                      or files != {f.name for f in (self.results / name).iterdir()})


def _lock_held(lock: Path) -> bool:
    """True while some process holds the store's lock on a set-up, i.e. is computing it."""
    if not lock.exists():
        return False
    with open(lock, "a") as f:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            return True
        fcntl.flock(f, fcntl.LOCK_UN)
        return False


def _locks_of_task(results: Path, task: str) -> list[Path]:
    """The store's set-up locks that a Slurm array task's process holds (flock holders from /proc/locks,
    the task from their SLURM_ARRAY_JOB_ID and SLURM_ARRAY_TASK_ID)."""
    job, index = task.split("_")
    inodes = {p.stat().st_ino: p for p in (results / ".locks").glob("*.lock")} if (results / ".locks").is_dir() else {}
    held = []
    for line in Path("/proc/locks").read_text().splitlines():
        f = line.split()  # 1: FLOCK ADVISORY WRITE <pid> <major>:<minor>:<inode> 0 EOF (waiters have "->")
        if len(f) < 6 or f[1] != "FLOCK" or "->" in f or int(f[5].rsplit(":", 1)[1]) not in inodes:
            continue
        try:
            env = (Path("/proc") / f[4] / "environ").read_bytes().split(b"\0")
        except OSError:
            continue
        if f"SLURM_ARRAY_JOB_ID={job}".encode() in env and f"SLURM_ARRAY_TASK_ID={index}".encode() in env:
            held.append(inodes[int(f[5].rsplit(":", 1)[1])])
    return held


def _end_on_failure(request, proc: subprocess.Popen) -> None:
    """Kill a command this test started if the test ends before it does."""
    request.addfinalizer(lambda: proc.poll() is None and (proc.kill(), proc.wait()))


def test_scancel_mid_session_then_rerun_completes_the_store(slurm, tmp_path, request):
    # Job 0's set-up computes for many seconds, so that a real `scancel` of its task lands mid-session.
    # scancel makes Slurm send SIGCONT and SIGTERM, which submitit's task bypasses (it logs "Bypassing signal
    # SIGTERM"), and SIGKILL max(KillWait, 5) = 5 s later (slurmd's _rpc_terminate_job, Slurm 22.05); sacct
    # says CANCELLED at once. Job 1 is small and lands.
    args = ["agent=ql", "episodes=50000,300", "sessions=4", "steps=400", "robustness.setups=5", "progress=false"]
    store, sweep = tmp_path / "store", tmp_path / "sweep"
    # an uninterrupted run of the same command through the joblib launcher, all along (it takes the longest)
    with open(tmp_path / "uninterrupted.err", "w") as err:
        uninterrupted = subprocess.Popen(_command(args, tmp_path / "uninterrupted", tmp_path / "sweep-joblib",
                                                  "cores"), cwd=tmp_path, env=slurm.env, stdout=subprocess.DEVNULL,
                                         stderr=err)
    _end_on_failure(request, uninterrupted)
    watcher = _Watcher(store)
    watcher.start()
    with open(tmp_path / "first.err", "w") as err:
        first = subprocess.Popen(_command(args, store, sweep, "slurm"), cwd=tmp_path, env=slurm.env,
                                 stdout=subprocess.DEVNULL, stderr=err)
    _end_on_failure(request, first)
    deadline, locks = time.time() + 120, []
    while time.time() < deadline and first.poll() is None and not locks:
        ids = task_ids(sweep)
        locks = _locks_of_task(store, ids[0]) if ids else []
        time.sleep(0.01)
    assert first.poll() is None and len(locks) == 1, "task 0 never started computing its set-up"
    (lock,), task0 = locks, task_ids(sweep)[0]
    big = lock.stem
    assert task0.endswith("_0"), task0

    slurm.cmd("scancel", task0)  # as a user, a preemption or a time limit does: SIGTERM, then SIGKILL
    cancelled = time.time()
    while time.time() < cancelled + 60 and _lock_held(lock):  # the lock goes with the task's process
        time.sleep(0.01)
    died = time.time() - cancelled
    assert not _lock_held(lock), "task 0 still computing a minute after scancel"
    # it died before completing: nothing of it visible, not even a hidden temporary folder (it was mid-session)
    assert big not in visible(store) and not list(store.glob(f".tmp-{big}-*")), (
        f"task 0 completed its set-up in the {died:.1f} s between scancel and its end: make job 0 longer")
    log = sweep / ".submitit" / task0 / f"{task0}_0_log"
    assert "Bypassing signal SIGTERM" in Path(f"{log}.err").read_text()  # it died of the SIGKILL
    assert array_tasks(slurm, sweep)[task0].startswith("CANCELLED"), array_tasks(slurm, sweep)

    # the same command again (submitit's launcher of the first takes 15 s more to give up on the cancelled
    # task's result file)
    again = ctrl_exp(slurm, args, store, tmp_path / "sweep-again")
    assert again.returncode == 0, again.stderr[-3000:]
    assert first.wait(timeout=120) == 1  # the first command reports the cancelled task, and ends
    first_err = (tmp_path / "first.err").read_text()
    assert task0 in first_err and "CANCELLED" in first_err, first_err[-3000:]
    assert uninterrupted.wait(timeout=300) == 0, (tmp_path / "uninterrupted.err").read_text()[-3000:]
    assert '"episodes": 50000' in (store / big / "meta.json").read_text()  # job 0's set-up, the big one
    small = next(n for n in visible(store) if n != big)
    assert sorted(result_lines(tmp_path / "sweep-again")) == sorted([("computed", big), ("stored", small)])
    watcher.halt.set()
    watcher.join()
    assert watcher.looks > 100 and not watcher.partial(), watcher.partial()
    assert contents(store) == contents(tmp_path / "uninterrupted")


def test_two_sweeps_sharing_set_ups_at_once_compute_each_once(slurm, reference, tmp_path):
    # two different commands with the same two set-ups (CTQL and pCTQL w=0.01, distance), submitted at once;
    # one task at a time per sweep on a 2-CPU node. Their first tasks (the same set-up) are held until one moment
    # (sbatch --begin), so that they run together: the commands reach Slurm seconds apart, and a task of these
    # sizes is over in about two
    import datetime

    begin = (datetime.datetime.now() + datetime.timedelta(seconds=10)).strftime("%Y-%m-%dT%H:%M:%S")
    once = ["hydra.launcher.array_parallelism=1", f"++hydra.launcher.additional_parameters.begin='{begin}'", *SMALL]
    store = tmp_path / "store"
    commands = [_command([*grid, *once], store, tmp_path / name, "slurm") for name, grid in
                (("a", ["experiment=smoke", "cell=1,2"]), ("b", ["agent=ctql,pctql", "reward=distance", "omega=0.01"]))]
    procs = [subprocess.Popen(c, cwd=tmp_path, env=slurm.env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True) for c in commands]
    outs = [p.communicate(timeout=300) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], [o[1][-2000:] for o in outs]
    lines = result_lines(tmp_path / "a") + result_lines(tmp_path / "b")
    names = visible(store)
    assert len(lines) == 4 and len(names) == 2, (lines, names)
    for name in names:
        assert sorted(o for o, n in lines if n == name) == ["computed", "stored"], (name, lines)
    assert contents(store) == contents(reference(), names)
    # Slurm's record: the two sweeps' first tasks (held until the same moment) ran at the same time, so the two
    # commands met at one set-up. Their second tasks start when each sweep's first ends: they may or may not overlap
    (a0, a1), (b0, b1) = (sacct(slurm, task, "Start,End")[task] for task in
                          (task_ids(tmp_path / sweep)[0] for sweep in "ab"))
    assert a0 <= b1 and b0 <= a1, (a0, a1, b0, b1)  # sacct's times have 1 s resolution


def test_failed_task_is_one_line_naming_set_up_and_log_and_the_rest_land(slurm, reference, tmp_path):
    ql, ctql = (next(n for n in visible(reference()) if n.startswith(p)) for p in ("ql-distance-", "ctql-distance-"))
    store, sweep = tmp_path / "store", tmp_path / "sweep"
    (store / ".locks" / f"{ctql}.lock").mkdir(parents=True)  # a folder where CTQL's lock file goes: it cannot start
    res = ctrl_exp(slurm, ["experiment=smoke", "cell=0,1", *SMALL], store, sweep)
    assert res.returncode == 1
    task1 = task_ids(sweep)[1]
    log = sweep / ".submitit" / task1 / f"{task1}_0_log.err"
    # that line alone: without Hydra's "Error executing job with overrides: [...]" and HYDRA_FULL_ERROR hint
    assert own_lines(res.stderr) == [
        f"error: job 1 (set-up ctql-distance) failed in slurm task {task1}: IsADirectoryError: [Errno 21] Is a "
        f"directory: '{store / '.locks' / f'{ctql}.lock'}'; traceback in {log}"], res.stderr[-3000:]
    assert "Traceback (most recent call last)" in log.read_text()
    assert visible(store) == [ql]  # the other set-up landed
    assert contents(store) == contents(reference(), [ql])
