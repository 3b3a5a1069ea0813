"""The DVC pipeline, in a fresh copy of the repository: the small variant builds, and a second
``dvc repro`` with nothing changed does nothing."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from .helpers import ROOT


def _run(cmd, cwd, env):
    return subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=300, check=False)


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("dvc", path=str(Path(sys.executable).parent)) is None and shutil.which("dvc") is None,
                    reason="dvc is not installed (it is in the test extra)")
def test_dvc_repro_small_variant_twice(tmp_path):
    files = subprocess.run(["git", "ls-files", "-co", "--exclude-standard"], cwd=ROOT, capture_output=True,
                           text=True, check=True).stdout.split()
    repo = tmp_path / "repo"
    for f in files:
        if (ROOT / f).is_file():
            (repo / f).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / f, repo / f)
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}")
    env.update(GIT_AUTHOR_NAME="t", GIT_AUTHOR_EMAIL="t@t", GIT_COMMITTER_NAME="t", GIT_COMMITTER_EMAIL="t@t")
    for cmd in (["git", "init", "-q"], ["git", "add", "-A"], ["git", "commit", "-qm", "copy"]):
        assert _run(cmd, repo, env).returncode == 0
    assert (repo / ".dvc" / "config").is_file()  # committed, so dvc works in a fresh clone
    first = _run(["dvc", "repro", "report@smoke"], repo, env)
    assert first.returncode == 0, first.stdout[-2000:] + first.stderr[-2000:]
    page = repo / "reports" / "smoke.html"
    assert page.is_file() and (repo / "reports" / "index.html").is_file()
    assert len([p for p in (repo / "outputs" / "store" / "smoke").iterdir() if not p.name.startswith(".")]) == 5
    stamp = page.stat().st_mtime_ns
    second = _run(["dvc", "repro", "report@smoke"], repo, env)
    assert second.returncode == 0, second.stderr[-2000:]
    assert "Running stage" not in second.stdout and "didn't change, skipping" in second.stdout
    assert page.stat().st_mtime_ns == stamp
    status = _run(["dvc", "status", "report@smoke"], repo, env)
    assert "up to date" in status.stdout.lower() or status.stdout.strip() == "", status.stdout
