"""One session: train a set-up's agent, then evaluate its greedy policy; the unit of work of the pool's workers.

A pure function of (set-up, seed, session index, robustness design). What a worker imports is this module and the
engine below it (agents, evaluation, the compiled kernel): no Hydra, OmegaConf or pyarrow (0.12 s to import what
a worker runs, against 0.36 s with them).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from . import interrupts
from .agents import Setup, session_rng, train
from .errors import ConfigError
from .evaluation import nominal_setup, rollouts, tutor_competence
from .grid import Grid


class NonFiniteError(ConfigError):
    """A session produced NaN or inf: never stored, named with the set-up and the first bad episode."""

    def __init__(self, setup: Setup, session: int, where: str):
        super().__init__("env", setup.label, "finite dynamics", message=(
            f"set-up {setup.label} ({setup.reward.name}), session {session}: {where}; nothing was stored. "
            "The plant's constants or the tutor's gain give dynamics that are not finite numbers"))


@dataclass
class SessionOutput:
    session: int
    j: np.ndarray
    tutor_fraction: np.ndarray
    goal: np.ndarray
    settling: np.ndarray
    q: np.ndarray  # the final Q-table; DQN's: the network's parameters, flat (dqn_train.Trained)
    control: tuple  # k_g, e_g / x_max, goal over [nominal, design...]
    trajectory: np.ndarray
    seconds: float


def run_session(setup: Setup, seed: int, session: int, design: np.ndarray, progress=None) -> SessionOutput:
    """Train one session and evaluate its greedy policy. With a progress callback the session runs in
    chunks of episodes (same bits: the chunks share the Q-table and the random stream)."""
    start = time.perf_counter()
    rng, q, parts = session_rng(seed, session), None, []
    chunk = setup.episodes if progress is None else max(1, setup.episodes // 20)
    for first in range(0, setup.episodes, chunk):
        n = min(chunk, setup.episodes - first)
        part = train(setup, seed, session, episodes=n, first_episode=first, q=q, rng=rng)
        interrupts.check()  # a Ctrl-C dropped while numba compiled or loaded the kernel
        q = part.q.reshape(-1, part.q.shape[-1])
        parts.append(part)
        if progress is not None:
            progress(n)
    j, tutor, goal, settle = (np.concatenate([getattr(p, f) for p in parts])
                              for f in ("j", "tutor_fraction", "goal", "settling"))
    q = parts[-1].q
    bad = np.flatnonzero(~np.isfinite(j))
    if len(bad) or not np.isfinite(q).all():
        where = f"episode {bad[0] + 1} has J = {j[bad[0]]}" if len(bad) else "the Q-table holds NaN or inf"
        raise NonFiniteError(setup, session, where)
    setups = np.vstack([nominal_setup(setup), design])
    k_g, e_g, ok, traj = rollouts(setup, q, setups, trajectory=True)
    interrupts.check()
    lived = ~np.isnan(traj[:-1]).all(axis=1)  # the rows before a termination (all NaN after it)
    if not np.isfinite(traj[:-1][lived]).all() or not np.isfinite(e_g[ok]).all():
        raise NonFiniteError(setup, session, "a greedy rollout left the finite numbers")
    return SessionOutput(session, j, tutor, goal, settle, q, (k_g, e_g, ok), traj,
                         time.perf_counter() - start)


def run_sessions(setup: Setup, seed: int, sessions: list[int], design: np.ndarray,
                 progress=None) -> list[SessionOutput]:
    """Several sessions of one set-up: the tabular learners' one after another (run_session), DQN's trained at once
    (dqn_train: a session's numbers do not depend on which others are trained with it)."""
    if setup.learner != "dqn":
        return [run_session(setup, seed, s, design, progress) for s in sessions]
    from . import dqn_train  # JAX: only where a DQN session runs

    start = time.perf_counter()
    trained = dqn_train.train(setup, seed, sessions, progress)
    interrupts.check()
    rows = np.vstack([nominal_setup(setup), design])
    out = []
    for i, s in enumerate(sessions):
        j, params = trained.j[i], trained.params[i]
        bad = np.flatnonzero(~np.isfinite(j))
        if len(bad) or not np.isfinite(params).all():
            where = f"episode {bad[0] + 1} has J = {j[bad[0]]}" if len(bad) else "the network holds NaN or inf"
            raise NonFiniteError(setup, s, where)
        k_g, e_g, ok, traj = dqn_train.rollouts(setup, params, trained.unravel, rows)
        interrupts.check()
        lived = ~np.isnan(traj[:-1]).all(axis=1)
        if not np.isfinite(traj[:-1][lived]).all() or not np.isfinite(e_g[ok]).all():
            raise NonFiniteError(setup, s, "a greedy rollout left the finite numbers")
        out.append(SessionOutput(s, j, trained.tutor_fraction[i], trained.goal[i], trained.settling[i], params,
                                 (k_g, e_g, ok), traj, 0.0))
    seconds = (time.perf_counter() - start) / len(sessions)  # trained together: each its share
    for o in out:
        o.seconds = seconds
    return out


def tutor_alone(setup: Setup, design: np.ndarray) -> tuple:
    """How good the tutor is alone, from the nominal start and every design row (evaluation.tutor_competence)."""
    return tutor_competence(setup, np.vstack([nominal_setup(setup), design]))


def load(plant, deep: bool = False) -> None:
    """Load the compiled session and rollouts of this plant (a tiny session, its result dropped): a pool worker's
    first call (runner.warm_up); deep: JAX too, for DQN sessions (loky takes a worker's memory after its first call
    as its reference, and restarts a worker that grows 300 MB beyond it: JAX alone would)."""
    if deep:
        from . import dqn_train  # noqa: F401
    setup = Setup(agent="ql", plant=plant, grid=Grid.of(plant), k=(0.0,) * len(plant.state), episodes=1, steps=2,
                  n_minus=1)
    run_session(setup, 0, 0, np.empty((0, len(plant.design_names))))
