"""From a composed Hydra config to validated set-ups. Plain Python: no Hydra needed to call it."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from omegaconf import DictConfig, OmegaConf

from .agents import Reward, Setup
from .errors import ConfigError, check, integer, number
from .evaluation import check_perturbation
from .grid import Grid
from .plant import Pendulum
from .tutor import gain

CONF_DIR = Path(__file__).resolve().parent.parent / "conf"
GRID_KEYS = {"agent", "reward", "omega"}


@dataclass(frozen=True)
class Options:
    sessions: int
    seed: int
    robustness_setups: int
    robustness_seed: int
    perturbation: float
    jobs: int | None = None  # workers for the sessions of a job; None: decided by the runner

    @property
    def robustness(self) -> dict:
        return {"setups": self.robustness_setups, "seed": self.robustness_seed, "perturbation": self.perturbation}


def group_preset(group: str, name) -> dict:
    path = CONF_DIR / group / f"{name}.yaml"
    options = sorted(p.stem for p in (CONF_DIR / group).glob("*.yaml"))
    check(isinstance(name, str) and path.is_file(), group, name, f"one of {options}")
    return OmegaConf.to_container(OmegaConf.load(path), resolve=True)


def _grid(d: dict) -> Grid:
    paper = Grid.paper()
    arrays = {}
    for name in ("angles", "velocities", "actions"):
        values = d.get(name)
        if values is None:
            arrays[name] = getattr(paper, name)
        else:
            check(isinstance(values, list) and all(isinstance(v, (int, float)) for v in values),
                  f"discretization.{name}", values, "null (the paper's) or a list of numbers")
            arrays[name] = np.array(values, dtype=float)
    try:
        return Grid(**arrays)
    except ConfigError as err:
        raise ConfigError(err.parameter.replace("grid.", "discretization."), err.value, err.allowed) from None


def build_setup(c: dict) -> Setup:
    """A Setup from a plain config dict (the resolved Hydra config of one set-up)."""
    agent, reward, env, tutor = c["agent"], c["reward"], c["env"], c["tutor"]
    for group, allowed in (("env", {f.name for f in dataclasses.fields(Pendulum)}),
                           ("reward", {f.name for f in dataclasses.fields(Reward)})):
        extra = set(c[group]) - allowed
        check(not extra, group, sorted(extra), f"keys among {sorted(allowed)}")
    plant = Pendulum(**env)
    rw = Reward(**reward)
    method = tutor.get("method", "gain")
    k = gain(plant, method, k=tutor.get("k"), poles=tutor.get("poles"), q=tutor.get("q"), r=tutor.get("r"))
    return Setup(
        agent=agent["name"], omega=number("omega", c["omega"]), reward=rw, plant=plant,
        grid=_grid(c.get("discretization") or {}), k=(float(k[0]), float(k[1])), eps_c=tutor["eps_c"],
        eps_rl=agent["eps_rl"], gamma=c["learning"]["gamma"], alpha_scale=c["learning"]["alpha_scale"],
        episodes=c["episodes"], steps=c["steps"], eta_fraction=c["metrics"]["eta_fraction"],
        n_minus=c["metrics"]["n_minus"])


def setup_configs(cfg: DictConfig | dict) -> list[dict]:
    """The resolved per-set-up config dicts of a job: the config itself, or its grid (or one grid cell)."""
    c = OmegaConf.to_container(cfg, resolve=True) if isinstance(cfg, DictConfig) else dict(cfg)
    c.pop("hydra", None)
    grid, cell = c.pop("grid", None), c.pop("cell", None)
    if grid is None:
        check(cell is None, "cell", cell, "null when no grid is given")
        return [c]
    check(isinstance(grid, list) and len(grid) > 0, "grid", grid, "a non-empty list of {agent, reward, omega}")
    entries = []
    for i, entry in enumerate(grid):
        check(isinstance(entry, dict) and set(entry) <= GRID_KEYS, f"grid[{i}]", entry,
              f"a mapping with keys among {sorted(GRID_KEYS)}")
        e = dict(c)
        for group in ("agent", "reward"):
            if group in entry and entry[group] != c[group]["name"]:
                e[group] = group_preset(group, entry[group])
        if "omega" in entry:
            e["omega"] = entry["omega"]
        entries.append(e)
    if cell is not None:
        check(isinstance(cell, int) and 0 <= cell < len(entries), "cell", cell,
              f"an index into grid, 0 ... {len(entries) - 1}")
        return [entries[cell]]
    return entries


def options(c: dict) -> Options:
    rob = c["robustness"]
    perturbation = check_perturbation(rob["perturbation"])
    jobs = c.get("jobs")
    check(jobs is None or jobs == -1 or (isinstance(jobs, int) and not isinstance(jobs, bool) and jobs >= 1),
          "jobs", jobs, "null, -1 or an integer >= 1")
    return Options(sessions=integer("sessions", c["sessions"]), seed=integer("seed", c["seed"], 0),
                   robustness_setups=integer("robustness.setups", rob["setups"], 0),
                   robustness_seed=integer("robustness.seed", rob["seed"], 0), perturbation=perturbation,
                   jobs=jobs)
