"""Shared pytest fixtures and hooks. A fixture moves here once more than one test file uses it; helpers that
are plain functions (the command line, store digests, synthetic stores) live in ``tests/helpers.py``.

Markers (registered in pyproject.toml, ``--strict-markers``): ``slow`` (DVC, submitit, kill: many seconds each;
``-m 'not slow'`` deselects them)."""

import os
import sys
from importlib import metadata

import pytest

import ctrl_exp  # noqa: F401 - before any test module imports numpy: the loops ctrl-exp's processes use

from . import zygote  # its BASE_ENV: the environment before any test module's imports (jax sets some)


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


@pytest.fixture(autouse=True)
def _mutants_reach_cached_functions():
    """Under mutmut (benchmarks/mutation.py) the declarations spec.settings() and spec.find() cache are built again
    for each test: mutmut maps each function to the tests that call it (a cached call would map the functions it
    calls to the first test alone), and runs a mutant's tests in a process forked from one that has run them, where
    the cache holds the original's declarations."""
    if os.environ.get("MUTANT_UNDER_TEST"):
        from ctrl_exp import spec

        spec.settings.cache_clear()
        spec.find.cache_clear()


@pytest.fixture(autouse=True)
def _environment_restored():
    """What a test, or the code it runs in this process, sets in os.environ (jax's variables at its import, the
    pool's PYTHONWARNINGS) does not reach the commands of the tests after it."""
    before = dict(os.environ)
    yield
    if dict(os.environ) != before:
        os.environ.clear()
        os.environ.update(before)


# Modules that mostly wait (on Slurm, on signals, on child processes) or take long, first: pytest-xdist's loadscope
# hands out whole modules in collection order (``--no-loadscope-reorder`` in pyproject's addopts: by default it
# orders them by their number of tests), and one of these last keeps one worker busy after the other is done.
FIRST = ("test_slurm.py", "test_launcher.py", "test_runner.py", "test_dvc.py", "test_store.py", "test_trust.py")


def pytest_configure(config):
    """The kernels compiled once, before pytest-xdist starts its workers (this is the controller, or a run without
    workers): otherwise, on a cold cache (a fresh clone, as in CI), every process the first minutes start compiles
    them itself. Not under mutmut, whose tests do not run the kernel."""
    if not hasattr(config, "workerinput") and not os.environ.get("MUTANT_UNDER_TEST") \
            and not config.option.collectonly:
        zygote.compile_kernels()
    # the suite's in-process compositions (preflights, refusals, run_in_process) read conf/ as the command line
    # does: each YAML file parsed once per process (hydra_compat; CTRL_EXP_HYDRA_SHORTCUTS=0 leaves Hydra's reading)
    from ctrl_exp import hydra_compat

    hydra_compat.configs_read_once()


def pytest_collection_finish(session):
    """What the test modules' imports set in this process's environment (gymnasium's and jax's variables): the
    suite's commands start without it, as from a user's shell (helpers.cli)."""
    zygote.IMPORTED.update({k: v for k, v in os.environ.items() if zygote.BASE_ENV.get(k) != v})


def pytest_collection_modifyitems(items):
    def rank(item):
        name = item.path.name
        return FIRST.index(name) if name in FIRST else len(FIRST)

    items.sort(key=rank)  # stable: a module's tests keep their order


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
