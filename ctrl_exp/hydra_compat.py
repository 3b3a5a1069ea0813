"""What ctrl-exp needs to run on hydra-core 1.3 and 1.4: the ``version_base`` argument each takes, and every
shortcut ctrl-exp takes through Hydra's internals, in one place.

Each shortcut only saves time: it hands Hydra a config it already composed, or skips a composition whose result is
known, and the configs are the ones Hydra's public path gives (tests/test_hydra_composition.py and
tests/test_launcher.py compare them). Each is taken only where the internal it needs is there with the signature it
was written for (hydra-core 1.3); anywhere else (hydra-core 1.4 renamed or removed several), or with
``CTRL_EXP_HYDRA_SHORTCUTS=0``, Hydra's public path runs instead: the same configs, a little slower.
"""

from __future__ import annotations

import functools
import importlib
import inspect
import os

SWITCH = "CTRL_EXP_HYDRA_SHORTCUTS"  # 0: never take a shortcut


def hydra_version() -> str:
    from importlib.metadata import version

    return version("hydra-core")


@functools.cache
def version_base() -> dict:
    """The ``version_base`` keyword for hydra.main, initialize and initialize_config_dir: "1.3" on hydra-core 1.3
    (its defaults, without the warning of an unset one); none on 1.4, which deprecates the argument (warning on
    every run) and has 1.3's behaviour as its own."""
    major, minor = (int(p) for p in hydra_version().split(".")[:2])
    return {"version_base": "1.3"} if (major, minor) < (1, 4) else {}


def enabled() -> bool:
    return os.environ.get(SWITCH, "1").strip() != "0"


@functools.cache
def _internal(module: str, name: str, parameters: tuple | None = None):
    """``module.name`` (``Class.method`` allowed) when it exists and, for a function, takes exactly these
    parameters; else None."""
    if not enabled():
        return None
    try:
        obj = importlib.import_module(module)
        for part in name.split("."):
            obj = getattr(obj, part)
    except (ImportError, AttributeError):
        return None
    if parameters is not None:
        try:
            if tuple(inspect.signature(obj).parameters) != parameters:
                return None
        except (TypeError, ValueError):
            return None
    return obj


def _loader_impl():
    return _internal("hydra._internal.config_loader_impl", "ConfigLoaderImpl")


# ---- composition of one config in two steps (config.cached_compose, config.sweep_configs) -------------------------
def apply_overrides():
    """Hydra's second step of a composition, the value overrides applied to the merged config
    (``ConfigLoaderImpl._apply_overrides_to_config(overrides, cfg)``), or None."""
    return _internal("hydra._internal.config_loader_impl", "ConfigLoaderImpl._apply_overrides_to_config",
                     ("overrides", "cfg"))


def overrides_dirname():
    """Hydra's ``get_overrides_dirname(overrides, exclude_keys, item_sep, kv_sep)`` (gone in hydra-core 1.4), or
    None."""
    return _internal("hydra._internal.config_loader_impl", "get_overrides_dirname",
                     ("overrides", "exclude_keys", "item_sep", "kv_sep"))


def is_group(loader, key: str) -> bool | None:
    """Whether ``key`` names a config group of the loader's repository (None: not known this way)."""
    repository = getattr(loader, "repository", None)
    exists = getattr(repository, "group_exists", None)
    return bool(exists(key)) if exists is not None and enabled() else None


# ---- the command line's process (__main__.cli) ------------------------------------------------------------------
def app_job_name(task_function) -> str | None:
    """The name Hydra gives the app's jobs (from the task function's module or file, as hydra.main finds it), or
    None."""
    detect = _internal("hydra._internal.utils", "detect_calling_file_or_module_from_task_function",
                       ("task_function",))
    name = _internal("hydra._internal.utils", "detect_task_name", ("calling_file", "calling_module"))
    return name(*detect(task_function)) if detect and name else None


def no_second_check() -> bool:
    """Hydra's basic sweeper composes every job of a batch before launching it (``validate_batch_is_legal``), to
    fail early; the launcher then composes each job again where it runs it. After a preflight that composed and
    checked every job of this command line, the sweeper's check repeats it (~0.15 s a job, in the launching
    process): skip it in this process."""
    sweeper = _internal("hydra._internal.core_plugins.basic_sweeper", "BasicSweeper")
    check = getattr(sweeper, "validate_batch_is_legal", None)
    if check is None or tuple(inspect.signature(check).parameters) != ("self", "batch"):
        return False
    sweeper.validate_batch_is_legal = lambda self, batch: None
    return True


def mode_known(mode) -> bool:
    """Hydra composes the command line's config once only to read hydra.mode (``Hydra.get_mode``), then again
    to run it (~0.1 s each). The preflight's composition of the same overrides has read it: Hydra is told."""
    hydra = _internal("hydra._internal.hydra", "Hydra")
    get_mode = _internal("hydra._internal.hydra", "Hydra.get_mode", ("self", "config_name", "overrides"))
    if hydra is None or get_mode is None:
        return False
    hydra.get_mode = lambda self, config_name, overrides: mode
    return True


def load_configuration():
    """Hydra's ``ConfigLoaderImpl.load_configuration`` of hydra-core 1.3's signature (1.4 added an argument), or
    None."""
    return _internal("hydra._internal.config_loader_impl", "ConfigLoaderImpl.load_configuration",
                     ("self", "config_name", "overrides", "run_mode", "from_shell", "validate_sweep_overrides"))


def run_config_known(known) -> bool:
    """Hydra composes the command line's config for a run's job or a multirun's sweep (~0.1 s) that the preflight
    composed just before with the same inputs (config, overrides in order, search path, job name, working folder,
    environment), plus ``hydra.mode=RUN`` or ``=MULTIRUN`` where the config leaves the mode unset: Hydra gets a copy of
    the preflight's (config.thawed), that override applied and listed as Hydra applies and lists it (it does not
    change the defaults list), once. A multirun only when its command line sweeps nothing (the sweeps are then its
    preset's, and its composition is the run's: no group left missing, nothing to skip). tests/test_launcher.py
    compares it with Hydra's own. Any other composition is Hydra's."""
    from omegaconf import read_write

    from .config import parse_overrides, thawed

    impl, apply, load = _loader_impl(), apply_overrides(), load_configuration()
    if impl is None or apply is None or load is None:
        return False
    where, name, known_overrides, adds, kept, mode = known
    taken = []

    # Hydra's own signature: it passes these by name
    def reused(self, config_name, overrides, run_mode, from_shell=True, validate_sweep_overrides=True):
        if (not taken and run_mode == mode and config_name == name and list(overrides) == known_overrides + adds
                and str(self.get_search_path()) == where):
            taken.append(True)
            cfg = thawed(kept)
            if adds:
                with read_write(cfg.hydra):
                    apply(parse_overrides(adds), cfg)
                    cfg.hydra.overrides.hydra.extend(adds)
            return cfg
        return load(self, config_name=config_name, overrides=overrides, run_mode=run_mode, from_shell=from_shell,
                    validate_sweep_overrides=validate_sweep_overrides)

    impl.load_configuration = reused
    return True


def configs_read_once() -> bool:
    """Every composition in a process reads and parses its YAML files anew (a quarter of the ~0.1 s a compose takes
    here); a multirun composes one config per grid cell and Hydra's own two or three. A file is parsed once per
    process and content and each reader gets its own copy (config.thawed), which Hydra then changes as it always does
    (it takes the defaults list out). conf/'s files are known by path, modification time and size (a long-lived
    process sees an edited YAML); the files of Hydra's own package (pkg://hydra.conf) by their path."""
    from hydra.core.plugins import Plugins
    from hydra.plugins.config_source import ConfigResult

    from .config import frozen, thawed

    registry = _internal("hydra._internal.sources_registry", "SourcesRegistry")
    if registry is None or tuple(inspect.signature(ConfigResult).parameters) != (
            "provider", "path", "config", "header", "defaults_list", "is_schema_source"):
        return False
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

    sources = []
    for scheme in ("file", "pkg"):
        try:
            source = registry.instance().resolve(scheme)
        except Exception:  # noqa: BLE001 (another Hydra's registry: its own reading)
            return False
        if getattr(source.load_config, "read_once", False):
            return True  # a second call in the process (a command line run in-process again): already so
        if tuple(inspect.signature(source.load_config).parameters) != ("self", "config_path"):
            return False
        sources.append(source)
    for source, identity in zip(sources, (of_file, of_package)):
        source.load_config = once(source.load_config, identity)
        source.load_config.read_once = True
    return True


def quick_help() -> bool:
    """Hydra's --help lists the config groups by asking its config loader for each group's options, and each
    question copies the whole config repository anew (~1.5 s in all here). Nothing changes between the questions
    of one --help: the copy is made once per (config name, overrides) and asked every question."""
    from hydra.core.object_type import ObjectType

    impl = _loader_impl()
    options = _internal("hydra._internal.config_loader_impl", "ConfigLoaderImpl.get_group_options",
                        ("self", "group_name", "results_filter", "config_name", "overrides"))
    repo = _internal("hydra._internal.config_loader_impl", "ConfigLoaderImpl._parse_overrides_and_create_caching_repo",
                     ("self", "config_name", "overrides"))
    if impl is None or options is None or repo is None:
        return False
    repos = {}

    def get_group_options(self, group_name, results_filter=ObjectType.CONFIG, config_name=None, overrides=None):
        key = (id(self), config_name, tuple(overrides or ()))
        if key not in repos:
            repos[key] = self._parse_overrides_and_create_caching_repo(config_name, list(overrides or ()))[1]
        return repos[key].get_group_options(group_name, results_filter)

    impl.get_group_options = get_group_options
    return True
