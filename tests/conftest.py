"""Shared pytest fixtures and hooks. A fixture moves here once more than one test file uses it; helpers that
are plain functions (the command line, store digests, synthetic stores) live in ``tests/helpers.py``.

Markers (registered in pyproject.toml, ``--strict-markers``): ``slow`` (DVC, submitit, kill: many seconds each;
``-m 'not slow'`` deselects them)."""

import os
import sys
from importlib import metadata

import pytest

import ctrl_exp  # noqa: F401 - before any test module imports numpy: the loops ctrl-exp's processes use


@pytest.fixture(autouse=True, scope="session")
def _own_cache_dir(tmp_path_factory):
    """The suite keeps its robustness designs (evaluation.design_cache) in a folder of its own, not the user's: its
    processes and the commands they start (which inherit the environment)."""
    before = os.environ.get("CTRL_EXP_CACHE_DIR")
    os.environ["CTRL_EXP_CACHE_DIR"] = str(tmp_path_factory.mktemp("ctrl-exp-cache"))
    yield
    if before is None:
        os.environ.pop("CTRL_EXP_CACHE_DIR", None)
    else:
        os.environ["CTRL_EXP_CACHE_DIR"] = before


def pytest_report_header(config):
    """The versions that decide the bits, at the top of every run (.ci/run runs more than one Python)."""
    names = ("numpy", "numba", "llvmlite", "pyDOE2" if sys.version_info < (3, 12) else "pyDOE3")
    found = []
    for name in names:
        try:
            found.append(f"{name} {metadata.version(name)}")
        except metadata.PackageNotFoundError:
            found.append(f"{name} not installed")
    return "ctrl-exp bits: " + ", ".join(found)
