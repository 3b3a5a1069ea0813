"""``python -m ctrl_exp``: the Hydra experiment runner (see README)."""

from __future__ import annotations

import os
import signal
import sys

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from omegaconf import DictConfig

from . import CONF_DIR, hydra_compat, interrupts, pool
from .errors import ConfigError
from .failed_task import TaskFailed
from .preflight import preflight


# an absolute path: run as a console script (ctrl-exp), Hydra would read a relative one as a package
@hydra.main(**hydra_compat.version_base(), config_path=str(CONF_DIR), config_name="config")
def main(cfg: DictConfig) -> None:
    from .runner import run

    hc = HydraConfig.get()
    multirun = hc.mode == RunMode.MULTIRUN
    try:
        run(cfg, overrides=list(hc.overrides.task), multirun=multirun, job=hc.job.num if multirun else None)
    except Exception as err:
        if multirun and "SUBMITIT_FOLDER" in os.environ:
            # inside a submitit (Slurm) task: the user reads the launching process, so one line for it
            raise _task_failed(cfg, hc.job.num, err) from None
        if isinstance(err, ConfigError):
            # a user mistake: one line, no traceback, non-zero exit (also from a launcher's worker)
            print(f"error: {err}", file=sys.stderr, flush=True)
            raise SystemExit(2) from None
        raise


def _task_failed(cfg: DictConfig, num: int, err: Exception) -> Exception:
    """A job that failed inside a submitit task: the traceback goes to the task's log, and the launching
    process prints one line naming the set-up and that log."""
    import traceback

    import submitit

    traceback.print_exc()
    grid, cell = cfg.get("grid"), cfg.get("cell")
    specs = [grid[cell]] if grid and cell is not None else list(grid or [{}])
    names = []
    for spec in specs:  # named as the store names set-up folders: <agent>-<reward>[-w<omega>]
        agent, reward = spec.get("agent", cfg.agent.name), spec.get("reward", cfg.reward.name)
        names.append(f"{agent}-{reward}" + (f"-w{spec.get('omega', cfg.omega):g}" if agent == "pctql" else ""))
    env = submitit.JobEnvironment()
    what = (str(err).strip().splitlines() or [""])[0]
    return TaskFailed(
        f"error: job {num} (set-up {', '.join(names)}) failed in {env.cluster} task {env.job_id}: "
        f"{type(err).__name__}: {what}; traceback in {env.paths.stderr}")


class Terminated(KeyboardInterrupt):
    """SIGTERM (a scheduler's or a user's kill): ends the command as Ctrl-C does, nothing half-written."""


def _terminate(signum, frame) -> None:
    raise Terminated


def cli() -> None:
    import ctrl_exp.preflight as checked

    signal.signal(signal.SIGTERM, _terminate)

    if any(a in ("-h", "--help", "--hydra-help") for a in sys.argv[1:]):
        hydra_compat.quick_help()
    hydra_compat.configs_read_once()
    job_name = hydra_compat.app_job_name(main)
    try:
        with pool.early_closed():  # the pool the preflight may start for a cores multirun, from its first worker
            preflight(sys.argv[1:], "config", early_pool=True, job_name=job_name or "preflight")
            if checked.CHECKED:  # what the preflight composed and checked, Hydra is not made to compose again
                hydra_compat.no_second_check()
                if checked.MODE_KNOWN:
                    hydra_compat.mode_known(checked.MODE)
                if checked.RUN_CONFIG is not None and job_name is not None:
                    hydra_compat.run_config_known(checked.RUN_CONFIG)
            with interrupts.kept():
                main()
                interrupts.check()  # dropped in the last kernel call: the user asked to stop, and is told what stands
    except KeyboardInterrupt as err:
        # complete set-ups and sessions are in the store; the one being written is not visible, and a rerun resumes
        why = "terminated (SIGTERM)" if isinstance(err, Terminated) else "interrupted"
        print(f"{why}: complete set-ups are stored; rerun the same command to compute the rest", file=sys.stderr)
        # exit now with 130: SystemExit(130) here was seen to end as a death by SIGINT (status -2) in about one run
        # of three when the signal had landed in compiled code; the store's locks are released by now
        import logging

        logging.shutdown()
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(143 if isinstance(err, Terminated) else 130)


if __name__ == "__main__":
    cli()
