"""What a command will need, estimated from its set-ups before anything is allocated: memory, disk and time.

Pure arithmetic over validated set-ups (no numba, no files). The figures are upper estimates of what the process
that writes the store holds at once (every queued session's results wait there until its set-up is written: a
cores multirun queues all of them), plus the workers; they are compared with a fraction of the machine's memory
(``memory_fraction``) and refused above it in one line, with the estimate, instead of a MemoryError traceback or
minutes of silence.
"""

from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass

from .dqn import BLOCK
from .errors import ConfigError
from .spec import checked

# bytes per row as the engine holds them (numpy) and Arrow builds them, rounded up
EPISODE_ROW = 64  # J, tutor share, goal, settling step; the table's strings and floats
CONTROL_ROW = 96  # one greedy rollout's start (the design's columns), k_g, e_g, goal
TRAJECTORY_ROW = 56  # a state, the action, k
WORKER_BYTES = 180e6  # a session worker with the compiled kernel loaded (resident size measured on this machine)
NOTE_BYTES = 1e9  # above this, a note says what the command will hold and write


@dataclass(frozen=True)
class Estimate:
    q_tables: float  # bytes: every computed session's final Q-table
    rows: float  # bytes: episodes, control rollouts, trajectories of every computed session
    design: float  # bytes: the robustness designs
    workers: float  # bytes: the session workers
    disk: float  # bytes written to the store (Q-tables uncompressed, tables at most their size)
    sessions: int

    @property
    def memory(self) -> float:
        return self.q_tables + self.rows + self.design + self.workers

    def __add__(self, other: Estimate) -> Estimate:
        return Estimate(*(a + b for a, b in zip(dataclasses.astuple(self), dataclasses.astuple(other))))

    def with_workers(self, n: int) -> Estimate:
        return dataclasses.replace(self, workers=n * WORKER_BYTES)


def estimate(setups, sessions: int, design_rows: int, workers: int = 1) -> Estimate:
    """The resources of computing ``sessions`` sessions of each set-up (a list of agents.Setup, or any object with
    ``grid``, ``episodes``, ``steps`` and ``plant``) with a robustness design of ``design_rows`` rows."""
    q = rows = design = 0.0
    for s in setups:
        if getattr(s, "learner", "q") == "dqn":  # a block's networks and replay buffers, and every session's network
            n_actions = len(s.grid.actions)
            q += min(sessions, BLOCK) * s.dqn.session_bytes(s.plant, n_actions)
            q += sessions * 4.0 * s.dqn.parameters(s.plant, n_actions)
        else:
            q += sessions * 8.0 * math.prod(s.grid.shape)
        rows += sessions * (s.episodes * EPISODE_ROW + (design_rows + 1) * CONTROL_ROW
                            + (s.steps + 1) * TRAJECTORY_ROW)
        design += 2.0 * 8 * design_rows * len(s.plant.design_names)  # the design and its rows with the nominal one
    return Estimate(q, rows, design, workers * WORKER_BYTES, q + rows, sessions * len(setups))


def machine_memory() -> float:
    """The machine's physical memory in bytes."""
    return float(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))


def size(n: float) -> str:
    for unit, scale in (("TiB", 2**40), ("GiB", 2**30), ("MiB", 2**20), ("KiB", 2**10)):
        if n >= scale:
            return f"{n / scale:.1f} {unit}"
    return f"{n:.0f} B"


def check_memory(e: Estimate, fraction) -> str | None:
    """Refuse an estimate above ``fraction`` of the machine's memory (one line, with the estimate); a note above
    NOTE_BYTES of memory or disk, else None."""
    checked("memory_fraction", fraction)
    total = machine_memory()
    parts = (f"Q-tables {size(e.q_tables)}, episodes/rollouts/trajectories {size(e.rows)}, robustness designs "
             f"{size(e.design)}, workers {size(e.workers)}; {size(e.disk)} to write")
    if e.memory > fraction * total:
        raise ConfigError("memory_fraction", fraction, "", message=(
            f"the command needs about {size(e.memory)} of memory ({parts}), above memory_fraction={fraction:g} of "
            f"this machine's {size(total)}: expected fewer sessions, episodes, robustness.setups or grid cells per "
            "command (sessions are stored one by one: sessions=N adds to what is stored), or a larger "
            "memory_fraction"))
    if max(e.memory, e.disk) > NOTE_BYTES:
        return f"note: about {size(e.memory)} of memory for {e.sessions} session(s) ({parts})"
    return None
