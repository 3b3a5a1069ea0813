"""``python -m ctrl_exp``: the Hydra experiment runner (see README)."""

from __future__ import annotations

import sys
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from omegaconf import DictConfig

from .errors import ConfigError
from .preflight import preflight


# an absolute path: run as a console script (ctrl-exp), Hydra would read a relative one as a package
@hydra.main(version_base="1.3", config_path=str(Path(__file__).resolve().parents[1] / "conf"), config_name="config")
def main(cfg: DictConfig) -> None:
    from .runner import run

    hc = HydraConfig.get()
    multirun = hc.mode == RunMode.MULTIRUN
    try:
        run(cfg, overrides=list(hc.overrides.task), multirun=multirun, job=hc.job.num if multirun else None)
    except ConfigError as err:
        # a user mistake: one line, no traceback, non-zero exit (also from a launcher's worker)
        print(f"error: {err}", file=sys.stderr, flush=True)
        raise SystemExit(2) from None


def cli() -> None:
    preflight(sys.argv[1:], "config")
    main()


if __name__ == "__main__":
    cli()
