"""Check every job of a command line before Hydra launches anything.

A user mistake must end in one line naming the parameter, not in a traceback from a launcher's
worker after other jobs have started. So the command line's sweeps are expanded here and each job's
config is composed with Hydra's compose API and validated, in the parent process, in milliseconds.
"""

from __future__ import annotations

import itertools
import sys

from hydra import compose, initialize_config_dir
from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.errors import HydraException, MissingConfigException
from omegaconf.errors import OmegaConfBaseException

from .config import CONF_DIR, build_setup, options, setup_configs
from .errors import ConfigError
from .store import prepare

# flags after which Hydra does not run the app, or reads another config: leave those to Hydra
_HANDS_OFF = {"-h", "--help", "--hydra-help", "-c", "--cfg", "-i", "--info", "-p", "--package", "-cp",
              "--config-path", "-cn", "--config-name", "-cd", "--config-dir", "-sc", "--shell-completion",
              "--resolve", "--version"}
MAX_CHECKED = 2000


def job_overrides(args: list[str]) -> list[list[str]] | None:
    """The override list of every job the command line asks for; None when Hydra must handle it alone."""
    if any(a.split("=")[0] in _HANDS_OFF for a in args):
        return None
    overrides = [a for a in args if not a.startswith("-")]
    parsed = OverridesParser.create().parse_overrides(overrides)
    axes = []
    for o in parsed:
        if o.is_sweep_override():
            axes.append([f"{o.get_key_element()}={v}" for v in o.sweep_string_iterator()])
        else:
            axes.append([o.input_line])
    return [list(c) for c in itertools.islice(itertools.product(*axes), MAX_CHECKED)]


def _one_line(err: Exception) -> str:
    if isinstance(err, MissingConfigException) and err.missing_cfg_file:
        group, _, name = err.missing_cfg_file.rpartition("/")
        # Hydra lists the options it knows (plugins' included) after "Available options in ..."
        lines = str(err).split("Available options", 1)[-1].splitlines()[1:]
        options_ = [line.strip() for line in itertools.takewhile(lambda x: x.startswith("\t"), lines)]
        return f"{group}={name} is not allowed: expected one of {options_}"
    text = [line.strip() for line in str(err).strip().splitlines() if line.strip()]
    if not text:
        return type(err).__name__
    # Hydra's messages put the what first and the why last ("Could not override 'x'. ... not in struct")
    return text[0] if len(text) == 1 else f"{text[0]} {text[-1]}"


def validate_run(cfg) -> None:
    """What the runner would reject, checked without running anything."""
    configs = setup_configs(cfg)
    options(configs[0])
    for c in configs:
        build_setup(c)
    prepare(configs[0]["results_dir"])


def preflight(args: list[str], config_name: str, validate=validate_run) -> None:
    """Exit with one line on stderr (status 2) if any job of the command line is invalid."""
    try:
        jobs = job_overrides(args)
        if jobs is not None:
            with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3", job_name="preflight"):
                for overrides in jobs:
                    cfg = compose(config_name=config_name, overrides=overrides)
                    if validate is not None:
                        validate(cfg)
    except ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        raise SystemExit(2) from None
    except (HydraException, OmegaConfBaseException, ValueError, KeyError, TypeError) as err:
        print(f"error: {_one_line(err)}", file=sys.stderr)
        raise SystemExit(2) from None
