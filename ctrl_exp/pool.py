"""The worker processes that compute sessions: one pool per command, shared by every set-up it computes.

The pool runs the calls the runner queues per set-up (its sessions, its tutor-alone evaluation) and knows nothing
else of them. A session is a pure function of (set-up, seed, session index, robustness design)
(``session.run_session``), so where and when it runs changes no bit. Queuing the sessions of every set-up of a
command at once, before the first is needed, keeps every core busy to the end: waiting at the end of each set-up
(or, in a multirun, of each job) for its slowest session is what left a core idle. The pool only computes; the
process that owns the store (its locks, its writes) takes the results in the set-ups' order and writes each set-up.
"""

from __future__ import annotations

import contextlib
import os
import signal
import warnings
from concurrent.futures import Future
from pathlib import Path

_CURRENT: SessionPool | None = None  # the pool of a running multirun launcher (hydra/launcher=cores)
_EARLY: SessionPool | None = None  # started by the command line's preflight for that launcher (start_early)


class SessionPool:
    """Calls queued per set-up, ``where`` = (results folder, set-up key): the key is a hash of everything the
    numbers depend on (identity.of), so two set-ups with one key are one computation."""

    def __init__(self, workers: int, warm_up=None):
        # loky (joblib's process executor): workers that survive a crashed task and stop with the process
        from joblib.externals.loky import get_reusable_executor

        self.workers = workers
        # loky's resource tracker (a process it starts now, with this environment) notes on stderr the semaphores
        # it frees after workers are killed on Ctrl-C (close): after the one "interrupted" line, nothing of ours
        note = "ignore:resource_tracker:UserWarning"
        if note not in os.environ.get("PYTHONWARNINGS", ""):
            os.environ["PYTHONWARNINGS"] = ",".join(filter(None, [os.environ.get("PYTHONWARNINGS"), note]))
        # loky restarts a worker whose memory grew 300 MB past its first call (its "memory leak" guard): a DQN
        # worker's JAX programs do. The worker returns its result first and a new one takes the queue, so nothing is
        # lost; loky's warning about it would read as a fault
        warnings.filterwarnings("ignore", "A worker stopped while some jobs were given to the executor",
                                UserWarning)
        self._executor = get_reusable_executor(max_workers=workers, initializer=watch_parent, initargs=(os.getpid(),))
        self._queued: dict[tuple[str, str], list[Future]] = {}
        if warm_up is not None:
            # a call per worker, first in the queue: the workers start and load what the calls need (the compiled
            # kernel, ~1 s each) while this process still plans what to queue (a robustness design imports pyDOE)
            for _ in range(workers):
                self._executor.submit(warm_up)

    def queued(self, results_dir: Path, key: str) -> bool:
        return (str(results_dir), key) in self._queued

    def submit(self, results_dir: Path, key: str, calls: list[tuple]) -> None:
        """Queue one set-up's calls, (function, *arguments) each."""
        self._queued[(str(results_dir), key)] = [self._executor.submit(fn, *args) for fn, *args in calls]

    def take(self, results_dir: Path, key: str) -> list[Future]:
        """One queued set-up's futures, in the order of its calls."""
        return self._queued.pop((str(results_dir), key))

    def close(self, interrupted: bool = False) -> None:
        """Drop what nobody took (a set-up another process completed meanwhile). Interrupted (Ctrl-C, an error):
        stop the workers now, which would otherwise go on with the sessions they hold after this process ends."""
        if interrupted:
            # the workers first, at once (loky's own shutdown(kill_workers=True) races with its manager thread,
            # which then prints a KeyError); loky then fails the pending futures (never cancel them first)
            for worker in list(getattr(self._executor, "_processes", {}).values()):
                os.kill(worker.pid, signal.SIGKILL)
            self._executor.shutdown(wait=True)
        else:
            for futures in self._queued.values():
                for f in futures:
                    f.cancel()
        self._queued.clear()


PARENT_POLL_SECONDS = 0.5


def watch_parent(parent: int) -> None:
    """A worker's first call: end this worker when the process that started it is gone. Whatever ends the command
    (kill -9 included, which no handler sees), its workers end within PARENT_POLL_SECONDS, never to go on computing
    sessions nobody will store (loky's workers waited for their next call for many minutes, ~180 MB each).

    It also ignores SIGINT: a Ctrl-C in a terminal reaches the whole process group, and the command ends its workers
    itself (SessionPool.close); a worker interrupted while it waits for a call printed the start of a traceback
    ("Process LokyProcess-2:") beside the command's one line (seen once in CI)."""
    import threading
    import time

    signal.signal(signal.SIGINT, signal.SIG_IGN)

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(PARENT_POLL_SECONDS)
        os._exit(1)

    threading.Thread(target=watch, name="ctrl-exp-parent-watch", daemon=True).start()


# a worker's start: Python, loky and the compiled kernel loaded, ~1.2 s of CPU on the reference machine
# (docs/performance.md); a worker is started for each such span of estimated computing, so one never costs more than it
# computes
WORKER_START_SECONDS = 1.0
NS_PER_STEP = 70  # a session's learning or greedy evaluation step on the reference 2-core machine (docs/performance.md)
NS_PER_STEP_DQN = 60_000  # a DQN session's learning step, ten sessions batched (docs/performance.md)


def workers_for(n_jobs) -> int | None:
    """The most workers ``n_jobs`` allows (null: as the work pays for, at most every core; -1: every core; N: N);
    None for a value that is refused."""
    if n_jobs is None:
        return os.cpu_count() or 1
    if not isinstance(n_jobs, int) or isinstance(n_jobs, bool) or not (n_jobs >= 1 or n_jobs == -1):
        return None
    return (os.cpu_count() or 1) if n_jobs == -1 else n_jobs


def checked_workers(n_jobs) -> int:
    """The most workers of the cores launcher, or its one-line refusal of ``hydra.launcher.n_jobs`` (ConfigError)."""
    from .errors import check

    workers = workers_for(n_jobs)
    check(workers is not None, "hydra.launcher.n_jobs", n_jobs,
          "null (as many workers as the work pays for), -1 (every core) or an integer >= 1")
    return workers


def worth(most: int, sessions: int, seconds: float) -> int:
    """Workers for ``sessions`` sessions of ``seconds`` estimated computing in all, with null jobs / n_jobs: at most
    ``most``, at most one per session, one per WORKER_START_SECONDS of computing, at least one. A tiny sweep then
    runs on one worker instead of waiting for every core's ~1.2 s start (on 2 cores, the start of a second worker
    slowed the launching process's own work, which is what a tiny sweep waits for)."""
    return max(1, min(most, sessions, int(seconds // WORKER_START_SECONDS)))


def check_job(cfg) -> None:
    """A job of a multirun through the cores launcher: its ``jobs`` must stay null (ConfigError)."""
    from .errors import check

    check(cfg.get("jobs") is None, "jobs", cfg.get("jobs"), "null in a multirun through hydra/launcher=cores, whose "
          "jobs share its workers: set hydra.launcher.n_jobs instead")


def current() -> SessionPool | None:
    return _CURRENT


@contextlib.contextmanager
def opened(workers: int, warm_up=None):
    """A pool for the duration of a block; its workers are killed if the block is interrupted. warm_up: a call
    each worker makes first (see SessionPool)."""
    pool = SessionPool(workers, warm_up)
    try:
        yield pool
    except BaseException:
        pool.close(interrupted=True)
        raise
    pool.close()


@contextlib.contextmanager
def shared(workers: int, warm_up=None):
    """The pool of a multirun's jobs while they run in this process (``current()`` then returns it): the one the
    preflight started for them (from the same ``n_jobs``, with the workers it found the jobs' work pays for), else
    a new one of ``workers``."""
    global _CURRENT
    if _EARLY is not None:
        _CURRENT = _EARLY
        try:
            yield _EARLY
        finally:
            _CURRENT = None
        return
    with opened(workers, warm_up) as pool:
        _CURRENT = pool
        try:
            yield pool
        finally:
            _CURRENT = None


def early() -> SessionPool | None:
    """The pool the command line's preflight started, if any (start_early)."""
    return _EARLY


def start_early(workers: int, warm_up=None) -> SessionPool:
    """The pool of a cores multirun, started by the command line's preflight (once its first job is checked, or once
    every job is): its workers start (~1.2 s each) and compute the first sessions while the preflight checks the
    other jobs and Hydra composes them again and launches them. The launcher takes it (``shared``); the command
    closes it (``early_closed``)."""
    global _EARLY
    _EARLY = SessionPool(workers, warm_up)
    return _EARLY


def drop_early() -> None:
    """Stop the preflight's pool before anything is queued (its workers killed: start_pool wants more of them)."""
    global _EARLY
    if _EARLY is not None:
        _EARLY.close(interrupted=True)
        _EARLY = None


@contextlib.contextmanager
def early_closed():
    """Around the command: the preflight's pool, if any, closed at the end (its workers killed on an error or
    Ctrl-C, as ``opened`` does)."""
    global _EARLY
    try:
        yield
    except BaseException:
        if _EARLY is not None:
            _EARLY.close(interrupted=True)
        raise
    else:
        if _EARLY is not None:
            _EARLY.close()
    finally:
        _EARLY = None
