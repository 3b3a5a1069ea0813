"""Control evaluation after learning (docs/model.md#metrics, #robustness): greedy rollouts of the learned Q-table.

The nominal set-up starts from the learning initial state on the nominal plant; the robustness set-ups
are one Latin-hypercube design over the plant's box (``Plant.design_bounds``: the pendulum's m, l, theta0,
theta_dot0), shared by every set-up and session so that their comparison is paired. The design comes from
pyDOE2 on Python < 3.12 and from pyDOE3, its maintained fork, on 3.12+: the same ``lhs(..., random_state=seed)``
gives the same bits in both.
"""

from __future__ import annotations

import contextlib
import hashlib
import inspect
import json
import os
import sys
import tempfile
import warnings
from importlib import metadata
from pathlib import Path

import numpy as np

from .agents import Setup
from .spec import checked


def check_perturbation(value) -> float:
    return checked("robustness.perturbation", value)


def robustness_design(n: int, seed: int, plant, perturbation: float = 0.05) -> np.ndarray:
    """n rows of the plant's design (``Plant.design_names``: perturbed constants, then the initial state), e.g.
    the pendulum's (m, l, theta0, theta_dot0): theta0 in [-pi, pi], theta_dot0 in [-max_speed, max_speed],
    m and l within +-perturbation of nominal. Depends only on its arguments."""
    checked("robustness.setups", n)
    check_perturbation(perturbation)
    lo, hi = plant.design_bounds(perturbation)
    if n == 0:
        return np.empty((0, len(lo)))
    unit = _lhs(len(lo), n, seed)
    return lo + unit * (hi - lo)


def _lhs(factors: int, samples: int, seed: int) -> np.ndarray:
    """The classic random Latin hypercube of pyDOE2/pyDOE3, seeded through ``RandomState(seed)``, kept between
    processes (``design_cache``): importing either library costs 0.5-1.4 s here (scipy.stats), more than the rest of
    a small run, and the design is a pure function of the library's version and these arguments."""
    library = "pyDOE2" if sys.version_info < (3, 12) else "pyDOE3"
    return design_cache(_lhs_computed, library, factors, samples, seed)


def _lhs_computed(library: str, factors: int, samples: int, seed: int) -> np.ndarray:
    """The design from the library itself, imported here: most commands never need it."""
    if library == "pyDOE2":
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", "the imp module is deprecated", DeprecationWarning)
            import pyDOE2
        return pyDOE2.lhs(factors, samples=samples, random_state=seed)
    from pyDOE3 import lhs

    with warnings.catch_warnings():
        # pyDOE3's seed= draws from a Generator: another design. random_state= keeps pyDOE2's bits.
        warnings.filterwarnings("ignore", "Passing a seed or integer to random_state is deprecated",
                                DeprecationWarning)
        return lhs(factors, samples=samples, random_state=seed)


def cache_dir() -> Path | None:
    """Where ctrl-exp keeps what it computed once between processes (the designs): CTRL_EXP_CACHE_DIR, else the
    user's cache folder (XDG_CACHE_HOME or ~/.cache)/ctrl-exp; None where there is no such folder. An empty value is as
    unset; a relative one is relative to the working folder of the moment. Deleting it at any time only costs the next
    command the computation."""
    if os.environ.get("CTRL_EXP_CACHE_DIR"):
        return Path(os.environ["CTRL_EXP_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or (os.environ.get("HOME") and os.path.join(os.environ["HOME"], ".cache"))
    return Path(base) / "ctrl-exp" if base else None


def design_cache(compute, library: str, factors: int, samples: int, seed: int) -> np.ndarray:
    """compute(library, factors, samples, seed), kept in cache_dir()/designs. The file's name is a hash of everything
    the design depends on (the library and its version, numpy's version, the arguments, this module's code of the
    computation); its content carries that key and the sha256 of the design's bytes, checked with its shape and range
    on every read: a damaged file (truncated, bits changed, another format) is computed and written anew, never used.
    A folder that cannot be written only leaves the design uncached. (joblib.Memory would keep it too, but costs
    0.15 s to import in a process that otherwise never imports joblib, and does not check what it reads.)"""
    try:
        code = inspect.getsource(compute)
    except OSError:  # no source installed: its bytecode (a key per Python version)
        code = compute.__code__.co_code.hex() + repr(compute.__code__.co_consts)
    try:
        key = json.dumps([library, metadata.version(library), np.__version__, factors, samples, seed, code])
    except metadata.PackageNotFoundError:  # not installed: the computation says so
        return compute(library, factors, samples, seed)
    folder = cache_dir()
    path = folder / "designs" / f"{hashlib.sha256(key.encode()).hexdigest()[:40]}.npz" if folder else None
    if path is not None and path.is_file():
        try:
            with np.load(path, allow_pickle=False) as f:
                unit, digest, kept_key = f["unit"], f["sha256"], str(f["key"])
            if (kept_key == key and unit.dtype == np.float64 and unit.shape == (samples, factors)
                    and bytes(digest) == hashlib.sha256(unit.tobytes()).digest()
                    and bool(np.all((unit >= 0) & (unit < 1)))):
                return unit
        except Exception:  # noqa: BLE001 (whatever np.load makes of a damaged file: computed anew, the file replaced)
            pass
    unit = np.ascontiguousarray(compute(library, factors, samples, seed), dtype=np.float64)
    if path is not None:
        tmp = None
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            with tempfile.NamedTemporaryFile(dir=path.parent, suffix=".tmp", delete=False) as tmp:
                np.savez(tmp, unit=unit, sha256=np.frombuffer(hashlib.sha256(unit.tobytes()).digest(), np.uint8),
                         key=np.array(key))
            os.chmod(tmp.name, 0o644)  # readable by the other users of a shared cache folder
            os.replace(tmp.name, path)  # whole or not at all, also with another process writing the same design
        except BaseException as err:  # a half-written file goes, also on Ctrl-C; a folder that cannot be written
            if tmp is not None:
                with contextlib.suppress(OSError):
                    os.unlink(tmp.name)
            if not isinstance(err, OSError):
                raise
    return unit


def nominal_setup(setup: Setup) -> np.ndarray:
    return np.array([setup.plant.nominal_row()], dtype=float)


def _run(setup: Setup, q, setups: np.ndarray, by_tutor: bool, trajectory: bool):
    from . import kernel  # numba: imported where it runs, not by whoever validates a set-up
    from .agents import kernel_grid, kernel_parameters, plant_parameters

    p = setup.plant
    fp, ip = kernel_parameters(setup)
    params = kernel.PLANT_PARAMS[p.name]
    perturbed = np.array([params.index(n) for n in p.perturbed], dtype=np.int64)
    n = setups.shape[0]
    k_g, e_g, goal = np.empty(n, dtype=np.int64), np.empty(n), np.empty(n, dtype=np.bool_)
    traj = np.empty((setup.steps + 1, len(p.state) + 1) if trajectory else (0, len(p.state) + 1))
    q = np.zeros((1, 1)) if q is None else np.ascontiguousarray(q.reshape(-1, setup.grid.shape[-1]))
    kernel.rollouts(q, *kernel_grid(setup), fp, ip, plant_parameters(setup), perturbed,
                    np.ascontiguousarray(setups, dtype=float), by_tutor, k_g, e_g, goal, traj)
    return k_g, e_g / p.x_max, goal, (traj if trajectory else None)


def rollouts(setup: Setup, q: np.ndarray, setups: np.ndarray, trajectory: bool = False):
    """Greedy rollouts from each row of setups. Returns (k_g, e_g / x_max, goal, trajectory or None);
    k_g is -1 and e_g NaN where the goal is not reached. The trajectory's columns: the plant's observed state,
    then u (NaN in the last row, and everywhere after a termination)."""
    return _run(setup, q, setups, False, trajectory)


def tutor_competence(setup: Setup, setups: np.ndarray):
    """The tutor alone (its nominal action: no exploration, no learning) from each row of setups, as
    ``rollouts`` does for a learned policy: (k_g, e_g / x_max, goal). It depends on the set-up only, not
    on a session: one evaluation per set-up tells how good the tutor is on its own. The tutor keeps its own
    gain and model; the plant's perturbed constants are the row's."""
    return _run(setup, None, setups, True, False)[:3]
