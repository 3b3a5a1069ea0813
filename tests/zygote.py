"""A fork server for the suite's command lines: ``helpers.cli`` runs each ``python -m ctrl_exp ...`` in a process
forked from one that has already imported the command line and loaded the compiled kernel.

A fresh ``python -m ctrl_exp`` spends about a second before it does any work (importing Hydra, numba and the engine:
~0.5 s; numba loading the cached kernel: ~0.6 s), and the suite starts well over a hundred of them. A forked child
is still a process of its own: its own pid, working folder, environment, ``sys.argv``, standard streams (files, not
a terminal), exit status and interpreter exit (atexit handlers, loky's shutdown); it runs the module with
``runpy`` as ``-m`` does. What it shares with the server is only what every fresh process computes the same way at
import. So a command runs here only where that holds; it runs as a fresh process where:
- its environment differs from the server's in anything but the variables read at call time (``CALL_TIME``): an
  import reads the others (numba's ``NUMBA_*``, numpy's CPU features, the kernel's cache folder);
- its working folder holds a ``ctrl_exp`` package (a clone's code, not this one's);
- ``CTRL_EXP_TEST_FRESH=1`` is set (the whole suite with fresh processes, to check that the two agree), or the
  platform has no ``fork``.
The tests of import-time behaviour (the numba cache folder, numpy's loops, the imports of a run) start their own
processes with ``subprocess``.
"""

from __future__ import annotations

import json
import os
import select
import signal
import subprocess
import sys
import tempfile
import threading
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BASE_ENV = dict(os.environ)  # the suite's environment before the test modules are imported (conftest imports this)
IMPORTED: dict = {}  # what their imports set in it (conftest's pytest_collection_finish)
# read when a command runs, not at import (PYTEST_CURRENT_TEST: pytest's name of the test, read by no command)
CALL_TIME = {"HYDRA_FULL_ERROR", "CTRL_EXP_CACHE_DIR", "CTRL_EXP_HYDRA_SHORTCUTS", "PYTEST_CURRENT_TEST"}


# One tiny session per plant: numba loads its cached kernels (compiling and caching those it has not cached yet).
KERNELS = r'''
import numpy as np
from ctrl_exp.agents import Setup
from ctrl_exp.config import _grid
from ctrl_exp.evaluation import nominal_setup
from ctrl_exp.plants import PLANTS
from ctrl_exp.session import run_session

for name in PLANT_NAMES:
    plant = PLANTS[name]()
    setup = Setup(agent="ql", plant=plant, grid=_grid(plant, None), k=(0.0,) * len(plant.state), episodes=1,
                  steps=1, n_minus=0)
    run_session(setup, 0, 0, np.empty((0, nominal_setup(setup).shape[-1])))
'''


def compile_kernels() -> None:
    """Each plant's kernels compiled into numba's cache, the plants in parallel, before the suite starts its
    processes: a kernel not yet cached is compiled by every process that finds it missing (~10 s a plant), and a
    cold suite starts dozens at once (the workers' fork servers, the launchers' workers, the Slurm tasks). With the
    cache warm this only loads it (~1 s)."""
    from ctrl_exp.plants import PLANTS

    procs = [subprocess.Popen([sys.executable, "-c", f"PLANT_NAMES = [{name!r}]\n" + KERNELS], cwd=ROOT, env=BASE_ENV)
             for name in PLANTS]
    for proc in procs:
        if proc.wait() != 0:
            raise RuntimeError(f"compiling the kernels failed: {proc.args}")


SERVER = r'''
import json, os, runpy, sys, threading

import hydra  # noqa: F401 - what every command imports (ctrl_exp.__main__ itself runpy runs afresh)
import ctrl_exp.hydra_compat, ctrl_exp.preflight, ctrl_exp.runner  # noqa: F401, E401
from ctrl_exp.plants import PLANTS

PLANT_NAMES = list(PLANTS)  # numba's first load of the kernels also sets up its own registries
''' + KERNELS + r'''
assert threading.active_count() == 1, "a thread before fork"
for module in ("pandas", "jax", "matplotlib"):  # imported by some commands only: a fresh process would not have them
    assert module not in sys.modules, module
channel_in, channel_out = os.fdopen(int(sys.argv[1]), "r"), os.fdopen(int(sys.argv[2]), "w")
channel_out.write("ready\n")
channel_out.flush()
for line in channel_in:
    req = json.loads(line)
    pid = os.fork()
    if pid == 0:
        channel_in.close()
        channel_out.close()
        os.chdir(req["cwd"])
        os.environ.clear()
        os.environ.update(req["env"])
        null = os.open(os.devnull, os.O_RDONLY)
        os.dup2(null, 0)
        for fd, path in ((1, req["out"]), (2, req["err"])):
            os.dup2(os.open(path, os.O_WRONLY | os.O_TRUNC), fd)
        sys.argv = [req["module"], *req["args"]]
        runpy.run_module(req["module"], run_name="__main__", alter_sys=True)
        sys.exit(0)
    channel_out.write(f"{pid}\n")
    channel_out.flush()
    _, status = os.waitpid(pid, 0)
    channel_out.write(f"{os.waitstatus_to_exitcode(status)}\n")
    channel_out.flush()
'''


class Server:
    """One fork server per test process, started at its first command."""

    def __init__(self):
        to_server_r, to_server_w = os.pipe()
        from_server_r, from_server_w = os.pipe()
        self.log = tempfile.TemporaryFile()
        self.proc = subprocess.Popen([sys.executable, "-c", SERVER, str(to_server_r), str(from_server_w)],
                                     cwd=ROOT, env=BASE_ENV, pass_fds=(to_server_r, from_server_w),
                                     stdin=subprocess.DEVNULL, stdout=self.log, stderr=self.log)
        os.close(to_server_r)
        os.close(from_server_w)
        self.send = os.fdopen(to_server_w, "w")
        self.recv, self.buffer = from_server_r, b""
        if self._line(timeout=120) != "ready":
            self.proc.kill()
            self.log.seek(0)
            raise RuntimeError(f"the fork server did not start: {self.log.read().decode()}")

    def _line(self, timeout=None) -> str | None:
        """The server's next line, or None when none came within timeout seconds."""
        while b"\n" not in self.buffer:
            ready, _, _ = select.select([self.recv], [], [], timeout)
            if not ready:
                return None
            chunk = os.read(self.recv, 4096)
            if not chunk:
                return ""
            self.buffer += chunk
        line, self.buffer = self.buffer.split(b"\n", 1)
        return line.decode()

    def run(self, args, cwd, env, module, timeout) -> subprocess.CompletedProcess:
        with tempfile.TemporaryDirectory() as tmp:
            out, err = Path(tmp) / "out", Path(tmp) / "err"
            out.touch()
            err.touch()
            self.send.write(json.dumps({"args": list(args), "cwd": str(cwd), "env": env, "module": module,
                                        "out": str(out), "err": str(err)}) + "\n")
            self.send.flush()
            pid = int(self._line())
            code = self._line(timeout)
            if code is None:
                os.kill(pid, signal.SIGKILL)
                self._line()
                raise subprocess.TimeoutExpired([module, *args], timeout, out.read_text(), err.read_text())
            code = int(code)
            return subprocess.CompletedProcess([sys.executable, "-m", module, *args], code, out.read_text(),
                                               err.read_text())


_server: Server | None = None
_lock = threading.Lock()


def serves(env: dict, cwd) -> bool:
    """Whether a command of this environment in cwd may run forked from the server (see above)."""
    differs = {k for k in set(env) | set(BASE_ENV) if env.get(k) != BASE_ENV.get(k)}
    return not (differs - CALL_TIME) and not (Path(cwd) / "ctrl_exp").exists()


def command_env(**extra) -> dict:
    """A command's environment: this process's, without what the test modules' imports set in it (unless a test
    set it again since), with extra."""
    env = dict(os.environ)
    for k, v in IMPORTED.items():
        if env.get(k) == v:
            env.pop(k)
            if k in BASE_ENV:
                env[k] = BASE_ENV[k]
    return {**env, **extra}


def run(args, cwd, env, module, timeout) -> subprocess.CompletedProcess | None:
    """The command's CompletedProcess from a forked child, or None where it must run as a fresh process."""
    global _server
    if os.environ.get("CTRL_EXP_TEST_FRESH") == "1" or not hasattr(os, "fork") or not serves(env, cwd):
        return None
    with _lock:  # one command at a time per server
        if _server is None or _server.proc.poll() is not None:
            _server = Server()
        return _server.run(args, cwd, env, module, timeout)
