"""The results store -> the set-ups a report shows (and the folders it could not show, with why)."""

from __future__ import annotations

import fnmatch
import json
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from .. import identity, store
from ..errors import ConfigError, check
from ..labels import unique as unique_labels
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
        """The page's order: by reward, learner (QL's first), scheme, omega, tutor (by its conf/tutor option),
        integrator."""
        from ..codes import LEARNERS
        from ..labels import stored_tutor, tutor_name

        learner = list(LEARNERS).index(self.meta["identity"].get("learner", "q"))
        tutor = "" if self.meta["agent"] == "ql" else (tutor_name(self) or "~" + stored_tutor(self))
        return (REWARD_ORDER.get(self.reward, 9), learner, AGENT_ORDER.get(self.meta["agent"], 9),
                self.meta.get("omega") or 0.0, tutor, self.meta.get("integrator", ""), self.key)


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
        elif (v := _version(p)) is not None and v != identity.STORE_VERSION:
            skipped.append((p.name, f"written by store version {v}, not {identity.STORE_VERSION}: its set-up is "
                                    "computed anew under a new key by the command that made it (docs/store.md)"))
        else:
            dirs.append(p)
    if select:
        dirs = [d for d in dirs if matches(d.name, select)]
        check(bool(dirs), "select", patterns(select), f"patterns matching set-up folders in {results_dir}")
    check(bool(dirs), "results_dir", str(results_dir), "a results store holding at least one complete set-up")
    out = sorted((_read(d, sessions) for d in dirs), key=SetupData.order)
    unique_labels(out)
    return out, skipped


def plant_of(sd):
    """The plant of a stored set-up, rebuilt from its identity (the pendulum's has no name)."""
    from ..plants import PLANTS

    fields = dict(sd.meta["identity"]["plant"])
    return PLANTS[fields.pop("name", "pendulum")](**fields)


__all__ = ["SetupData", "load", "matches", "patterns", "ConfigError"]
