"""``hydra/launcher=cores``: a multirun's jobs on this machine's cores, with one pool of sessions for all of them.

Hydra's joblib launcher runs each job whole in a worker: a worker composes its job's config anew (~0.3 s), and
the cores wait at the end for the last jobs (13 set-ups on 2 cores: one core idles through the 13th). Here the
jobs run in turn in the launching process, as Hydra's basic launcher runs them (each its own output folder,
.hydra/ files, log file and JobReturn), but before the first job runs the sessions of every job are queued in
one pool of worker processes (ctrl_exp.pool): the cores stay busy up to the last session, and a job only writes
its set-ups as their sessions arrive. The command line's preflight usually started that pool and queued the
sessions already (preflight.start_pool); the launcher takes it, and queues only what is not queued. The configs
of jobs that differ only in values are composed once (ctrl_exp.config.sweep_configs). The numbers are the same
bits as with any launcher (the sessions are pure).
"""

from __future__ import annotations

import logging
import sys
from collections.abc import Sequence
from pathlib import Path

from hydra.core.utils import JobReturn, configure_log, filter_overrides, run_job, setup_globals
from hydra.plugins.launcher import Launcher
from hydra.types import HydraContext, TaskFunction
from omegaconf import DictConfig, open_dict

log = logging.getLogger(__name__)


class CoresLauncher(Launcher):
    def __init__(self, n_jobs: int | None = None) -> None:
        self.n_jobs = n_jobs
        self.config: DictConfig | None = None
        self.task_function: TaskFunction | None = None
        self.hydra_context: HydraContext | None = None

    def setup(self, *, hydra_context: HydraContext, task_function: TaskFunction, config: DictConfig) -> None:
        self.config, self.hydra_context, self.task_function = config, hydra_context, task_function

    def launch(self, job_overrides: Sequence[Sequence[str]], initial_job_idx: int) -> Sequence[JobReturn]:
        from ctrl_exp import pool
        from ctrl_exp.config import sweep_configs
        from ctrl_exp.errors import ConfigError
        from ctrl_exp.runner import estimated_seconds, sessions_to_compute, warm_up, workers_for

        setup_globals()
        assert self.config is not None and self.hydra_context is not None and self.task_function is not None
        configure_log(self.config.hydra.hydra_logging, self.config.hydra.verbose)
        Path(str(self.config.hydra.sweep.dir)).mkdir(parents=True, exist_ok=True)
        configs = sweep_configs(self.hydra_context.config_loader, self.config, job_overrides)
        try:  # a user mistake: one line and exit 2, before any job runs
            most = pool.checked_workers(self.n_jobs)
            for cfg in configs:
                pool.check_job(cfg)
        except ConfigError as err:
            print(f"error: {err}", file=sys.stderr, flush=True)
            raise SystemExit(2) from None
        for idx, cfg in enumerate(configs, start=initial_job_idx):
            with open_dict(cfg):
                cfg.hydra.job.id = f"{cfg.hydra.job.name}_{idx}"
                cfg.hydra.job.num = idx
        runs: list[JobReturn] = []
        plans = [p for p in map(_plan, configs) if p is not None]
        early = pool.early()  # the preflight's, sized as below from the jobs it planned
        searches = sum(1 for cfg in configs if (cfg.get("search") or {}).get("trials") or cfg.get("sessions") == "auto")
        workers = early.workers if early is not None else most if searches else workers_for(
            plans, most, self.n_jobs is None)
        why = "" if self.n_jobs is not None else (
            f" (n_jobs null: {searches} search(es) or sessions=auto job(s), whose work is known only as they go: "
            f"every core)" if searches
            else f" (n_jobs null: {sessions_to_compute(plans)} session(s) to compute, estimated at "
            f"~{estimated_seconds(plans):.2g} s; a worker per {pool.WORKER_START_SECONDS:g} s of them, at most one "
            f"per session and {most} in all)")
        log.info(f"ctrl-exp cores launcher: {len(job_overrides)} jobs, their sessions on {workers} worker(s){why}")
        with pool.shared(workers, warm_up(plans, workers)) as sessions:
            for p in plans:  # every job's sessions queued before the first job runs
                p.queue(sessions, p.todo())
            for idx, (overrides, cfg) in enumerate(zip(job_overrides, configs), start=initial_job_idx):
                log.info(f"\t#{idx} : {' '.join(filter_overrides(overrides))}")
                runs.append(run_job(hydra_context=self.hydra_context, task_function=self.task_function, config=cfg,
                                    job_dir_key="hydra.sweep.dir", job_subdir_key="hydra.sweep.subdir"))
                configure_log(self.config.hydra.hydra_logging, self.config.hydra.verbose)
        return runs


def _plan(cfg: DictConfig):
    """A job's plan, to queue its sessions. A job whose set-ups cannot be planned here (its config names its own
    output folder, which exists only once it runs) queues nothing (None): it computes its sessions in the pool when
    it runs, or fails then with its own error, as with any launcher. Nor does a search's (search.trials > 0) or a
    sessions=auto job's: what they compute is known only as their trials are told and their looks decided."""
    from ctrl_exp.config import interpolates, without_hydra
    from ctrl_exp.runner import plan

    try:
        if interpolates(cfg, "${hydra"):  # resolved only in the job, where Hydra's node is the job's
            return None
        p = plan(without_hydra(cfg), list(cfg.hydra.overrides.task))
        return None if p.opts.adaptive else p
    except Exception:  # noqa: BLE001 (only an optimisation is skipped; the job itself raises what it raises)
        return None
