"""The results store -> the set-ups a report shows (and the folders it could not show, with why)."""

from __future__ import annotations

import fnmatch
import functools
import json
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from .. import store
from ..errors import ConfigError, check
from ..store import StoreError

REWARD_ORDER = {"distance": 0, "gym": 1}
# what only a tutoring scheme has: a set-up differing from QL in these alone is compared with that QL
SCHEME_KEYS = ("agent", "tutor", "omega", "state_threshold")
AGENT_ORDER = {"ql": 0, "ctql": 1, "pctql": 2}
META_KEYS = ("key", "label", "agent", "reward", "episodes", "steps", "seed", "tutor_k", "x_max", "eta",
             "integrator", "robustness_setups", "identity", "versions", "beta", "omega")
COLUMNS = {"episodes": ("session", "episode", "J", "tutor_fraction", "goal"),
           "control": ("session", "setup", "k_g", "e_g_over_xmax", "goal"),
           "trajectories": ("session", "k", "u")}


@dataclass
class SetupData:
    key: str
    meta: dict
    episodes: pd.DataFrame
    control: pd.DataFrame
    trajectories: pd.DataFrame
    tutor: pd.DataFrame | None = None  # the tutor alone from the nominal start and the design (tutored set-ups)
    label: str = field(default="")  # unique in the report: the stored label, plus what sets it apart
    sequential: dict | None = None  # a sessions=auto run's decisions for this set-up (store.read_sequential)

    def __post_init__(self):
        self.label = self.label or self.meta["label"]

    @property
    def reward(self) -> str:
        return self.meta["reward"]

    @property
    def comparable(self) -> str:
        """Identity without what distinguishes agents: set-ups with equal values can be compared."""
        ident = {k: v for k, v in self.meta["identity"].items() if k not in SCHEME_KEYS}
        return json.dumps(ident, sort_keys=True)

    @property
    def sizes(self) -> str:
        m = self.meta
        return f"S={m['sessions']} E={m['episodes']} N={m['steps']}"

    def order(self):
        return (REWARD_ORDER.get(self.reward, 9), AGENT_ORDER.get(self.meta["agent"], 9),
                self.meta.get("omega") or 0.0, self.key)


def patterns(p) -> list[str]:
    return [p] if isinstance(p, str) else list(p)


def matches(name: str, p) -> bool:
    """Does a set-up folder name match one of the glob patterns (a string or a list)?"""
    return any(fnmatch.fnmatch(name, x) for x in patterns(p))


def _check_select(name: str, value) -> None:
    ok = value is None or isinstance(value, str) or (isinstance(value, list) and all(isinstance(v, str)
                                                                                    for v in value))
    allowed = "null (every set-up), a glob pattern or a list of glob patterns on set-up folder names"
    check(ok, name, value, allowed)
    check(value not in ("", []), name, value, f"{allowed}; none selects no set-up, which makes no report")


def _read(d: Path, sessions: int | None) -> SetupData:
    """A set-up's tables over the sessions used (every stored one, or the first ``sessions``), each part checked
    against its manifest's sha256 first; meta["sessions"] says how many were used."""
    used = store.setup_sessions(d, sessions)  # every file it reads checked first
    meta = store.read_meta(d)
    missing = [k for k in META_KEYS if not isinstance(meta, dict) or k not in meta]
    if missing:
        raise StoreError(d / "meta.json", f"lacks the keys {missing}; delete the set-up folder or rerun it with "
                                          "force=true")
    meta = {**meta, "sessions": len(used)}
    tables = {}
    for name, cols in COLUMNS.items():
        t = store.read_sessions(d, name, used).to_pandas()
        absent = [c for c in cols if c not in t.columns]
        if absent or len(t) == 0:
            raise StoreError(store.part_dir(d, used[0]) / f"{name}.parquet", (f"lacks the columns {absent}" if absent
                             else "has no rows") + "; delete the set-up folder or rerun it with force=true")
        tables[name] = t
    ep = tables["episodes"]
    if ep.session.dtype.kind not in "iu" or ep.J.dtype.kind != "f":
        raise StoreError(d / store.SESSIONS, f"its session and J columns are {ep.session.dtype} and "
                         f"{ep.J.dtype}, where the store writes int32 and float64; delete the set-up folder or "
                         "rerun it with force=true")
    store.check_episodes(d, ep.session.to_numpy(), ep.J.to_numpy(), used, meta["episodes"])
    tutor = store.read_table(d, "tutor").to_pandas() if (d / "tutor.parquet").is_file() else None
    return SetupData(d.name, meta, tables["episodes"], tables["control"], tables["trajectories"], tutor,
                     sequential=store.read_sequential(d.parent, d.name))


def _version(d: Path) -> int | None:
    """The store version a set-up folder was written by (meta.json's identity), None if unreadable."""
    try:
        return json.loads((d / "meta.json").read_text())["identity"]["store_version"]
    except (OSError, ValueError, KeyError, TypeError):
        return None


def load(results_dir, select=None, sessions=None) -> tuple[list[SetupData], list[tuple[str, str]]]:
    """The complete set-ups (sorted, labels made unique) and the entries skipped, each with why. sessions: how
    many of each set-up's sessions to use (None: all stored)."""
    _check_select("select", select)
    check(sessions is None or (isinstance(sessions, int) and not isinstance(sessions, bool) and sessions >= 1),
          "sessions", sessions, "null (every stored session) or an integer >= 1 (the first ones of each set-up)")
    path = Path(results_dir)
    check(path.is_dir(), "results_dir", str(results_dir), "an existing results store folder")
    skipped, dirs = [], []
    for p in sorted(path.iterdir()):
        if p.name.startswith("."):
            continue  # the store's own: locks, folders being written
        if not p.is_dir():
            skipped.append((p.name, "a file, not a set-up folder"))
        elif not (p / "meta.json").is_file():
            skipped.append((p.name, "no meta.json: not a complete set-up (unfinished, or not written by ctrl-exp)"))
        elif (v := _version(p)) is not None and v != store.STORE_VERSION:
            skipped.append((p.name, f"written by store version {v}, not {store.STORE_VERSION}: its set-up is "
                                    "computed anew under a new key by the command that made it (docs/store.md)"))
        else:
            dirs.append(p)
    if select:
        dirs = [d for d in dirs if matches(d.name, select)]
        check(bool(dirs), "select", patterns(select), f"patterns matching set-up folders in {results_dir}")
    check(bool(dirs), "results_dir", str(results_dir), "a results store holding at least one complete set-up")
    out = sorted((_read(d, sessions) for d in dirs), key=SetupData.order)
    _unique_labels(out)
    return out, skipped


SHORT = {"episodes": "E", "sessions": "S", "steps": "N", "plant.integrator": "", "seed": "seed"}


def _flat(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flat(v, key + "."))
        else:
            out[key] = v
    return out


def _show(key: str, value, paper_grid: dict) -> str:
    short = SHORT.get(key, key.split(".", 1)[-1] if key.startswith(("plant.", "reward.")) else key)
    if isinstance(value, list) and len(value) > 4:
        value = "paper" if paper_grid.get(key) == value else f"{len(value)} values"
    elif isinstance(value, list) and all(isinstance(v, float) for v in value):
        value = f"[{', '.join(f'{v:.3g}' for v in value)}]"  # a gain K: three digits tell gains apart
    return f"{short}={value}" if short else str(value)


_TUTOR_OWN = ("k", "eps_c", "kind", "switch_angle", "pump_gain", "model")  # what a tutor option sets (not action)


def _tutor_key(tutor: dict) -> str:
    return json.dumps({k: tutor[k] for k in _TUTOR_OWN if k in tutor}, sort_keys=True)


@functools.cache
def _tutor_options(plant: str) -> dict[str, str]:
    """conf/tutor's options as a set-up of this plant stores them: what each puts in the identity -> its name (an
    option the plant refuses is left out; two options giving one tutor: neither is named)."""
    from .. import CONF_DIR
    from ..config import build_setup, composer, setup_configs

    found: dict[str, list[str]] = {}
    with composer() as compose:
        for path in sorted((CONF_DIR / "tutor").glob("*.yaml")):
            overrides = [f"env={plant}", f"tutor={path.stem}", "agent=ctql"]
            try:
                s = build_setup(setup_configs(compose(overrides), overrides)[0])
            except Exception:  # noqa: BLE001 (a tutor of the other plant: not an option here)
                continue
            found.setdefault(_tutor_key(store.identity(s, 0, {"setups": 0, "seed": 0, "perturbation": 0.0})["tutor"]),
                             []).append(path.stem)
    return {k: names[0] for k, names in found.items() if len(names) == 1}


def _tutor_names(group: list[SetupData]) -> dict[str, str] | None:
    """Each set-up's tutor by its conf/tutor option name, where every one of the group is one of them (else None)."""
    names = {}
    for sd in group:
        tutor = sd.meta["identity"].get("tutor")
        name = _tutor_options(sd.meta.get("plant", "pendulum")).get(_tutor_key(tutor)) if tutor else None
        if name is None:
            return None
        names[sd.key] = name
    return names


def _unique_labels(setups: list[SetupData]) -> None:
    """Two set-ups with one label (and reward) get what tells them apart, read off their identities:
    "CTQL (E=2000)", "CTQL (euler, action=continuous)"."""
    from ..grid import Grid
    paper = Grid.paper()
    paper_grid = {f"grid.{n}": v for n, v in paper.named().items()}
    groups: dict[tuple, list[SetupData]] = {}
    for sd in setups:
        groups.setdefault((sd.meta["label"], sd.reward), []).append(sd)
    for group in groups.values():
        if len(group) < 2:
            continue
        flat = {sd.key: _flat(sd.meta["identity"]) for sd in group}
        keys = sorted({k for f in flat.values() for k in f})
        differ = [k for k in keys if k != "store_version"
                  and len({json.dumps(f.get(k), sort_keys=True) for f in flat.values()}) > 1]
        own = [k for k in differ if k.split(".")[0] == "tutor" and k.split(".", 1)[-1] in _TUTOR_OWN]
        names = _tutor_names(group) if own else None
        if names is not None:  # the tutors by their option names (tutor=cartpole_lqr), not by their gains
            differ = [k for k in differ if k not in own] + ["tutor"]
            for sd in group:
                flat[sd.key]["tutor"] = names[sd.key]
        # each set-up says where it departs from the group's most common value (the baseline of a study)
        common = {}
        for k in differ:
            values = [json.dumps(f.get(k), sort_keys=True) for f in flat.values()]
            counts = sorted((values.count(v) for v in set(values)), reverse=True)
            top = max(dict.fromkeys(values), key=values.count)
            # a common value only where one value clearly is (ties: every set-up says its own)
            common[k] = top if counts[0] > 1 and counts[0] > counts[1] else None
        labels = {}
        for sd in group:
            f = flat[sd.key]
            labels[sd.key] = ", ".join(_show(k, f.get(k), paper_grid) for k in differ
                                       if json.dumps(f.get(k), sort_keys=True) != common[k]
                                       and f.get(k) is not None) or "baseline"
        for sd in group:
            if list(labels.values()).count(labels[sd.key]) > 1:
                labels[sd.key] += ", " + sd.key.rsplit("-", 1)[-1]
            sd.label = f"{sd.meta['label']} ({labels[sd.key]})"


def plant_of(sd):
    """The plant of a stored set-up, rebuilt from its identity (the pendulum's has no name)."""
    from ..plants import PLANTS

    fields = dict(sd.meta["identity"]["plant"])
    return PLANTS[fields.pop("name", "pendulum")](**fields)


__all__ = ["SetupData", "load", "matches", "patterns", "ConfigError"]
