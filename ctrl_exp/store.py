"""The results store: one folder per set-up under results_dir, named by a hash of what determines it.

A set-up is written into a hidden temporary folder and renamed into place when complete: a folder
without the ``.`` prefix is complete, whatever moment a process was killed at. Computing a set-up holds
a lock file, so that two jobs of a multirun with the same identity compute it once.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import os
import shutil
import socket
import uuid
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import yaml

from .agents import Setup
from .errors import ConfigError

STORE_VERSION = 1


class StoreError(ConfigError):
    """A file of the store that cannot be read: named, with what to do about it."""

    def __init__(self, path, problem: str):
        super().__init__("results_dir", str(path), problem, message=f"results store: {path}: {problem}")


def identity(setup: Setup, sessions: int, seed: int, robustness: dict) -> dict:
    """Everything that changes a set-up's numbers, and nothing else (omega only for pCTQL, the tutor
    only where it is used)."""
    d = {
        "store_version": STORE_VERSION, "agent": setup.agent,
        "reward": setup.reward.identity(setup.plant.gym_reward_weights),
        "plant": setup.plant.identity(),  # the pendulum's has no name: the paper's set-ups keep their keys
        "grid": setup.grid.named(),
        "eps_rl": setup.eps_rl, "gamma": setup.gamma, "alpha_scale": setup.alpha_scale,
        "episodes": setup.episodes, "steps": setup.steps, "eta_fraction": setup.eta_fraction,
        "n_minus": setup.n_minus, "sessions": sessions, "seed": seed, "robustness": robustness,
    }
    if setup.agent != "ql":
        d["tutor"] = {"k": list(setup.k), "eps_c": setup.eps_c}
        if setup.tutor != "linear":  # only new components add keys: the paper's set-ups keep their identity
            d["tutor"].update(kind=setup.tutor, switch_angle=setup.switch_angle)
            if setup.tutor == "energy":
                d["tutor"].update(pump_gain=setup.pump_gain, model=list(setup.believed))
    if setup.learner != "q":
        d["learner"] = setup.learner
    # the ablation's switches: in the identity only when not the paper's, so the paper's keys stay
    if setup.agent != "ql" and setup.tutor_action != "nearest":
        d["tutor"]["action"] = setup.tutor_action
    if setup.agent == "ctql" and setup.state_threshold != 0.0:
        d["state_threshold"] = setup.state_threshold
    if setup.q_init != 0.0:
        d["q_init"] = setup.q_init
    if setup.agent == "pctql":
        d["omega"] = setup.omega
    return d


def key(setup: Setup, ident: dict) -> str:
    digest = hashlib.sha256(json.dumps(ident, sort_keys=True).encode()).hexdigest()[:12]
    omega = f"-w{setup.omega:g}" if setup.agent == "pctql" else ""
    learner = "" if setup.learner == "q" else f"-{setup.learner.replace('_', '')}"
    return f"{setup.agent}{learner}-{setup.reward.name}{omega}-{digest}"


def prepare(results_dir) -> Path:
    """The store folder, created if needed; a one-line error if it cannot be written."""
    path = Path(results_dir)
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / f".probe-{uuid.uuid4().hex}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as err:
        raise ConfigError("results_dir", str(results_dir), f"a writable directory ({err.strerror})") from None
    locks = path / ".locks"
    if locks.exists() and not locks.is_dir():
        raise StoreError(locks, "a file where the store keeps its lock folder; move it away (it is not ctrl-exp's)")
    _clean_stale(path)
    return path


def check_slot(results_dir: Path, k: str, force: bool) -> None:
    """Refuse to replace what is not a complete set-up of ours: a user's file or folder is never moved."""
    final = results_dir / k
    if final.exists() and (not final.is_dir() or not (final / "meta.json").is_file()):
        what = "a file" if not final.is_dir() else "a folder without meta.json (not a complete set-up)"
        raise StoreError(final, f"{what} where this set-up goes; move it away (ctrl-exp never moves what it did "
                                "not write)")


def _host() -> str:
    return socket.gethostname().replace("-", "_")  # names below are split on "-"


def _private_name(kind: str, k: str) -> str:
    """A hidden folder name that says which set-up, host and process it belongs to."""
    return f".{kind}-{k}-{_host()}-{os.getpid()}-{uuid.uuid4().hex[:8]}"


def _dead_owner(folder: Path) -> bool:
    """True when the folder's process ran on this host and is gone."""
    parts = folder.name.rsplit("-", 3)
    if len(parts) != 4 or parts[1] != _host() or not parts[2].isdigit():
        return False
    try:
        os.kill(int(parts[2]), 0)
    except ProcessLookupError:
        return True
    except PermissionError:
        pass
    return False


def _clean_stale(path: Path) -> None:
    """Tidy up after processes killed while writing: drop their unfinished set-ups, and put back a
    complete set-up that a forced recomputation had moved aside but not yet replaced."""
    for tmp in path.glob(".tmp-*"):
        if _dead_owner(tmp):
            shutil.rmtree(tmp, ignore_errors=True)
    for old in path.glob(".old-*"):
        if _dead_owner(old):
            final = path / old.name[len(".old-"):].rsplit("-", 3)[0]
            try:
                if final.exists():
                    shutil.rmtree(old)
                else:
                    os.rename(old, final)
            except OSError:  # another process tidied it first
                pass


def is_complete(results_dir: Path, k: str) -> bool:
    return (results_dir / k / "meta.json").is_file()


@contextlib.contextmanager
def locked(results_dir: Path, keys: list[str]):
    """Exclusive locks on the given set-ups, taken in sorted order (no deadlock between jobs)."""
    lock_dir = results_dir / ".locks"
    lock_dir.mkdir(exist_ok=True)
    handles = []
    try:
        for k in sorted(set(keys)):
            f = open(lock_dir / f"{k}.lock", "w")
            fcntl.flock(f, fcntl.LOCK_EX)
            handles.append(f)
        yield
    finally:
        for f in handles:
            fcntl.flock(f, fcntl.LOCK_UN)
            f.close()


PROVENANCE = ".provenance"  # <results_dir>/.provenance/<key>.json: when, where and how fast a set-up was computed


def write_setup(results_dir: Path, k: str, config: dict, tables: dict[str, pa.Table], q_tables: np.ndarray,
                meta: dict) -> Path:
    """Write a complete set-up atomically; an existing one is replaced only after the new one is whole.

    ``meta["provenance"]`` (what changes from run to run: timings, host, workers, git commit) is not part of
    the set-up folder, whose bytes are then a function of the configuration and the code: it goes to
    ``<results_dir>/.provenance/<key>.json`` (hidden, like the store's locks; the DVC pipeline ignores it)."""
    meta = dict(meta)
    provenance = meta.pop("provenance", None)
    tmp = results_dir / _private_name("tmp", k)
    tmp.mkdir()
    (tmp / "config.yaml").write_text(yaml.safe_dump(config, sort_keys=True))
    for name, table in tables.items():
        pq.write_table(table, tmp / f"{name}.parquet", compression="zstd")
    np.save(tmp / "q_tables.npy", q_tables)
    (tmp / "meta.json").write_text(json.dumps(meta, indent=2, sort_keys=True))
    if provenance is not None:  # before the set-up appears: a complete set-up has its provenance
        folder = results_dir / PROVENANCE
        folder.mkdir(exist_ok=True)
        part = folder / f"{_private_name('tmp', k)}.json"
        part.write_text(json.dumps({"key": k, **provenance}, indent=2, sort_keys=True))
        os.replace(part, folder / f"{k}.json")
    final = results_dir / k
    if final.exists():
        trash = results_dir / _private_name("old", k)
        os.rename(final, trash)
        os.rename(tmp, final)
        shutil.rmtree(trash)
    else:
        os.rename(tmp, final)
    return final


# ---- Arrow columns to and from numpy, without pandas ---------------------------------------------------
# pyarrow imports pandas (~0.4 s, a fifth of a small command) the first time it converts numpy data (pa.array,
# to_numpy) or reads through its dataset module (pq.read_table). Writing a set-up and printing its summary need
# pandas nowhere, so the store builds and reads the columns of its tables from their Arrow buffers: the same
# arrays, so the same Parquet bytes.
def column(values, missing: np.ndarray | None = None) -> pa.Array:
    """A numeric or boolean numpy array as an Arrow array; missing: True where the entry is null."""
    v = np.ascontiguousarray(values)
    if v.dtype == np.bool_:
        type_, data = pa.bool_(), np.packbits(v, bitorder="little")
    else:
        type_, data = pa.from_numpy_dtype(v.dtype), v
    validity, nulls = None, 0
    if missing is not None and missing.any():
        validity, nulls = pa.py_buffer(np.packbits(~missing, bitorder="little")), int(missing.sum())
    return pa.Array.from_buffers(type_, len(v), [validity, pa.py_buffer(data)], null_count=nulls)


def strings(values: list[str]) -> pa.Array:
    """A list of str as an Arrow string array."""
    encoded = [s.encode() for s in values]
    offsets = np.zeros(len(encoded) + 1, dtype=np.int32)
    np.cumsum([len(b) for b in encoded], out=offsets[1:])
    return pa.Array.from_buffers(pa.string(), len(encoded), [None, pa.py_buffer(offsets),
                                                              pa.py_buffer(b"".join(encoded))])


def repeated(value: str, n: int) -> pa.Array:
    """``strings([value] * n)``, the same buffers, without encoding n strings (100,000 rows: 15 ms)."""
    encoded = value.encode()
    offsets = np.arange(n + 1, dtype=np.int64) * len(encoded)
    if offsets[-1] > np.iinfo(np.int32).max:  # Arrow's string array (int32 offsets)
        raise ValueError(f"a string column of {offsets[-1]} bytes: Arrow's string arrays hold at most 2 GiB")
    return pa.Array.from_buffers(pa.string(), n, [None, pa.py_buffer(offsets.astype(np.int32)),
                                                  pa.py_buffer(encoded * n)])


def table(columns: dict) -> pa.Table:
    """A table of named columns: Arrow arrays, lists of str, or numpy arrays (no nulls)."""
    arrays = [c if isinstance(c, pa.Array) else strings(c) if isinstance(c, list) else column(c)
              for c in columns.values()]
    return pa.Table.from_arrays(arrays, names=list(columns))


_NUMPY = {pa.int32(): np.int32, pa.int64(): np.int64, pa.float64(): np.float64}
_DAMAGED = "delete the set-up folder or rerun with force=true"


def read_columns(setup_dir: Path, name: str, columns: dict[str, pa.DataType]) -> dict[str, np.ndarray]:
    """Columns of a stored table as numpy arrays (see column()), each of the type the store writes and without
    nulls; anything else is a damaged store, named in one line."""
    path = Path(setup_dir) / f"{name}.parquet"
    if not path.is_file():
        raise StoreError(path, ("a folder, not a file" if path.is_dir() else "missing") + f"; {_DAMAGED}")
    try:
        f = pq.ParquetFile(path)
        names = f.schema_arrow.names
        lacking = [c for c in columns if names.count(c) != 1]
        if lacking:
            raise StoreError(path, f"lacks the columns {lacking} (or has them twice); {_DAMAGED}")
        t = f.read(columns=list(columns))
    except (pa.ArrowException, OSError) as err:
        raise StoreError(path, f"not a readable Parquet file ({str(err).splitlines()[0]}); {_DAMAGED}") from None
    out = {}
    for c, type_ in columns.items():
        a = t.column(c).combine_chunks()
        if a.null_count or a.type != type_:
            raise StoreError(path, f"column {c} is {a.type} with {a.null_count} null(s), where the store writes "
                                   f"{type_} without nulls; {_DAMAGED}")
        data = a.buffers()[1]
        if a.type == pa.bool_():
            bits = np.unpackbits(np.frombuffer(data, np.uint8), bitorder="little")
            out[c] = bits[a.offset:a.offset + len(a)].astype(bool)
        else:
            out[c] = np.frombuffer(data, _NUMPY[a.type])[a.offset:a.offset + len(a)].copy()
    return out


def check_episodes(setup_dir: Path, session: np.ndarray, j: np.ndarray, meta: dict) -> None:
    """That a stored episodes table is as the runner writes it: every session's episodes in order (meta.json's
    sessions x episodes rows) and finite returns (a NaN is never stored)."""
    s, e = meta.get("sessions"), meta.get("episodes")
    path = Path(setup_dir) / "episodes.parquet"
    if not (isinstance(s, int) and isinstance(e, int) and s > 0 and e > 0 and len(session) == s * e
            and np.array_equal(session, np.repeat(np.arange(s), e))):
        raise StoreError(path, f"its rows are not the {s} x {e} (sessions x episodes) of meta.json; {_DAMAGED}")
    if not np.isfinite(j).all():
        raise StoreError(path, f"J holds NaN or inf; {_DAMAGED}")


def read_table(setup_dir: Path, name: str, columns=None) -> pa.Table:
    path = Path(setup_dir) / f"{name}.parquet"
    if not path.is_file():
        raise StoreError(path, "missing; delete the set-up folder or rerun with force=true")
    try:
        return pq.read_table(path, columns=columns)
    except (pa.ArrowException, OSError) as err:
        raise StoreError(path, f"not a readable Parquet file ({str(err).splitlines()[0]}); "
                               "delete the set-up folder or rerun with force=true") from None


def read_meta(setup_dir: Path, required=("label",)) -> dict:
    path = Path(setup_dir) / "meta.json"
    try:
        meta = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise StoreError(path, f"unreadable metadata ({err})") from None
    missing = [k for k in required if not isinstance(meta, dict) or k not in meta]
    if missing:
        raise StoreError(path, f"lacks the keys {missing}; delete the set-up folder or rerun it with force=true")
    return meta


def list_setups(results_dir) -> list[Path]:
    path = Path(results_dir)
    if not path.is_dir():
        raise ConfigError("results_dir", str(results_dir), "an existing results store folder")
    return sorted(p for p in path.iterdir() if p.is_dir() and not p.name.startswith(".")
                  and (p / "meta.json").is_file())
