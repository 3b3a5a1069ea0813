"""Runs the set-ups of one job: train each session, evaluate it, write the set-up to the store.

Data flows one way: config -> engine (agents, evaluation) -> store. The unit of work is one session,
a pure function of (set-up, seed, session index, robustness design); its numbers do not depend on
the process, the number of workers or the launcher that runs it.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import logging
import math
import os
import platform
import subprocess
import sys
import time
from dataclasses import dataclass, field
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path

import numpy as np
import pyarrow as pa

from . import identity, interrupts, metrics, pool, store
from .agents import Setup
from .config import Options, build_setup, options, setup_configs
from .dqn import blocks
from .errors import ConfigError
from .evaluation import nominal_setup, robustness_design
from .session import SessionOutput, load, run_session, run_sessions, tutor_alone

log = logging.getLogger(__name__)  # a job's notices: Hydra's job log file (conf/hydra/job_logging/ctrl_exp.yaml)
PACKAGES = ("ctrl-exp", "numpy", "numba", "llvmlite", "scipy", "pandas", "pyarrow", "hydra-core", "omegaconf",
            "joblib", "pyDOE2" if sys.version_info < (3, 12) else "pyDOE3")  # the design's library on this Python


def warm_up(plans: list[Plan], workers: int, copies: int = 1):
    """What each pool worker does first, as a call for SessionPool: load the compiled session and rollouts of the
    first set-up's plant that is to be computed, as its first session would (a tiny session, its result dropped).
    None when the plans (each ``copies`` times) leave fewer sessions than workers (a worker would load the kernel
    for nothing)."""
    todo = [p.setups[k] for p in plans for k in p.todo()]
    if copies * sessions_to_compute(plans) < workers:
        return None
    return functools.partial(load, todo[0].plant, any(s.learner == "dqn" for s in todo))


def _distinct(plans: list[Plan]):
    """(plan, key) of each set-up these plans still need, once: a set-up in several jobs (their shared baseline, CTQL
    in a sweep of omega, which it does not read) is queued and computed once (pool.SessionPool)."""
    seen = set()
    for p in plans:
        for k in p.todo():
            if (str(p.results_dir), k) not in seen:
                seen.add((str(p.results_dir), k))
                yield p, k


def sessions_to_compute(plans: list[Plan]) -> int:
    """The calls these plans' set-ups still need (none for a stored one, unless forced): a session each, a block of
    sessions for DQN (trained at once); each set-up once, however many jobs have it."""
    return sum(len(blocks(p.need(k))) if p.setups[k].learner == "dqn" else len(p.need(k)) for p, k in _distinct(plans))


def estimated_seconds(plans: list[Plan], copies: int = 1) -> float:
    """What computing these plans' set-ups (each ``copies`` times: a seed sweep's jobs) takes on one core, roughly:
    each session's learning steps and greedy rollouts (from the nominal start and every robustness set-up), and a
    tutored set-up's tutor alone, at pool.NS_PER_STEP a step."""
    steps = 0
    for p, k in _distinct(plans):
        rows = 1 + p.opts.robustness_setups
        s = p.setups[k]
        tutor = s.steps * rows if s.agent != "ql" and p.needs_tutor(k) else 0
        learning = len(p.need(k)) * s.steps * s.episodes
        if s.learner == "dqn":  # in tabular steps' worth
            learning *= pool.NS_PER_STEP_DQN / pool.NS_PER_STEP
        steps += learning + len(p.need(k)) * s.steps * rows + tutor
    return copies * steps * pool.NS_PER_STEP * 1e-9


def workers_for(plans: list[Plan], most: int, automatic: bool, copies: int = 1) -> int:
    """The workers for these plans' sessions (each ``copies`` times): ``most`` as set (jobs / n_jobs an integer), or
    with null as many as their work pays for (pool.worth)."""
    if not automatic:
        return most
    return pool.worth(most, copies * sessions_to_compute(plans), estimated_seconds(plans, copies))


def part_tables(setup: Setup, o: SessionOutput, design: np.ndarray) -> dict[str, pa.Table]:
    """One session's Parquet tables (its part of the store): its episodes, the greedy control evaluation from the
    nominal start and every design row, its nominal trajectory. Their rows, session after session, are the
    set-up's tables."""
    e, s = setup.episodes, o.session
    settle = o.settling
    episodes = store.table({
        "agent": store.repeated(setup.agent, e), "reward": store.repeated(setup.reward.name, e),
        "omega": np.full(e, setup.effective_omega), "beta": np.full(e, setup.beta),
        "session": np.full(e, s, dtype=np.int32), "episode": np.arange(1, e + 1, dtype=np.int32),
        "J": o.j, "tutor_fraction": o.tutor_fraction, "goal": o.goal,
        "settling_step": store.column(settle.astype(np.int32), missing=settle < 0),
    })
    rows = np.vstack([nominal_setup(setup), design])
    ids = ["nominal"] + [str(i) for i in range(len(design))]
    n = len(rows)
    k_g = o.control[0]
    names = setup.plant.design_names  # the pendulum's m, l, theta0, theta_dot0
    control = store.table({
        "session": np.full(n, s, dtype=np.int32), "setup": ids,
        **{name: rows[:, i].copy() for i, name in enumerate(names)},
        "k_g": store.column(k_g.astype(np.int32), missing=k_g < 0),
        "e_g_over_xmax": store.column(np.asarray(o.control[1]).astype(np.float64), missing=k_g < 0),
        "goal": np.asarray(o.control[2]),
    })
    t = setup.steps + 1
    trajectories = store.table({
        "session": np.full(t, s, dtype=np.int32), "k": np.arange(t, dtype=np.int32),
        **{name: o.trajectory[:, i].copy() for i, name in enumerate((*setup.plant.state, "u"))},  # NaN after an end
    })
    return {"episodes": episodes, "control": control, "trajectories": trajectories}


def tutor_table(setup: Setup, design: np.ndarray, tutor: tuple | None = None) -> dict[str, pa.Table]:
    """How good the tutor is alone (a tutored set-up's own table: it has no session); tutor: tutor_alone's result
    if computed elsewhere (a pool worker). None for QL."""
    if setup.agent == "ql":
        return {}
    rows = np.vstack([nominal_setup(setup), design])
    ids = ["nominal"] + [str(i) for i in range(len(design))]
    tk, te, tg = tutor if tutor is not None else tutor_alone(setup, design)
    return {"tutor": store.table({
        "setup": ids, **{name: rows[:, i] for i, name in enumerate(setup.plant.design_names)},
        "k_g": store.column(tk.astype(np.int32), missing=tk < 0),
        "e_g_over_xmax": store.column(np.asarray(te, np.float64), missing=tk < 0),
        "goal": tg})}


@functools.cache  # per process (two git calls, ~8 ms, per set-up): a process that edits ctrl_exp/ or conf/ while it
# runs keeps the first answer
def _git_commit() -> str:
    root = Path(__file__).resolve().parent.parent
    try:
        sha = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True,
                             timeout=5).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--", "ctrl_exp", "conf"], cwd=root,
                               capture_output=True, text=True, timeout=5).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return (sha + ("+dirty" if dirty else "")) if sha else "unknown"


DEEP_PACKAGES = ("jax", "jaxlib", "optax")  # in a DQN set-up's meta only: a tabular one's bytes need no JAX


@functools.cache  # per process: a multirun's worker writes many set-ups (~0.05 s for the lookups)
def _versions(deep: bool = False) -> dict:
    out = {"python": platform.python_version()}
    for name in PACKAGES + (DEEP_PACKAGES if deep else ()):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def summary_line(setup_dir: Path, sessions: int, label: str | None = None) -> str:
    """The set-up's label and reward (a label is the same for both rewards: QL), E_t, J_avg and censored sessions
    of its first ``sessions`` sessions, read back from the store; label: what to call it (its stored label by
    default)."""
    meta = store.read_meta(setup_dir, required=("label", "episodes"))
    rows = session_metrics(setup_dir, sessions, meta["episodes"])
    e_t = np.array([r["E_t"] for r in rows])
    j = np.array([r["J_avg"] for r in rows])
    label = label or meta["label"]
    done = e_t[~np.isnan(e_t)]

    def spread(x, digits):
        return f" ± {x.std(ddof=1):.{digits}f}" if len(x) > 1 else " (1 session: no spread)"

    e_t_text = f"{done.mean():.0f}{spread(done, 0)}" if len(done) else "n/a"
    return (f"{label:<26} {meta.get('reward', ''):<8} E_t {e_t_text} ({int(np.isnan(e_t).sum())}/{len(rows)} "
            "censored), "
            f"J_avg {j.mean():.1f}{spread(j, 1)}  [{setup_dir}]")


def _workers(p: Plan, multirun: bool) -> int:
    """jobs as validated by config.options: None = as many cores as the work pays for (workers_for), or 1 inside a
    multirun (the launcher is already parallel); -1 = all cores; N = N (pool.workers_for)."""
    if p.opts.jobs is None and multirun:
        return 1
    return workers_for([p], pool.workers_for(p.opts.jobs), automatic=p.opts.jobs is None)


@dataclass
class Plan:
    """What one job's config asks for, checked, before anything is computed: its set-ups by store key."""
    opts: Options
    results_dir: Path
    setups: dict[str, Setup]  # key -> set-up; a grid may name one set-up twice
    force: bool
    progress: bool
    verify: bool = False  # the stored parts' sha256 too, not only their sizes
    baselines: set[str] = field(default_factory=set)  # keys added as the untutored baselines (baseline=true)
    designs: dict[str, np.ndarray] = field(default_factory=dict)  # key -> its robustness design, made once

    def todo(self) -> list[str]:
        """The set-ups with a session (or the tutor alone) to compute."""
        return [k for k in self.setups if self.need(k)]

    def forced(self, k: str) -> bool:
        """force=true recomputes the job's own set-ups; a baseline it adds is computed only where missing."""
        return self.force and k not in self.baselines

    def need(self, k: str) -> list[int]:
        """The sessions of set-up k to compute: 0 ... S-1, but for those stored (all, when forced)."""
        if self.needs_tutor(k):
            return list(range(self.opts.sessions))
        have = set(store.stored_sessions(self.results_dir / k))
        return [s for s in range(self.opts.sessions) if s not in have]

    def needs_tutor(self, k: str) -> bool:
        """Whether set-up k's own files are to be written (new, or forced): with its tutor alone if tutored."""
        return self.forced(k) or not store.is_complete(self.results_dir, k)

    def check_stored(self) -> None:
        """Every stored part this plan would serve matches its manifest (sizes; sha256 with verify=true): a damaged
        one is a StoreError in one line, before anything is computed."""
        for k in self.setups:
            d = self.results_dir / k
            if not self.forced(k) and store.is_complete(self.results_dir, k):
                have = set(store.stored_sessions(d))
                store.check_stored(d, [s for s in range(self.opts.sessions) if s in have], self.verify)

    def design(self, k: str) -> np.ndarray:
        if k not in self.designs:
            o, plant = self.opts, self.setups[k].plant
            self.designs[k] = robustness_design(o.robustness_setups, o.robustness_seed, plant, o.perturbation)
        return self.designs[k]

    def queue(self, pool, keys: list[str]) -> None:
        """Queue in a SessionPool what these set-ups need, unless queued already (by the launcher): each one's
        sessions in order, then (not for QL) its tutor alone, so that the process that writes the store never
        loads the compiled kernel. All at once: no core waits between set-ups."""
        for k in keys:
            if not pool.queued(self.results_dir, k):
                setup, design = self.setups[k], self.design(k)
                if setup.learner == "dqn":  # a block of sessions trained at once per call
                    calls = [(run_sessions, setup, self.opts.seed, b, design) for b in blocks(self.need(k))]
                else:
                    calls = [(run_session, setup, self.opts.seed, s, design) for s in self.need(k)]
                pool.submit(self.results_dir, k, calls + ([(tutor_alone, setup, design)]
                                                          if setup.agent != "ql" and self.needs_tutor(k) else []))


def draft(cfg, overrides: list[str] | None = None) -> Plan:
    """A job's plan as ``plan`` makes it, without touching the store (no results folder made, no slot checked):
    what a pool may start on while the command still checks its other jobs."""
    configs = setup_configs(cfg, overrides)
    opts: Options = options(configs[0])
    setups = [build_setup(c) for c in configs]
    keys = [identity.key(s, identity.of(s, opts.seed, opts.robustness)) for s in setups]
    c0 = configs[0]
    p = Plan(opts, Path(c0["results_dir"]), dict(zip(keys, setups)), bool(c0.get("force", False)),
             bool(c0.get("progress", True)), bool(c0.get("verify", False)))
    if c0.get("baseline", True):
        for s in setups:  # the same learner untutored: what the report tests a tutored set-up against
            if s.agent != "ql":
                b, k = baseline_key(s, opts)
                if k not in p.setups:
                    p.setups[k] = b
                    p.baselines.add(k)
    return p


def plan(cfg, overrides: list[str] | None = None) -> Plan:
    p = draft(cfg, overrides)
    p.results_dir = store.prepare(p.results_dir)
    for k in p.setups:
        store.check_slot(p.results_dir, k, p.force)
    p.check_stored()
    return p


def run(cfg, overrides: list[str] | None = None, multirun: bool = False, job: int | None = None) -> list[Path]:
    """Run every set-up of the job the config describes; returns the set-up folders.

    overrides: the job's command-line overrides (a grid's cells are composed from them);
    job: the job's number in a multirun, to label its progress bar and give it a line of its own."""
    p = plan(cfg, overrides)
    if p.opts.sequential is not None:
        return _run_sequential(p, multirun, job)
    if p.opts.search is not None:
        from .search import run as run_search

        return run_search(p, setup_configs(cfg, overrides), multirun, job)
    _result_lines(p, _compute(p, multirun, job, overrides), job, overrides)
    return [p.results_dir / k for k in p.setups if k not in p.baselines]


# (results folder, key) -> the job of this process's command that computed it (None: a single run) and that job's
# overrides; cleared by each command's preflight. A later job of a multirun that has the same set-up (CTQL in a sweep
# of omega, which it does not read) finds it stored, and its line says by which job, with the overrides it had
COMPUTED_BY: dict[tuple[str, str], tuple[int | None, tuple[str, ...]]] = {}


def _compute(p: Plan, multirun: bool, job: int | None, overrides=None) -> dict[str, list[int]]:
    """Compute and store what the plan's set-ups lack (p.opts.sessions each); returns the sessions computed per
    set-up."""
    results_dir = p.results_dir
    todo = p.todo()
    shared = pool.current()  # a multirun through hydra/launcher=cores: one pool for every job's sessions
    workers = shared.workers if shared else _workers(p, multirun)
    in_pool = shared is not None or (workers > 1 and sessions_to_compute([p]) > 1)
    if todo and not in_pool:  # the compiled kernel (numba) loads before the lock is taken, only if it runs here
        from . import kernel  # noqa: F401
    computed: dict[str, list[int]] = {}
    with store.locked(results_dir, todo), contextlib.ExitStack() as stack:
        # another job may have completed some of them while this one waited for the lock
        p.check_stored()
        todo = p.todo()
        sessions = shared
        if sessions is None and in_pool and todo:
            n = min(workers, sessions_to_compute([p]))
            sessions = stack.enter_context(pool.opened(n, warm_up([p], n)))
        if sessions is not None:
            p.queue(sessions, todo)
        for k in todo:
            computed[k] = p.need(k)
            _run_setup(p, k, workers, sessions, job)
            COMPUTED_BY[(str(results_dir), k)] = (job, tuple(overrides or ()))
    return computed


def _labels(p: Plan) -> dict[str, str]:
    """The set-ups' labels in the result lines as the report says them (labels.unique): a tutor by its option's name
    ("CTQL [energy_wrong_model tutor]"); where two of this command's set-ups share a label and reward, what tells
    them apart ("CTQL (tutor=cartpole_lqr)", "CTQL (E=2000)"), also from set-ups of the command's other jobs where
    this process checked them (preflight.COMMAND_SETUPS: the cores launcher, a single run)."""
    from types import SimpleNamespace

    from .labels import unique, with_tutor_part
    from .preflight import COMMAND_SETUPS

    command = COMMAND_SETUPS if all(k in COMMAND_SETUPS for k in p.setups) else {}
    others = {k: m for k, m in command.items() if k not in p.setups}
    seen = [(s.label, s.reward.name) for s in p.setups.values()] + [(m["label"], m["reward"])
                                                                     for m in others.values()]
    if len(set(seen)) == len(seen) and not any(with_tutor_part(label) for label, _ in seen):
        return {}

    metas = {**{k: store.read_meta(p.results_dir / k) for k in p.setups}, **others}
    shown = [SimpleNamespace(key=k, meta=m, reward=m.get("reward"), label=m["label"]) for k, m in metas.items()]
    unique(shown)
    return {s.key: s.label for s in shown if s.key in p.setups}


def _result_lines(p: Plan, computed: dict[str, list[int]], job: int | None = None, overrides=None) -> None:
    """Each set-up's line: computed, added or stored, with its summary over p.opts.sessions sessions; stored by an
    earlier job of this command, it says which, and that job's overrides that differ from this one's (the settings
    the set-up does not read: "whose omega=0.001 gives the same set-up")."""
    opts = p.opts
    labels = _labels(p)
    for k in p.setups:
        new = computed.get(k, [])
        if k in p.baselines and not new:
            continue  # a baseline is the job's news only where this job computed it
        origin = "computed" if len(new) == opts.sessions else "added   " if new else "stored  "
        added = f" (sessions {store.ranges(new)} added to the stored ones)" if origin == "added   " else ""
        by, theirs = COMPUTED_BY.get((str(p.results_dir), k), (job, ()))
        if not new and by is not None and by != job:
            differ = [o for o in theirs if o not in (overrides or ())]
            added += f" (computed by job #{by} of this command" + (
                f", whose {' '.join(differ)} gives the same set-up)" if differ else ": the same set-up)")
        if k in p.baselines:
            added += " (the untutored baseline of this command's set-ups; baseline=false leaves it out)"
        _say(f"{origin} {summary_line(p.results_dir / k, opts.sessions, labels.get(k))}{added}")


def _say(line: str) -> None:
    log.info(line)
    sys.stdout.write(line + "\n")  # the command's result; one write: lines of parallel jobs stay whole
    sys.stdout.flush()


def session_metrics(setup_dir: Path, n: int | list[int], episodes: int) -> list[dict]:
    """The learning metrics (metrics.learning_metrics: E_t NaN where censored, J_avg, J_avg_t) of sessions
    0 .. n-1 (or of the sessions listed) of a stored set-up, read back from the store."""
    used = list(range(n)) if isinstance(n, int) else list(n)
    ep = store.read_session_columns(setup_dir, "episodes", {"session": pa.int32(), "J": pa.float64(),
                                                            "goal": pa.bool_()}, used)
    session, j_all, goal = ep["session"], ep["J"], ep["goal"]  # numpy, no pandas (store.column)
    store.check_episodes(setup_dir, session, j_all, used, episodes)
    return [metrics.learning_metrics(j_all[session == s], goal[session == s]) for s in used]


def baseline_key(s: Setup, opts: Options) -> tuple[Setup, str]:
    """A tutored set-up's baseline (the same learner untutored) and its store key."""
    b = dataclasses.replace(s, agent="ql")
    return b, identity.key(b, identity.of(b, opts.seed, opts.robustness))


def _run_sequential(p: Plan, multirun: bool, job: int | None) -> list[Path]:
    """sessions=auto: the set-ups grow by sequential.batch sessions per look; after each look every comparison of a
    tutored set-up with its baseline (each metric of sequential.metrics) not yet decided is tested on the sessions so
    far (sequential.decide), until every one is decided or the maximum is reached (docs/sequential.md)."""
    from .sequential import DECISIONS, decide, z_of

    design, compared = p.opts.sequential, p.opts.compared
    bounds = design.bounds()
    pairs = [(k, baseline_key(s, p.opts)[1]) for k, s in p.setups.items() if s.agent != "ql"]
    if not pairs and multirun:  # the baseline of the multirun's tutored jobs (the preflight saw one): they add its
        for k, s in p.setups.items():  # sessions look by look, as their comparisons need them
            _say(f"baseline {s.label} ({s.reward.name}): sessions=auto adds its sessions with the looks of this "
                 f"command's tutored jobs  [{p.results_dir / k}]")
        return [p.results_dir / k for k in p.setups]
    if not pairs:
        raise ConfigError("sessions", "auto", "", message=(
            "sessions=auto is not allowed here: expected a command with a tutored set-up (agent=ctql or pctql), "
            "whose comparisons with its baseline decide when to stop"))
    decided: dict[tuple[str, str], dict] = {}
    computed: dict[str, list[int]] = {}
    for look, n in enumerate(design.looks):
        p.opts = dataclasses.replace(p.opts, sessions=n)
        for k, new in _compute(p, multirun, job).items():
            computed.setdefault(k, []).extend(new)
        p.force = False  # force=true recomputes the first look's sessions; the later looks add to them
        c, a = bounds
        # each set-up of an undecided comparison read once per look (a baseline is shared)
        open_ = {key for k, b in pairs if any((k, m) not in decided for m in compared) for key in (k, b)}
        read = {key: session_metrics(p.results_dir / key, n, p.setups[key].episodes) for key in open_}
        for k, b in pairs:
            for m in compared:
                if (k, m) in decided:
                    continue
                s = p.setups[k]
                z = z_of(*(np.array([r[m] for r in read[key]], dtype=float) for key in (k, b)))
                d = decide(design, bounds, look, z)
                futile = f", futile |z| < {a[look]:.2f}" if look < len(design.looks) - 1 else ""
                verdict = "go on" if d is None else f"decided: {DECISIONS[d]}" if d in ("rejected", "futile") \
                    else DECISIONS[d]
                z_text = "n/a (fewer than 2 sessions of a group with a value)" if math.isnan(z) else f"{z:+.2f}"
                _say(f"look {look + 1}/{len(design.looks)} ({n} sessions): {s.label} ({s.reward.name}) vs its "
                     f"baseline, {m}: z = {z_text} (reject |z| >= {c[look]:.2f}{futile}): {verdict}")
                if d is not None:
                    decided[(k, m)] = {"decision": d, "look": look + 1, "looks": len(design.looks), "sessions": n,
                                       "z": None if math.isnan(z) else z, "efficacy_bound": float(c[look]),
                                       "futility_bound": float(a[look]) if futile else None}
        if len(decided) == len(pairs) * len(compared):
            break
    design_text = {"batch": design.batch, "maximum": design.maximum, "alpha": design.alpha, "beta": design.beta,
                   "effect": design.effect}
    for k, b in pairs:
        store.write_json(p.results_dir / store.SEQUENTIAL / f"{k}.json", {
            "key": k, "baseline": b, "design": design_text, "metrics": {m: decided[(k, m)] for m in compared}})
    _result_lines(p, computed, job)
    return [p.results_dir / k for k in p.setups if k not in p.baselines]


class _NoBar:
    def update(self, n=1) -> None:
        pass

    def close(self) -> None:
        pass


def _progress_bar(progress: bool, **kwargs):
    """tqdm's bar, or with progress=false none at all (tqdm.auto alone takes ~30 ms to import)."""
    if not progress:
        return _NoBar()
    from tqdm.auto import tqdm

    # disable=None: off when stderr is not a terminal, so bars never glue onto result lines in a log
    return tqdm(disable=None, **kwargs)


def _run_setup(p: Plan, k: str, workers: int, sessions, job: int | None) -> Path:
    """One set-up: the sessions it lacks (inline, or from the SessionPool that has them queued), each written as
    its own part of the store; a new (or forced) set-up's own files with them."""
    opts, setup = p.opts, p.setups[k]
    need, whole = p.need(k), p.needs_tutor(k)
    start = time.time()
    log.info("computing %s (%s reward): %d session(s) x %d episodes x %d steps, %d robustness set-ups, %d worker(s)",
             setup.label, setup.reward.name, len(need), setup.episodes, setup.steps, opts.robustness_setups,
             min(workers, len(need)))
    design = p.design(k)
    # parallel jobs of a multirun share the terminal: each bar keeps to a line of its own
    position = None if job is None else job % (os.cpu_count() or 1)
    bar = _progress_bar(p.progress, total=len(need) * setup.episodes, unit="ep", unit_scale=True,
                        mininterval=2, desc=("" if job is None else f"[job {job}] ") + f"{setup.label} "
                        f"{setup.reward.name}", position=position, file=sys.stderr, dynamic_ncols=True)
    tutor, outs = None, {}
    if sessions is not None and sessions.queued(p.results_dir, k):
        for future in sessions.take(p.results_dir, k):  # the sessions queued, then (if queued) the tutor alone
            result = future.result()
            if isinstance(result, SessionOutput | list):  # a session, or a block of DQN sessions
                for o in result if isinstance(result, list) else [result]:
                    outs[o.session] = o
                    bar.update(setup.episodes)
            else:
                tutor = result
    # not queued (no pool, or a part that went missing since it was queued)
    missing = [s for s in need if s not in outs]
    if setup.learner == "dqn" and missing:
        for o in run_sessions(setup, opts.seed, missing, design, progress=bar.update):
            outs[o.session] = o
    for s in missing:
        if s not in outs:
            outs[s] = run_session(setup, opts.seed, s, design, progress=bar.update)
    bar.close()
    interrupts.check()  # before the set-up is written
    outs = {s: outs[s] for s in need}
    meta = meta_for(setup, k, opts, list(outs.values()), start, workers)
    # config.yaml holds the set-up's identity: the same bytes whichever job computes it
    config = identity.of(setup, opts.seed, opts.robustness)
    parts = {s: (part_tables(setup, o, design), o.q) for s, o in outs.items()}
    path = store.write_setup(p.results_dir, k, config, tutor_table(setup, design, tutor) if whole else {}, parts,
                             meta, replace=p.forced(k))
    log.info("wrote %s in %.2f s", path, time.time() - start)
    return path


def meta_for(setup: Setup, k: str, opts: Options, outs: list[SessionOutput], start: float, workers: int) -> dict:
    """What a set-up folder's meta.json says: what was run, with which package versions. The same
    configuration and code give the same bytes (the DVC pipeline hashes them). What changes from run to run
    (the git commit, host, start time, wall and per-session seconds, workers) is under ``provenance``, which
    store.write_setup writes to <results_dir>/.provenance/<key>.json instead."""
    return {
        "key": k, "label": setup.label, "agent": setup.agent, "reward": setup.reward.name,
        "omega": None if setup.agent != "pctql" else setup.omega,
        "beta": None if math.isnan(setup.beta) else setup.beta,
        "episodes": setup.episodes, "steps": setup.steps, "seed": opts.seed, "tutor_k": list(setup.k),
        "x_max": setup.plant.x_max, "eta": setup.eta, "plant": setup.plant.name,
        "integrator": setup.plant.integrator,
        "robustness_setups": opts.robustness_setups,
        "identity": identity.of(setup, opts.seed, opts.robustness),
        "versions": dict(_versions(setup.learner == "dqn")),
        "provenance": {
            "git_commit": _git_commit(), "host": platform.node(),
            "started_utc": datetime.fromtimestamp(start, UTC).isoformat(timespec="seconds"),
            "wall_seconds": round(time.time() - start, 3),
            "session_seconds": {str(o.session): round(o.seconds, 4) for o in outs}, "workers": workers,
        },
    }
