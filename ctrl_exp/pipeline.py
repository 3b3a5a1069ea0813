"""``python -m ctrl_exp.pipeline ARGS``: ``python -m ctrl_exp ARGS`` plus the overrides set in params.yaml.

The DVC pipeline's sweep stages run through this, so that ``dvc exp run -S sessions=2 report@smoke`` reaches
the run as the Hydra override ``sessions=2``. params.yaml lists the keys a DVC experiment may set, each
``null`` ("the value of the item's preset, conf/experiment/<item>.yaml, else conf/config.yaml"); a non-null
value, nested keys joined with dots (``robustness: {setups: 5}`` -> ``robustness.setups=5``), is appended
to the command line, after the preset, so it wins over the preset as on the command line. ``-S +key=value``
adds any other key of conf/ to params.yaml (passed on as ``++key=value`` below a section: ``overrides``); a string at
a config group's key picks a file of that group (``learner: sarsa`` -> ``learner=sarsa``).

Why not DVC's Hydra composition (``hydra.enabled``): it writes the composition of conf/config.yaml (S = 10,
E = 10000) into params.yaml, where the smoke preset runs S = 3, E = 1500, and an override there cannot be
told from a default (``-S sessions=10`` on the smoke pipeline would look like no override at all).
"""

from __future__ import annotations

import math
import os
import re
import sys
from pathlib import Path

import yaml

PARAMS = "params.yaml"
_PLAIN = re.compile(r"^[A-Za-z_][A-Za-z0-9_./-]*$")
_WORDS = {"true", "false", "null", "none", "nan", "inf", "yes", "no", "on", "off"}


def value(v) -> str:
    """A YAML value as Hydra's override grammar reads it back to the same value."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        return ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, str):
        if _PLAIN.match(v) and v.lower() not in _WORDS:
            return v
        return "'" + v.replace("\\", "\\\\").replace("'", "\\'") + "'"
    if isinstance(v, list):
        return "[" + ",".join(value(x) for x in v) + "]"
    if v is None:
        return "null"
    raise TypeError(f"{PARAMS}: cannot pass {v!r} ({type(v).__name__}) as a Hydra override")


# the committed params.yaml's keys: every preset has them, so each is a plain override
COMMITTED = ("sessions", "episodes", "steps", "seed", "learner", "learning.gamma", "learning.alpha_scale",
             "metrics.eta_fraction", "metrics.n_minus", "robustness.setups", "robustness.seed",
             "robustness.perturbation", "env.integrator", "env.m", "env.l")


def overrides(params: dict | None, prefix: str = "") -> list[str]:
    """The non-null leaves of params as ``key=value`` Hydra overrides, in the file's order. A key that ``-S +key=...``
    added below a section (``tutor.switch_angle``, ``agent.state_threshold``) goes as ``++key=value`` (add or
    override): a config group's option may lack it, or a grid's cells may have it or not, where a plain override
    fails on the preset's own option (the checks then refuse a key that is unknown or that no set-up reads)."""
    out = []
    for k, v in (params or {}).items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.extend(overrides(v, key + "."))
        elif v is not None:
            out.append(f"{'++' if '.' in key and key not in COMMITTED else ''}{key}={value(v)}")
    return out


def read(path=PARAMS) -> list[str]:
    p = Path(path)
    if not p.is_file():
        return []
    params = yaml.safe_load(p.read_text()) or {}
    if not isinstance(params, dict):
        raise SystemExit(f"error: {p}: expected a mapping of keys to values (or null), got {type(params).__name__}")
    return overrides(params)


def command(args: list[str], path=PARAMS) -> list[str]:
    return [sys.executable, "-m", "ctrl_exp", *args, *read(path)]


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    cmd = command(argv)
    extra = cmd[3 + len(argv):]
    print(f"ctrl_exp.pipeline: python -m ctrl_exp {' '.join(argv)}"
          + (f" {' '.join(extra)}  (from {PARAMS})" if extra else f"  ({PARAMS} sets nothing)"),
          file=sys.stderr, flush=True)
    os.execv(sys.executable, cmd)


if __name__ == "__main__":
    main()
