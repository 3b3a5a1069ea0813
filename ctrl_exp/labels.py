"""What tells set-ups of one label apart, read off their store identities: "CTQL (E=2000)", "CTQL (euler,
tutor.action=continuous)", "CTQL (tutor=cartpole_lqr)", "DQN (learner.tau=0.5)"; the one that departs from the
group's most common values nowhere, "CTQL (common settings)" (not "baseline": that is the untutored set-up). The
report's labels and the command's result lines both say it this way; a tutor that a conf/tutor option sets is
called by the option's name ("CTQL [energy_wrong_model tutor]"). A set-up here is anything with ``key``, ``meta``
(its meta.json), ``reward`` and a ``label`` to set."""

from __future__ import annotations

import functools
import json
import re

import numpy as np

from . import identity
from .spec import dotted

SHORT = {"episodes": "E", "sessions": "S", "steps": "N", "plant.integrator": "", "seed": "seed", "plant": ""}



@functools.cache
def _declared(key: str):
    """The one setting the declarations (spec.py) put at an identity path, or None (grid.angles, two plants' env.m)."""
    from . import spec

    found = [s for s in spec.settings() if s.at == key]
    return found[0] if len(found) == 1 else None


def _setting(key: str) -> str:
    """An identity path by the config key that sets it (dqn.tau -> learner.tau, q_init -> learning.q_init,
    reward.prize as itself; plant.m -> env.m and grid.angles -> discretization.angles where no one declaration sits
    there)."""
    s = _declared(key)
    if s is not None:
        return s.key
    for path, config in (("plant.", "env."), ("grid.", "discretization.")):
        if key.startswith(path):
            return config + key[len(path):]
    return key


def value_at(flat: dict, key: str):
    """A set-up's value at an identity path; where its identity leaves the path out at the setting's ``omitted``
    value (learner.tau=1.0, added after the paper's keys were fixed), that value."""
    from .spec import ALWAYS

    s = _declared(key)
    if key not in flat and s is not None and s.omitted is not ALWAYS:
        return s.omitted
    return flat.get(key)


def _show(key: str, value, paper_grid: dict, brief: bool = True) -> str:
    short = SHORT.get(key, _setting(key)) if brief else _setting(key)
    if isinstance(value, list) and len(value) > 4:
        steps = np.diff(np.asarray(value, dtype=float))
        value = "paper" if paper_grid.get(key) == value else (
            f"a uniform grid of {len(value)} values from {value[0]:.3g} to {value[-1]:.3g}"
            if np.allclose(steps, steps[0], rtol=1e-6, atol=1e-9) else f"another grid of {len(value)} values")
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
    from . import CONF_DIR

    found: dict[str, list[str]] = {}
    for path in sorted((CONF_DIR / "tutor").glob("*.yaml")):
        try:
            s = build_setup_of(plant, path)
        except Exception:  # noqa: BLE001 (a tutor of the other plant: not an option here)
            continue
        found.setdefault(_tutor_key(identity.of(s, 0, {"setups": 0, "seed": 0, "perturbation": 0.0})["tutor"]),
                         []).append(path.stem)
    return {k: names[0] for k, names in found.items() if len(names) == 1}


def option_config(plant: str, path):
    """The config of ``env=<plant> tutor=<option> agent=ctql``: the plant's composed once (Hydra's compose), its
    tutor node replaced by the option's file, which is what Hydra's composition of a group option without a
    defaults list of its own gives (tests/test_report_trust.py holds the two equal for every option); an option
    with a defaults list is composed by Hydra itself. One composition per plant instead of one per option (~0.3 s
    each: the report named tutors in ~2.7 s)."""
    from omegaconf import OmegaConf

    from .config import composer, thawed

    option = OmegaConf.load(path)
    with composer() as compose:
        if "defaults" in option:
            return compose([f"env={plant}", f"tutor={path.stem}", "agent=ctql"])
        cfg = thawed(_plant_config(plant, compose))
    cfg.tutor = option
    return cfg


_PLANT_CONFIGS: dict[str, object] = {}


def _plant_config(plant: str, compose):
    from .config import frozen

    if plant not in _PLANT_CONFIGS:
        _PLANT_CONFIGS[plant] = frozen(compose([f"env={plant}", "agent=ctql"]))
    return _PLANT_CONFIGS[plant]


def build_setup_of(plant: str, path):
    from .config import build_setup, setup_configs

    overrides = [f"env={plant}", f"tutor={path.stem}", "agent=ctql"]
    return build_setup(setup_configs(option_config(plant, path), overrides)[0])


# what a claims group's name leaves out: the sizes and the robustness design (the page's header says the sizes; a
# small run's are not a departure worth naming in every group), the seed
_SIZES = ("episodes", "steps", "n_minus", "seed", "store_version")


@functools.cache
def _paper_settings(plant: str) -> dict:
    """The plant's default set-ups' dotted identities merged (CTQL with the distance reward, QL with the gym reward):
    what a claims group departs from (the pendulum's are the paper's)."""
    from .config import build_setup, composer, setup_configs

    out = {}
    with composer() as compose:
        for overrides in ([f"env={plant}", "agent=ctql"], [f"env={plant}", "agent=ql", "reward=gym"]):
            s = build_setup(setup_configs(compose(overrides), overrides)[0])
            out.update(dotted(identity.of(s, 0, {"setups": 0, "seed": 0, "perturbation": 0.0})))
    return out


def from_paper(flat: dict, plant: str, tutor: str | None) -> list[str]:
    """Where a claims group's settings (its dotted identity: claims' report._group_settings) depart from the plant's
    defaults, the paper's for the pendulum: ["env.integrator=euler", "reward.prize=0.0", "tutor=energy"], each by its
    config key; the tutor by its option's name (``tutor``) where it has one, else by the fields that differ."""
    from .grid import Grid
    paper = _paper_settings(plant)
    paper_grid = {f"grid.{n}": v for n, v in Grid.paper().named().items()}
    fields = {k for k in set(flat) | set(paper) if k.startswith("tutor.") and k.split(".", 1)[1] in _TUTOR_OWN}
    out = []
    if tutor is not None and any(k in flat for k in fields) and any(value_at(flat, k) != value_at(paper, k)
                                                                      for k in fields):
        out.append(f"tutor={tutor}")  # another tutor: by its option's name, not its every field
    for k in sorted(flat):
        if k.startswith(("robustness.", *_SIZES)) or (tutor is not None and k in fields):
            continue  # said apart, or a named tutor's fields (by its name above where it is not the paper's)
        if json.dumps(value_at(flat, k), sort_keys=True) != json.dumps(value_at(paper, k), sort_keys=True):
            out.append(_show(k, value_at(flat, k), paper_grid, brief=False))
    return out


def stored_tutor(sd) -> str:
    """A set-up's tutor as its identity stores it, as one string: set-ups with one tutor have the same."""
    return json.dumps(sd.meta["identity"].get("tutor"), sort_keys=True)


def tutor_name(sd) -> str | None:
    """The conf/tutor option whose tutor a set-up stores (None: untutored, or a tutor of the user's own)."""
    tutor = sd.meta["identity"].get("tutor")
    return _tutor_options(sd.meta.get("plant", "pendulum")).get(_tutor_key(tutor)) if tutor else None


def _tutor_names(group: list) -> dict[str, str] | None:
    """Each set-up's tutor by its conf/tutor option name, where every one of the group is one of them (else None)."""
    names = {}
    for sd in group:
        name = tutor_name(sd)
        if name is None:
            return None
        names[sd.key] = name
    return names


# a tutor's part of a stored label (agents.Setup.label): its kind, and the model it believes where that is not the
# plant's: "CTQL [energy tutor, l=1.3] ω=0.05"
_TUTOR_PART = re.compile(r"\[(\w+) tutor(, [^\]]*)?\]")


def with_tutor_part(label: str) -> bool:
    """Whether a stored label names its tutor's kind (which ``named`` may replace by an option's name)."""
    return _TUTOR_PART.search(label) is not None


def named(sd) -> str:
    """The stored label with the tutor's kind and model replaced by the conf/tutor option that sets that tutor, where
    the option's name is not the kind's ("CTQL [energy tutor, l=1.3]" -> "CTQL [energy_wrong_model tutor]"); the
    label as stored where no option sets it (a tutor overridden on the command line says what differs) or the
    option is the kind's own (tutor=energy: "CTQL [energy tutor]")."""
    label = sd.meta["label"]
    part = _TUTOR_PART.search(label)
    name = tutor_name(sd) if part else None
    if name is None or name == part.group(1):
        return label
    return label[:part.start()] + f"[{name} tutor]" + label[part.end():]


def _by_plant(key: str, flat: dict, plants: dict) -> bool:
    """Whether a key's value follows from the plant alone (one value per plant: its grid, its eta), so that naming
    the plant says it."""
    seen: dict[str, set] = {}
    for k, f in flat.items():
        seen.setdefault(plants[k], set()).add(json.dumps(f.get(key), sort_keys=True))
    return all(len(v) == 1 for v in seen.values())


def unique(setups: list) -> None:
    """Each set-up's label, its tutor by name (``named``; beside a shaped tutor's "CTQL [energy tutor]" a linear one's
    too, which its stored label leaves unsaid: "CTQL [paper tutor]"); two set-ups with one label (and reward) get what
    tells them apart, read off their identities: "CTQL (E=2000)", "CTQL (euler, tutor.action=continuous)", each
    setting by its config key (``_setting``)."""
    from .grid import Grid
    paper = Grid.paper()
    paper_grid = {f"grid.{n}": v for n, v in paper.named().items()}
    groups: dict[tuple, list] = {}
    base = {sd.key: named(sd) for sd in setups}
    tutored = [sd for sd in setups if sd.meta["identity"].get("tutor")]
    if any(with_tutor_part(base[sd.key]) for sd in tutored) and len({stored_tutor(sd) for sd in tutored}) > 1:
        # beside a shaped tutor's "[energy tutor]" a linear one is named too, which its stored label leaves unsaid
        for sd in tutored:
            name = None if with_tutor_part(base[sd.key]) else tutor_name(sd)
            if name is not None:  # "CTQL [paper tutor]", "pCTQL [paper tutor] ω=0.05" beside "CTQL [energy tutor]"
                scheme, *rest = base[sd.key].split(" ", 1)
                base[sd.key] = " ".join([scheme, f"[{name} tutor]", *rest])
    for sd in setups:
        sd.label = base[sd.key]
        groups.setdefault((base[sd.key], sd.reward), []).append(sd)
    for group in groups.values():
        if len(group) < 2:
            continue
        flat = {sd.key: dotted(sd.meta["identity"]) for sd in group}
        keys = sorted({k for f in flat.values() for k in f})
        differ = [k for k in keys if k != "store_version"
                  and len({json.dumps(f.get(k), sort_keys=True) for f in flat.values()}) > 1]
        own = [k for k in differ if k.split(".")[0] == "tutor" and k.split(".", 1)[-1] in _TUTOR_OWN]
        names = _tutor_names(group) if own else None
        if names is not None:  # the tutors by their option names (tutor=cartpole_lqr), not by their gains
            differ = [k for k in differ if k not in own] + ["tutor"]
            for sd in group:
                flat[sd.key]["tutor"] = names[sd.key]
        plants = {sd.key: sd.meta.get("plant", "pendulum") for sd in group}
        if len(set(plants.values())) > 1:  # set-ups of two plants: the plant's name, not its every parameter
            differ = ["plant"] + [k for k in differ if not k.startswith("plant.") and not _by_plant(k, flat, plants)]
            for sd in group:
                flat[sd.key]["plant"] = plants[sd.key]
        # each set-up says where it departs from the group's most common value (a study's reference set-up)
        common = {}
        for k in differ:
            values = [json.dumps(value_at(f, k), sort_keys=True) for f in flat.values()]
            counts = sorted((values.count(v) for v in set(values)), reverse=True)
            top = max(dict.fromkeys(values), key=values.count)
            # a common value only where one value clearly is (ties: every set-up says its own)
            common[k] = top if counts[0] > 1 and counts[0] > counts[1] else None
        labels = {}
        for sd in group:
            f = flat[sd.key]
            labels[sd.key] = ", ".join(_show(k, value_at(f, k), paper_grid) for k in differ
                                       if json.dumps(value_at(f, k), sort_keys=True) != common[k]
                                       and value_at(f, k) is not None) or "common settings"
        for sd in group:
            if list(labels.values()).count(labels[sd.key]) > 1:
                labels[sd.key] += ", " + sd.key.rsplit("-", 1)[-1]
            sd.label = f"{base[sd.key]} ({labels[sd.key]})"
