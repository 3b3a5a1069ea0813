"""Processes end with the command: its session workers never outlive it, whatever ends it."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from .helpers import part_table, store_digest

LONG = ["agent=ql", "sessions=4", "episodes=200000", "steps=100", "metrics.n_minus=60", "robustness.setups=2",
        "progress=false", "jobs=2"]


def _children(pid: int) -> set[int]:
    """The live processes whose parent is pid (from /proc)."""
    out = set()
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid and fields[0] != "Z":
            out.add(int(stat.parent.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _start(tmp_path, args):
    proc = subprocess.Popen([sys.executable, "-m", "ctrl_exp", *args, f"results_dir={tmp_path}/s",
                             f"hydra.run.dir={tmp_path}/h"], cwd=tmp_path, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    deadline = time.time() + 120
    while time.time() < deadline and proc.poll() is None and len(_children(proc.pid)) < 2:
        time.sleep(0.05)
    time.sleep(1.0)  # the workers have their sessions
    assert proc.poll() is None, proc.communicate()
    return proc, _children(proc.pid)


@pytest.mark.slow
def test_kill_9_of_the_command_ends_its_workers_within_seconds(tmp_path):
    proc, workers = _start(tmp_path, LONG)
    assert workers
    os.kill(proc.pid, signal.SIGKILL)  # no handler runs: the workers must notice alone
    proc.wait()
    deadline = time.time() + 5
    while time.time() < deadline and any(_alive(w) for w in workers):
        time.sleep(0.1)
    left = [w for w in workers if _alive(w)]
    for w in left:
        os.kill(w, signal.SIGKILL)
    assert not left, f"workers {left} outlived the command killed with -9"


@pytest.mark.slow
def test_sigterm_is_one_line_ends_the_workers_and_leaves_a_resumable_store(tmp_path):
    proc, workers = _start(tmp_path, LONG)
    os.kill(proc.pid, signal.SIGTERM)
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 143, err
    assert err.strip().splitlines() == ["terminated (SIGTERM): complete set-ups are stored; rerun the same command "
                                        "to compute the rest"], err
    assert "Traceback" not in err + out
    deadline = time.time() + 5
    while time.time() < deadline and any(_alive(w) for w in workers):
        time.sleep(0.1)
    assert not [w for w in workers if _alive(w)]
    s = tmp_path / "s"
    assert not [p for p in s.iterdir() if not p.name.startswith(".")]  # nothing half-visible
    small = [a.replace("episodes=200000", "episodes=50") for a in LONG]
    res = subprocess.run([sys.executable, "-m", "ctrl_exp", *small, f"results_dir={s}"], cwd=tmp_path,
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0 and res.stdout.startswith("computed"), res.stderr[-2000:]
    (d,) = [p for p in s.iterdir() if not p.name.startswith(".")]
    assert len(part_table(d, "episodes")) == 4 * 50 and store_digest(s)
