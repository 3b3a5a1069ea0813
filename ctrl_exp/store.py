"""The results store: one folder per set-up under results_dir, named by a hash of what determines it, and in it
one part per session.

```
<results_dir>/<key>/                 a set-up (its key: identity.of, which has no session count)
    config.yaml meta.json            what it is (the identity; the label and the versions)
    tutor.parquet                    the tutor alone (a tutored set-up; it has no session)
    manifest.json                    the files above: name, size, sha256
    sessions/00000/ ... 00009/       one part per session: episodes, control and trajectories tables, q.npy
        manifest.json                its files: name, size, sha256
```

Session s of a set-up draws the same random stream whatever the session count (``agents.session_rng``), so
``sessions=20`` after ``sessions=10`` computes sessions 10-19 only and gives the bytes of ``sessions=20`` at once.
Everything is written into a hidden temporary folder and renamed into place when complete, its manifest written
before the rename: a folder without the ``.`` prefix is complete, whatever moment a process was killed at. A part is
served only when its files match its manifest (sizes on every reuse, sha256 when read for a report or with
``verify=true``). Computing a set-up holds a lock file, so that two jobs with the same identity compute it once.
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

from .errors import ConfigError

SESSIONS = "sessions"  # a set-up's folder of session parts
MANIFEST = "manifest.json"
Q_FILE = "q.npy"
_DAMAGED = "rerun with force=true to recompute it (or delete the set-up folder)"


class StoreError(ConfigError):
    """A file of the store that cannot be read: named, with what to do about it."""

    def __init__(self, path, problem: str):
        super().__init__("results_dir", str(path), problem, message=f"results store: {path}: {problem}")


def prepare(results_dir) -> Path:
    """The store folder, created if needed; a one-line error if it cannot be written or is not a store's place."""
    path = Path(results_dir)
    _check_place(path, results_dir)
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / f".probe-{uuid.uuid4().hex}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as err:
        raise ConfigError("results_dir", str(results_dir), f"a writable directory ({err.strerror})") from None
    for name in (".locks", PROVENANCE):
        if (path / name).exists() and not (path / name).is_dir():
            raise StoreError(path / name, "a file where the store keeps its own folder; move it away (it is not "
                                          "ctrl-exp's)")
    _clean_stale(path)
    return path


def _check_place(path: Path, written) -> None:
    """A store is never made inside another store's set-up folder or its hidden folders (.locks, .provenance, a
    folder being written): the report would take it for damage, a forced rerun would delete it."""
    absolute = path.resolve()
    for parent in [absolute, *absolute.parents]:
        inside_setup = (parent / "config.yaml").is_file() and (parent / "meta.json").is_file() and parent != absolute
        hidden = parent.name.startswith(".") and (parent.parent / ".locks").is_dir()
        if inside_setup or hidden or (parent != absolute and parent.name == SESSIONS
                                      and (parent.parent / "meta.json").is_file()):
            raise ConfigError("results_dir", str(written), "", message=(
                f"results_dir={written} is not allowed: expected a folder outside any store's set-up and hidden "
                f"folders ({parent} is {'a set-up of a store' if inside_setup else 'part of a store'})"))


def check_slot(results_dir: Path, k: str, force: bool) -> None:
    """Refuse to replace what is not a set-up of ours: a user's file or folder is never moved."""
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
    """Tidy up after processes killed while writing: drop their unfinished set-ups and session parts, and put back a
    complete set-up that a forced recomputation had moved aside but not yet replaced."""
    for tmp in [*path.glob(".tmp-*"), *path.glob(f"*/{SESSIONS}/.tmp-*")]:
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
    """Whether the set-up's own files are there (its sessions are parts: ``stored_sessions``)."""
    return (results_dir / k / "meta.json").is_file()


# ---- manifests: what a folder of the store holds, checked before it is served ------------------------------------
def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def write_manifest(folder: Path) -> None:
    """manifest.json: every file of the folder (not its sub-folders) with its size and sha256."""
    files = {f.name: {"size": f.stat().st_size, "sha256": _sha256(f)}
             for f in sorted(folder.iterdir()) if f.is_file() and f.name != MANIFEST}
    (folder / MANIFEST).write_text(json.dumps({"files": files}, indent=1, sort_keys=True))


def verify(folder: Path, hashes: bool = False) -> None:
    """That a folder holds exactly its manifest's files with their sizes (and, with hashes, their sha256); else a
    StoreError naming the folder, the file and what to do. Never served or skipped silently."""
    path = folder / MANIFEST
    try:
        files = json.loads(path.read_text())["files"]
        assert isinstance(files, dict) and all(isinstance(v, dict) for v in files.values())
    except (OSError, ValueError, KeyError, TypeError, AssertionError):
        raise StoreError(path, f"missing or unreadable, so nothing in {folder.name} can be trusted; "
                               f"{_DAMAGED}") from None
    present = {f.name for f in folder.iterdir() if f.is_file() and f.name != MANIFEST}
    for name in sorted(set(files) | present):
        f, want = folder / name, files.get(name)
        if want is None:
            raise StoreError(f, f"not in its folder's manifest (not written by ctrl-exp); {_DAMAGED}")
        if not f.is_file():
            raise StoreError(f, f"missing (its manifest lists it); {_DAMAGED}")
        size = f.stat().st_size
        if size != want.get("size"):
            raise StoreError(f, f"{size} bytes where its manifest says {want.get('size')}; {_DAMAGED}")
        if hashes and _sha256(f) != want.get("sha256"):
            raise StoreError(f, f"its sha256 differs from its manifest's (the file was changed); {_DAMAGED}")


def part_dir(setup_dir: Path, session: int) -> Path:
    return Path(setup_dir) / SESSIONS / f"{session:05d}"


def stored_sessions(setup_dir: Path) -> list[int]:
    """The session indices with a part in the set-up folder (not yet verified), sorted."""
    folder = Path(setup_dir) / SESSIONS
    if not folder.is_dir():
        return []
    return sorted(int(p.name) for p in folder.iterdir()
                  if p.is_dir() and p.name.isdigit() and p.name == part_dir(setup_dir, int(p.name)).name)


def check_stored(setup_dir: Path, sessions, hashes: bool = False) -> None:
    """The set-up's own files and the parts of these sessions match their manifests (see verify)."""
    verify(Path(setup_dir), hashes)
    for s in sessions:
        verify(part_dir(setup_dir, s), hashes)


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
SEQUENTIAL = ".sequential"  # <results_dir>/.sequential/<key>.json: a sessions=auto run's decisions for a set-up


def write_json(path: Path, data: dict) -> None:
    """A small JSON file, whole or not at all (a temporary file beside it, renamed over it)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex}.tmp")
    try:
        tmp.write_text(json.dumps(data, indent=2, sort_keys=True) + "\n")
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def read_sequential(results_dir: Path, k: str) -> dict | None:
    """The decisions of the last sessions=auto run of set-up k, or None."""
    path = Path(results_dir) / SEQUENTIAL / f"{k}.json"
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def _write_part(folder: Path, tables: dict[str, pa.Table], q: np.ndarray) -> None:
    folder.mkdir(parents=True)
    for name, t in tables.items():
        pq.write_table(t, folder / f"{name}.parquet", compression="zstd")
    np.save(folder / Q_FILE, q)
    write_manifest(folder)


def write_setup(results_dir: Path, k: str, config: dict, tables: dict[str, pa.Table],
                parts: dict[int, tuple[dict[str, pa.Table], np.ndarray]], meta: dict, replace: bool) -> Path:
    """_write_setup, where a write that fails (a full disk, a folder made unwritable, a quota) is one line naming the
    set-up, its temporary folders removed and its provenance entry taken back: nothing of it is visible, and what
    was complete before stays."""
    tmp: list[Path] = []
    provenance = results_dir / PROVENANCE / f"{k}.json"
    before = provenance.read_bytes() if provenance.is_file() else None
    try:
        return _write_setup(results_dir, k, config, tables, parts, meta, replace, tmp)
    except OSError as err:
        for path in tmp:
            if path.is_dir():
                shutil.rmtree(path, ignore_errors=True)
            else:
                path.unlink(missing_ok=True)
        with contextlib.suppress(OSError):  # the provenance names only writes that landed
            provenance.unlink(missing_ok=True) if before is None else provenance.write_bytes(before)
        why = err.strerror or str(err)
        raise StoreError(results_dir / k, f"could not be written ({why}{': ' + err.filename if err.filename else ''}"
                                          "); nothing of this write is visible and what was stored before is as it "
                                          "was: free space or fix the folder's permissions, then rerun") from None


def _write_setup(results_dir: Path, k: str, config: dict, tables: dict[str, pa.Table],
                 parts: dict[int, tuple[dict[str, pa.Table], np.ndarray]], meta: dict, replace: bool,
                 tmp_folders: list[Path]) -> Path:
    """Write a set-up's sessions (``parts``: session -> its tables and Q-table), atomically each.

    A set-up not yet stored (or replaced: ``replace``, a forced recomputation) is written whole, its own files
    (config, meta, ``tables``: the tutor alone) and its parts, into a hidden folder renamed into place; an existing
    one is replaced only after the new one is whole. Otherwise each part goes into ``sessions/`` by a rename of its
    own, and the set-up's files stay as they are (the same identity: the same bytes).

    ``meta["provenance"]`` (timings, host, workers, git commit: what changes from run to run) goes to
    ``<results_dir>/.provenance/<key>.json``, one entry per write, outside the set-up folder, whose bytes are then a
    function of the configuration and the code (the DVC pipeline hashes them)."""
    meta = dict(meta)
    provenance = meta.pop("provenance", None)
    final = results_dir / k
    if provenance is not None:  # before the set-up or its parts appear: what is there has its provenance
        folder = results_dir / PROVENANCE
        folder.mkdir(exist_ok=True)
        old = folder / f"{k}.json"
        try:
            writes = [] if replace or not final.exists() else json.loads(old.read_text()).get("writes", [])
        except (OSError, ValueError, AttributeError):
            writes = []
        part = folder / f"{_private_name('tmp', k)}.json"
        tmp_folders.append(part)
        part.write_text(json.dumps({"key": k, "writes": [*writes, {"sessions": sorted(parts), **provenance}]},
                                   indent=2, sort_keys=True))
        os.replace(part, old)
    if final.exists() and not replace:
        for s, (t, q) in sorted(parts.items()):
            tmp = final / SESSIONS / _private_name("tmp", k)
            tmp_folders.append(tmp)
            _write_part(tmp, t, q)
            os.rename(tmp, part_dir(final, s))  # a missing part only (Plan.need): an existing one is never replaced
        return final
    tmp = results_dir / _private_name("tmp", k)
    tmp_folders.append(tmp)
    tmp.mkdir()
    (tmp / "config.yaml").write_text(yaml.safe_dump(config, sort_keys=True))
    for name, t in tables.items():
        pq.write_table(t, tmp / f"{name}.parquet", compression="zstd")
    (tmp / "meta.json").write_text(json.dumps(meta, indent=2, sort_keys=True))
    write_manifest(tmp)
    for s, (t, q) in sorted(parts.items()):
        _write_part(part_dir(tmp, s), t, q)
    if final.exists():
        trash = results_dir / _private_name("old", k)
        os.rename(final, trash)
        try:
            os.rename(tmp, final)
        except OSError:
            os.rename(trash, final)  # the complete set-up it replaced stays
            raise
        shutil.rmtree(trash, ignore_errors=True)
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


def read_columns(folder: Path, name: str, columns: dict[str, pa.DataType]) -> dict[str, np.ndarray]:
    """Columns of a stored table (a set-up's or a part's) as numpy arrays (see column()), each of the type the store
    writes and without nulls; anything else is a damaged store, named in one line."""
    path = Path(folder) / f"{name}.parquet"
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


def read_session_columns(setup_dir: Path, name: str, columns: dict[str, pa.DataType],
                         sessions: list[int]) -> dict[str, np.ndarray]:
    """read_columns of a part table (episodes, control, trajectories) over these sessions, in their order."""
    reads = [read_columns(part_dir(setup_dir, s), name, columns) for s in sessions]
    return {c: np.concatenate([r[c] for r in reads]) for c in columns}


def check_episodes(setup_dir: Path, session: np.ndarray, j: np.ndarray, sessions: list[int], episodes) -> None:
    """That stored episodes are as the runner writes them: each session's episodes in order (``episodes`` rows a
    part, meta.json's) and finite returns (a NaN is never stored)."""
    e = episodes
    path = Path(setup_dir) / SESSIONS
    if not (isinstance(e, int) and e > 0 and len(session) == len(sessions) * e
            and np.array_equal(session, np.repeat(np.asarray(sessions, dtype=session.dtype), e))):
        raise StoreError(path, f"the episodes of sessions {ranges(sessions)} are not {e} rows each, in order (meta."
                               f"json's episodes); {_DAMAGED}")
    if not np.isfinite(j).all():
        raise StoreError(path, f"J holds NaN or inf; {_DAMAGED}")


def ranges(sessions: list[int]) -> str:
    """0-9, 12 (a list of indices, for a message)."""
    out, run = [], []
    for s in sessions:
        if run and s != run[-1] + 1:
            out.append(run)
            run = []
        run.append(s)
    out += [run] if run else []
    return ", ".join(f"{r[0]}-{r[-1]}" if len(r) > 1 else str(r[0]) for r in out) or "none"


def read_table(folder: Path, name: str, columns=None) -> pa.Table:
    path = Path(folder) / f"{name}.parquet"
    if not path.is_file():
        raise StoreError(path, f"missing; {_DAMAGED}")
    try:
        return pq.read_table(path, columns=columns)
    except (pa.ArrowException, OSError) as err:
        raise StoreError(path, f"not a readable Parquet file ({str(err).splitlines()[0]}); {_DAMAGED}") from None


def read_sessions(setup_dir: Path, name: str, sessions: list[int], columns=None) -> pa.Table:
    """A part table over these sessions, in their order (one table, as the runner's rows would be)."""
    parts = [read_table(part_dir(setup_dir, s), name, columns) for s in sessions]
    schemas = [t.schema for t in parts]
    usual = max(schemas, key=lambda x: (schemas.count(x), len(x.names)))  # the other sessions' columns
    for s, t in zip(sessions, parts):
        path = part_dir(setup_dir, s) / f"{name}.parquet"
        if t.num_rows == 0:
            raise StoreError(path, f"has no rows; {_DAMAGED}")
        lacking = [c for c in usual.names if c not in t.schema.names]
        if lacking:
            raise StoreError(path, f"lacks the columns {lacking}; {_DAMAGED}")
        if not t.schema.equals(usual):
            raise StoreError(path, f"its columns are {t.schema.types}, where the other sessions' are "
                                   f"{usual.types}; {_DAMAGED}")
    return pa.concat_tables(parts)


def read_meta(setup_dir: Path, required=("label",)) -> dict:
    path = Path(setup_dir) / "meta.json"
    try:
        meta = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise StoreError(path, f"unreadable metadata ({err})") from None
    missing = [k for k in required if not isinstance(meta, dict) or k not in meta]
    if missing:
        raise StoreError(path, f"lacks the keys {missing}; {_DAMAGED}")
    return meta


def setup_sessions(setup_dir: Path, wanted: int | None = None, hashes: bool = True) -> list[int]:
    """The sessions a reader uses: the first ``wanted`` (None: every stored one), which must be 0 ... n-1 without a
    gap; the set-up's files and those parts verified against their manifests. A StoreError otherwise, in one line
    saying what to run."""
    d = Path(setup_dir)
    stored = stored_sessions(d)
    n = len(stored) if wanted is None else wanted
    if not stored:
        raise StoreError(d, "holds no session (an older store, or its parts were deleted); rerun its command to "
                            "compute them, or delete the set-up folder")
    if stored[:n] != list(range(n)):
        have = ranges(stored)
        raise StoreError(d, f"has the sessions {have}, not 0-{n - 1}; run its command with sessions={n} to compute "
                            "the missing ones")
    check_stored(d, range(n), hashes)
    return list(range(n))
