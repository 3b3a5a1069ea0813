"""``python -m ctrl_exp``: the Hydra experiment runner (see README)."""

from __future__ import annotations

import os
import signal
import sys

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from omegaconf import DictConfig

from . import CONF_DIR, interrupts, pool
from .errors import ConfigError
from .failed_task import TaskFailed
from .preflight import preflight


# an absolute path: run as a console script (ctrl-exp), Hydra would read a relative one as a package
@hydra.main(version_base="1.3", config_path=str(CONF_DIR), config_name="config")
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


def _no_second_check() -> None:
    """Hydra's basic sweeper composes every job of a batch before launching it (``validate_batch_is_legal``), to
    fail early; the launcher then composes each job again where it runs it. After a preflight that composed and
    checked every job of this command line, the sweeper's check repeats it (~0.15 s a job, in the launching
    process): skip it in this process."""
    from hydra._internal.core_plugins.basic_sweeper import BasicSweeper

    BasicSweeper.validate_batch_is_legal = lambda self, batch: None


def _mode_known(mode) -> None:
    """Hydra composes the command line's config once only to read hydra.mode (``Hydra.get_mode``), then again
    to run it (~0.1 s each). The preflight's composition of the same overrides has read it: Hydra is told."""
    from hydra._internal.hydra import Hydra

    Hydra.get_mode = lambda self, config_name, overrides: mode


def _run_config_known(known) -> None:
    """Hydra composes the command line's config for a run's job or a multirun's sweep (~0.1 s) that the preflight
    composed just before with the same inputs (config, overrides in order, search path, job name, working folder,
    environment), plus ``hydra.mode=RUN`` or ``=MULTIRUN`` where the config leaves the mode unset: Hydra gets a copy of
    the preflight's (config.thawed), that override applied and listed as Hydra applies and lists it (it does not
    change the defaults list), once. A multirun only when its command line sweeps nothing (the sweeps are then its
    preset's, and its composition is the run's: no group left missing, nothing to skip). tests/test_launcher.py
    compares it with Hydra's own. Any other composition is Hydra's."""
    from hydra._internal.config_loader_impl import ConfigLoaderImpl
    from omegaconf import read_write

    from .config import parse_overrides, thawed

    where, name, known_overrides, adds, kept, mode = known
    load = ConfigLoaderImpl.load_configuration
    taken = []

    # Hydra's own signature: it passes these by name
    def load_configuration(self, config_name, overrides, run_mode, from_shell=True, validate_sweep_overrides=True):
        if (not taken and run_mode == mode and config_name == name and list(overrides) == known_overrides + adds
                and str(self.get_search_path()) == where):
            taken.append(True)
            cfg = thawed(kept)
            if adds:
                with read_write(cfg.hydra):
                    ConfigLoaderImpl._apply_overrides_to_config(parse_overrides(adds), cfg)
                    cfg.hydra.overrides.hydra.extend(adds)
            return cfg
        return load(self, config_name=config_name, overrides=overrides, run_mode=run_mode, from_shell=from_shell,
                    validate_sweep_overrides=validate_sweep_overrides)

    ConfigLoaderImpl.load_configuration = load_configuration


def _app_job_name() -> str:
    """The name Hydra gives the app's jobs (from the task function's module or file, as hydra.main finds it)."""
    from hydra._internal.utils import detect_calling_file_or_module_from_task_function, detect_task_name

    return detect_task_name(*detect_calling_file_or_module_from_task_function(main))


def _configs_read_once() -> None:
    """Every composition in a process reads and parses its YAML files anew (a quarter of the ~0.1 s a compose takes
    here); a multirun composes one config per grid cell and Hydra's own two or three. A file is parsed once per
    process and content and each reader gets its own copy (config.thawed), which Hydra then changes as it always does
    (it takes the defaults list out). conf/'s files are known by path, modification time and size (a long-lived
    process sees an edited YAML); the files of Hydra's own package (pkg://hydra.conf) by their path."""
    from hydra._internal.sources_registry import SourcesRegistry
    from hydra.core.plugins import Plugins
    from hydra.plugins.config_source import ConfigResult

    from .config import frozen, thawed

    Plugins.instance()  # Hydra's plugin scan registers the classes it reads configs with (its own copies)
    parsed: dict[tuple, tuple] = {}

    def once(read, identity):
        def load_config(self, config_path: str) -> ConfigResult:
            key = identity(self, config_path)
            if key is None:
                return read(self, config_path)  # Hydra's own error
            if key not in parsed:
                first = read(self, config_path)
                parsed[key] = (frozen(first.config), first.path, first.provider, first.header)
            config, path, provider, header = parsed[key]
            return ConfigResult(config=thawed(config), path=path, provider=provider, header=dict(header))
        return load_config

    def of_file(self, config_path):
        full = os.path.realpath(os.path.join(self.path, self._normalize_file_name(config_path)))
        try:
            st = os.stat(full)
        except OSError:
            return None
        return (self.provider, self.path, full, st.st_mtime_ns, st.st_size)

    def of_package(self, config_path):
        return (self.provider, self.path, self._normalize_file_name(config_path)) if self.path == "hydra.conf" else None

    for scheme, identity in (("file", of_file), ("pkg", of_package)):
        source = SourcesRegistry.instance().resolve(scheme)
        source.load_config = once(source.load_config, identity)


def _quick_help() -> None:
    """Hydra's --help lists the config groups by asking its config loader for each group's options, and each
    question copies the whole config repository anew (~1.5 s in all here). Nothing changes between the questions
    of one --help: the copy is made once per (config name, overrides) and asked every question."""
    from hydra._internal.config_loader_impl import ConfigLoaderImpl
    from hydra.core.object_type import ObjectType

    repos = {}

    def get_group_options(self, group_name, results_filter=ObjectType.CONFIG, config_name=None, overrides=None):
        key = (id(self), config_name, tuple(overrides or ()))
        if key not in repos:
            repos[key] = self._parse_overrides_and_create_caching_repo(config_name, list(overrides or ()))[1]
        return repos[key].get_group_options(group_name, results_filter)

    ConfigLoaderImpl.get_group_options = get_group_options


class Terminated(KeyboardInterrupt):
    """SIGTERM (a scheduler's or a user's kill): ends the command as Ctrl-C does, nothing half-written."""


def _terminate(signum, frame) -> None:
    raise Terminated


def cli() -> None:
    import ctrl_exp.preflight as checked

    signal.signal(signal.SIGTERM, _terminate)

    if any(a in ("-h", "--help", "--hydra-help") for a in sys.argv[1:]):
        _quick_help()
    _configs_read_once()
    try:
        with pool.early_closed():  # the pool the preflight may start for a cores multirun, from its first worker
            preflight(sys.argv[1:], "config", early_pool=True, job_name=_app_job_name())
            if checked.CHECKED:
                _no_second_check()
                if checked.MODE_KNOWN:
                    _mode_known(checked.MODE)
                if checked.RUN_CONFIG is not None:
                    _run_config_known(checked.RUN_CONFIG)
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
