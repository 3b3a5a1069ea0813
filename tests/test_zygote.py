"""The suite's fork server (tests/zygote.py) runs a command as a fresh ``python -m ctrl_exp`` would: the same exit
status, lines and store; a command it must not serve runs fresh."""

import os
import subprocess
import time

import pytest

from . import zygote
from .helpers import TINY, cli, store_digest

pytestmark = pytest.mark.skipif(os.environ.get("CTRL_EXP_TEST_FRESH") == "1" or not hasattr(os, "fork"),
                                reason="every command runs fresh here (CTRL_EXP_TEST_FRESH=1, or no fork)")


def _fresh(monkeypatch, args, cwd, **kw):
    monkeypatch.setenv("CTRL_EXP_TEST_FRESH", "1")
    try:
        return cli(args, cwd, **kw)
    finally:
        monkeypatch.delenv("CTRL_EXP_TEST_FRESH")


def test_a_forked_command_prints_exits_and_stores_as_a_fresh_one(tmp_path, monkeypatch):
    run = ["-m", "agent=ql,pctql", *TINY, f"hydra.sweep.dir={tmp_path}/sweep"]
    forked = cli([*run, f"results_dir={tmp_path}/forked"], tmp_path)
    fresh = _fresh(monkeypatch, [*run, f"results_dir={tmp_path}/fresh"], tmp_path)
    assert forked.returncode == fresh.returncode == 0, forked.stderr
    assert zygote._server is not None and zygote._server.proc.poll() is None
    assert [line.split("[")[0] for line in forked.stdout.splitlines()] == \
        [line.split("[")[0] for line in fresh.stdout.splitlines()]
    assert store_digest(f"{tmp_path}/forked") == store_digest(f"{tmp_path}/fresh")
    refused = ["agent=qlx", f"results_dir={tmp_path}/r"]
    forked, fresh = cli(refused, tmp_path), _fresh(monkeypatch, refused, tmp_path)
    assert (forked.returncode, forked.stdout, forked.stderr) == (fresh.returncode, fresh.stdout, fresh.stderr) == \
        (2, "", "error: agent=qlx is not allowed: expected one of ['ctql', 'pctql', 'ql']\n")


def test_a_command_with_another_environment_or_beside_a_ctrl_exp_package_runs_fresh(tmp_path, monkeypatch):
    env = zygote.command_env(HYDRA_FULL_ERROR="0")
    assert zygote.serves(env, tmp_path)
    assert zygote.serves({**env, "CTRL_EXP_CACHE_DIR": str(tmp_path)}, tmp_path)  # read when a run needs it
    assert not zygote.serves({**env, "NUMBA_CACHE_DIR": str(tmp_path)}, tmp_path)  # read at import
    assert not zygote.serves({k: v for k, v in env.items() if k != "NPY_DISABLE_CPU_FEATURES"}, tmp_path)
    (tmp_path / "ctrl_exp").mkdir()
    assert not zygote.serves(env, tmp_path)  # python -m would import that folder's code
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "numba"))
    assert zygote.run(["--help"], tmp_path, zygote.command_env(), "ctrl_exp", 60) is None


def test_a_command_over_its_timeout_is_killed_and_the_server_serves_the_next(tmp_path):
    start = time.monotonic()
    with pytest.raises(subprocess.TimeoutExpired):
        cli(["agent=ql", "sessions=1", "episodes=200000", "steps=400", "robustness.setups=0", "progress=false",
             f"results_dir={tmp_path}/s"], tmp_path, timeout=1.5)
    assert time.monotonic() - start < 30
    assert not (tmp_path / "s").exists() or not [p for p in (tmp_path / "s").iterdir() if not p.name.startswith(".")]
    res = cli(["agent=qlx"], tmp_path)
    assert res.returncode == 2 and "agent=qlx" in res.stderr
