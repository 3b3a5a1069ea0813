"""From a composed Hydra config to validated set-ups. Plain Python: no Hydra app needed to call it.

A job is one set-up, or a grid of them (``grid:`` in an experiment preset). Each grid cell is composed
with Hydra's compose API from the job's own command-line overrides plus the cell's choices, so that
every override reaches every set-up it applies to, exactly as it would reach a single set-up.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import re
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np
from omegaconf import DictConfig, OmegaConf

from . import CONF_DIR, hydra_compat, spec
from .agents import REWARDS, Reward, Setup
from .dqn import DQN, check_installed
from .errors import ConfigError, check, number
from .evaluation import check_perturbation
from .grid import Grid
from .plants import PLANTS
from .tutor import METHODS, gain

GRID_KEYS = ("agent", "learner", "reward", "tutor", "omega", "set")  # set: further overrides of that cell
# config groups: overrides that pick a file
GROUPS = ("agent", "learner", "reward", "env", "tutor", "metrics", "experiment")

# every key a set-up's config may hold, as declared (spec.py); anything else is a typo (+learning.gama=0.5), refused
TOP_LEVEL = spec.top_level()
SECTIONS = {name: (spec.section_keys(name), spec.required(name))
            for name in ("agent", "learner", "learning", "metrics", "robustness", "discretization", "tutor", "env",
                         "reward", "sequential", "search")}


@dataclass(frozen=True)
class Options:
    sessions: int
    seed: int
    robustness_setups: int
    robustness_seed: int
    perturbation: float
    jobs: int | None = None  # workers for the sessions of a job; None: decided by the runner
    sequential: object = None  # sessions=auto: its sequential.Design (sessions is then its maximum)
    compared: tuple = ()  # sessions=auto: the metrics compared
    search: object = None  # search.trials > 0: its search.Search

    @property
    def adaptive(self) -> bool:
        """A search or sessions=auto: what the job computes is known only as its trials are told and its looks
        decided, so nothing can queue its sessions ahead (the preflight, the cores launcher)."""
        return self.search is not None or self.sequential is not None

    @property
    def robustness(self) -> dict:
        return {"setups": self.robustness_setups, "seed": self.robustness_seed, "perturbation": self.perturbation}


def _section(c: dict, name: str) -> dict:
    allowed, required = SECTIONS[name]
    value = c.get(name)
    check(isinstance(value, dict), name, value,
          f"a mapping with keys among {sorted(allowed)} (set its keys, e.g. {name}.{sorted(allowed)[0]}=...)")
    extra = sorted(set(value) - allowed)
    check(not extra, f"{name}.{extra[0]}" if extra else name, value.get(extra[0]) if extra else None,
          f"one of the keys {sorted(allowed)} (is it a typo?)")
    missing = sorted(required - set(value))
    check(not missing, f"{name}.{missing[0]}" if missing else name, None, "a value (the key is required)")
    return value


def check_keys(c: dict) -> None:
    """Refuse unknown or missing keys anywhere in a set-up's config, naming the first one."""
    extra = sorted(set(c) - TOP_LEVEL)
    check(not extra, extra[0] if extra else "", c.get(extra[0]) if extra else None,
          f"a known key: {sorted(TOP_LEVEL)} (is it a typo?)")
    for name in sorted(spec.required()):  # missing from a config made by hand: one line, not a KeyError
        check(name in c, name, None, "a value (the key is required)")
    for name in SECTIONS:
        if name == "discretization" and c.get(name) is None:
            continue  # null: the paper's grid
        _section(c, name)
    for name in ("results_dir",):
        value = c.get(name)
        check(isinstance(value, str) and value.strip() != "", name, value, "a folder path (not empty)")
    for name in spec.flags():
        check(isinstance(c.get(name), bool), name, c.get(name), "true or false")


def _plant(env: dict):
    name = env.get("name", "pendulum")
    check(isinstance(name, str) and name in PLANTS, "env.name", name, f"one of {list(PLANTS)} (a plant is chosen "
          "with env=<plant>)")
    cls = PLANTS[name]
    fields = {f.name for f in dataclasses.fields(cls)}
    extra = sorted(set(env) - fields - {"name"})
    if extra:  # env.name=cartpole beside the pendulum's keys: the plant is chosen by the group, with its own keys
        owner = next((p for p in PLANTS if p != name and not set(env) - {"name"}
                      - {f.name for f in dataclasses.fields(PLANTS[p])}), None)
        check(owner is None, "env.name", name, f"{owner}, the plant whose keys env has: a plant is chosen with "
              f"env={name}, which brings its own keys")
    check(not extra, f"env.{extra[0]}" if extra else "env", env.get(extra[0]) if extra else None,
          f"a key of the {name}: {sorted(fields)}")
    return cls(**{k: v for k, v in env.items() if k != "name"})


def _grid(plant, d: dict | None) -> Grid:
    d = d or {}
    names = (*plant.grid_names, "actions")
    extra = sorted(k for k, v in d.items() if k not in names and v is not None)
    check(not extra, f"discretization.{extra[0]}" if extra else "discretization", d.get(extra[0]) if extra else None,
          f"null or a list for a key of the {plant.name}'s grid: {list(names)}")
    arrays = {}
    for name in names:
        values = d.get(name)
        if values is not None:
            check(isinstance(values, list) and all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                                   for v in values),
                  f"discretization.{name}", values, "null (the plant's default) or a list of numbers")
            arrays[name] = np.array(values, dtype=float)
    if "actions" in arrays and arrays["actions"].size and np.all(np.isfinite(arrays["actions"])):
        bound = plant.action_bound
        # the plant clips a larger action: it would act as the bound under another store key, or as a duplicate
        check(bool(np.all(np.abs(arrays["actions"]) <= bound)), "discretization.actions", d["actions"],
              f"actions within the {plant.name}'s bound [{-bound:g}, {bound:g}] (the plant clips a larger one to "
              f"it; env.{plant.action_bound_key} sets the bound)")
    try:
        return Grid.of(plant, arrays)
    except ConfigError as err:
        name = err.parameter.replace("grid.", "discretization.")
        value = d.get(name.removeprefix("discretization."), err.value)  # as written (Grid holds floats)
        raise ConfigError(name, value, err.allowed) from None


def _signless_zeros(node):
    """-0.0 as 0.0 everywhere: a zero's sign means nothing in a configuration, and omega=-0.0 was a set-up of its own
    (another store key, the same numbers), q_init=-0.0 the same key with other bytes."""
    if isinstance(node, dict):
        return {k: _signless_zeros(v) for k, v in node.items()}
    if isinstance(node, list):
        return [_signless_zeros(v) for v in node]
    return 0.0 if isinstance(node, float) and node == 0.0 else node


_MISSING = object()


def _given(**values) -> dict:
    """The values a config has (not _MISSING)."""
    return {k: v for k, v in values.items() if v is not _MISSING}


def build_setup(c: dict) -> Setup:
    """A Setup from a plain config dict (the resolved Hydra config of one set-up)."""
    c = _signless_zeros(c)
    check_keys(c)
    agent, reward, env, tutor = c["agent"], c["reward"], c["env"], c["tutor"]
    plant = _plant(env)
    rw = Reward(**reward)
    method, energy, inner = _tutor_kind(tutor)
    if energy and method not in plant.tutors:  # the tutor's option, as a user picks it (tutor=energy)
        raise ConfigError("tutor.method", method, "", message=(
            f"tutor.method={method} is not allowed: the {method} tutor is the pendulum's; expected a linear "
            f"tutor -K x for the {plant.name} (tutor.method gain, poles or lqr: "
            f"{'tutor=cartpole_lqr or cartpole_pole_only' if plant.name == 'cartpole' else 'tutor=paper'})"))
    try:
        k = gain(plant, inner, k=tutor.get("k"), poles=tutor.get("poles"), q=tutor.get("q"), r=tutor.get("r"))
    except ConfigError as err:  # the shaped tutors' local gain comes from tutor.inner
        if not (energy and err.parameter == "tutor.method"):
            raise
        raise ConfigError("tutor.inner", inner, f"one of {list(METHODS)} (how the {method} tutor's -K x near the "
                                                 "top is obtained)") from None
    extra = {}
    if energy:
        model = tutor.get("model") or {}
        check(isinstance(model, dict) and set(model) <= {"m", "l", "g"}, "tutor.model", model,
              "a mapping with keys among ['g', 'l', 'm'] (null: the plant's value)")
        believed = tuple(getattr(plant, n) if model.get(n) is None else model[n] for n in ("m", "l", "g"))
        extra = {"tutor": method, "model": believed, **_given(switch_angle=tutor.get("switch_angle", _MISSING),
                                                              pump_gain=tutor.get("pump_gain", _MISSING))}
    learner = c["learner"]
    if learner["name"] == "dqn":
        check_installed()
        extra["dqn"] = DQN(**{k: (tuple(v) if isinstance(v, list) else v) for k, v in learner.items() if k != "name"})
    # a key a config made without conf/ lacks (one written before the settings added after the paper) keeps
    # agents.Setup's default, which is conf/'s (a ~key on the command line is refused: config.deletion)
    extra.update(_given(tutor_action=tutor.get("action", _MISSING), q_init=c["learning"].get("q_init", _MISSING),
                        state_threshold=agent.get("state_threshold", _MISSING)))
    return Setup(learner=learner["name"], **extra, agent=agent["name"], omega=number("omega", c["omega"]), reward=rw,
        plant=plant, grid=_grid(plant, c.get("discretization")), k=tuple(float(v) for v in k), eps_c=tutor["eps_c"],
        eps_rl=agent["eps_rl"], gamma=c["learning"]["gamma"], alpha_scale=c["learning"]["alpha_scale"],
        episodes=c["episodes"], steps=c["steps"], eta_fraction=c["metrics"]["eta_fraction"],
        n_minus=c["metrics"]["n_minus"])


# ---- grids of set-ups -------------------------------------------------------------------------------
_PARSED: dict[str, object] = {}  # override line -> Hydra's parse of it, per process


def _tutor_kind(tutor: dict) -> tuple[str, bool, str]:
    """A tutor config's method, whether it shapes the swing (energy, near_top), and how its -K x near the top is
    obtained (gain, poles or lqr: its own method, or ``inner`` for the two shaped ones)."""
    method = tutor.get("method", "gain")
    shaped = method in ("energy", "near_top")
    return method, shaped, tutor.get("inner", "gain") if shaped else method


def unread(c: dict, key: str) -> str | None:
    """Why the set-up of config c never reads ``key`` (a dotted key or a group), or None where it may: QL asks no
    tutor, omega is pCTQL's, the state threshold CTQL's, a tutor reads only its method's keys, a reward only its
    weights. Whether the key is in c or not: an override left out of a grid cell that does not read it is still
    not read there."""
    agent = (c.get("agent") or {}).get("name")
    part = key.split(".")
    if part[0] == "tutor":
        if agent == "ql":
            return "a scheme with a tutor (agent=ctql or agent=pctql): QL never asks the tutor"
        tutor = c.get("tutor") or {}
        method, shaped, inner = _tutor_kind(tutor)
        uses = spec.tutor_keys(method, inner)
        if len(part) > 1 and part[1] not in uses:
            name = f"{method} tutor with inner={inner}" if shaped else f"{method} tutor"
            return f"a key the {name} reads: {sorted(uses)} (another tutor reads this one: tutor=...)"
    if part[0] == "reward" and len(part) > 1 and part[1] != "name":
        reward = c.get("reward") or {}
        plant = PLANTS.get((c.get("env") or {}).get("name", "pendulum"))
        if reward.get("name") not in REWARDS or plant is None:
            return None  # build_setup refuses the config itself
        reads = spec.reward_reads(reward["name"], plant.gym_reward_weights)  # what the store keys
        if part[1] not in reads:
            return f"a key the {reward.get('name')} reward reads here: {sorted({'name', *reads})}"
    # the rest as spec.py declares it: a setting whose readers (``reads``) exclude this set-up, with what they are
    if part[0] == "discretization" and len(part) > 1 and part[1] != "actions":
        key = "discretization.<state>"
    s = spec.find(key)
    if s is not None and s.needs and not s.reads(_what_reads(c)):
        return s.needs
    return None


def _what_reads(c: dict) -> SimpleNamespace:
    """What the declarations' readers (spec.Setting.reads) ask of a set-up, from its config: its scheme and learner
    (the readers of the settings with a ``needs`` read nothing else; tests/test_spec.py holds that)."""
    return SimpleNamespace(agent=(c.get("agent") or {}).get("name"), learner=(c.get("learner") or {}).get("name"))


def unused_keys(c: dict) -> dict[str, str]:
    """The keys present in a set-up's config that its set-up never reads (``unread``), each with why."""
    present = ["omega", "tutor", *(f"{s}.{k}" for s in ("agent", "tutor", "reward") for k in c.get(s) or {})]
    return {k: why for k in present if (why := unread(c, k))}


def reaches(c: dict, override: str) -> str | None:
    """None where the override (``key=value``, a plus, a deletion or a group choice) can change the set-up of config
    c, else why not (what it needs). Hydra's own keys always reach."""
    key = key_of(override).split("@", 1)[0].replace("/", ".")
    if key.startswith("hydra"):
        return None
    part = key.split(".")
    return next((w for w in (unread(c, ".".join(part[:i])) for i in range(1, len(part) + 1)) if w), None)


def parse_overrides(overrides) -> list:
    """Hydra's parse of each override line (``OverridesParser.parse_overrides``). Its grammar takes ~0.35 ms a line
    and a multirun asks for the same lines in every job (preflight, queue, the job itself): each line is parsed
    once per process and every caller gets its own copy."""
    import copy

    from hydra.core.override_parser.overrides_parser import OverridesParser

    out = []
    for line in overrides:
        if line not in _PARSED:
            (_PARSED[line],) = OverridesParser.create().parse_overrides([line])
        out.append(copy.copy(_PARSED[line]))
    return out


def deletion(line: str) -> str | None:
    """Why ``~key`` of a setting or config group cannot be a set-up's override (what is expected instead), or None
    where it is not one (a key no section declares is Hydra's to refuse; hydra.* is Hydra's). Every setting a set-up
    reads has a value, its default its option's YAML: a deleted one would be read as that default, or refused where
    required, so that ``~learner.tau`` and ``~omega`` meant two things."""
    if not line.startswith("~"):
        return None
    key = key_of(line).split("@", 1)[0].replace("/", ".")
    part = key.split(".")
    if key in GROUPS:
        return f"{key}=<option> (a config group takes exactly one option)"
    declared = part[0] in TOP_LEVEL - {"hydra"} and (len(part) == 1 or part[0] not in SECTIONS
                                                      or part[1] in SECTIONS[part[0]][0])
    if not declared and len(part) == 2 and part[0] in SECTIONS:  # ~learning.nope: no such setting to delete
        keys = ", ".join(sorted(SECTIONS[part[0]][0]))
        return f"a setting of {part[0]} ({keys}) as {part[0]}.<key>=<value>: {key} is none of them"
    if not declared:
        return None
    return f"{key}=<value> (every setting has a value, its option's by default: --cfg job shows it)"


def key_of(override: str) -> str:
    return override.lstrip("+~").split("=", 1)[0].strip()


def is_group_override(override: str) -> bool:
    key = key_of(override)
    return key in GROUPS or key.startswith("hydra/") or (CONF_DIR / key).is_dir()


def frozen(cfg: DictConfig):
    """A config kept to be copied many times (a cache's): its pickle, which OmegaConf supports; the config itself
    where pickle cannot take a value that deepcopy can (a local class, a lambda, a lock in a Python-made config)."""
    import copy
    import pickle

    try:
        return pickle.dumps(cfg, protocol=pickle.HIGHEST_PROTOCOL)
    except (pickle.PicklingError, TypeError, AttributeError):
        return copy.deepcopy(cfg)


def thawed(kept) -> DictConfig:
    """A new copy of a frozen config: the same config as copy.deepcopy of it gives, 4-7x faster from a pickle (an
    OmegaConf deepcopy takes ~35 us a node here; tests/test_launcher.py compares the two node by node)."""
    import copy
    import pickle

    return pickle.loads(kept) if isinstance(kept, bytes) else copy.deepcopy(kept)


# composed configs of the group choices alone, per process: (search path, conf/ edited, name, group overrides) -> config
_SKELETONS: dict[tuple, object] = {}  # frozen configs


def cached_compose(config_name: str, overrides: list[str]) -> DictConfig:
    """Hydra's compose (Hydra initialised), as Hydra does it in two steps: the defaults list (the config groups'
    choices) is composed and merged, then the value overrides are applied in order to the merged config. The first
    step is the costly one (~0.15 s); here it is done once per distinct set of group overrides in a process and
    copied, and the second step is Hydra's own (``hydra_compat.apply_overrides``), so the config is the one
    compose gives. Anything but plain value overrides of keys that are not config groups (groups, hydra.*,
    packages, sweeps) is part of the first step's key, which keeps those cases exactly Hydra's; so is the newest
    modification time of conf/'s files, so that a long-lived process (a notebook) sees an edited YAML. Without the
    shortcut (another Hydra, or switched off): Hydra's compose of it all."""
    from hydra import compose
    from hydra.core.global_hydra import GlobalHydra

    loader = GlobalHydra.instance().hydra.config_loader
    apply = hydra_compat.apply_overrides()
    if apply is None:
        return compose(config_name=config_name, overrides=list(overrides))
    parsed = parse_overrides(overrides)
    plain = [_plain(o, loader) for o in parsed]
    if None in plain:
        return compose(config_name=config_name, overrides=list(overrides))
    # a value override of Hydra's own node (hydra.sweep.dir=...) leaves the app's config as it is, save the
    # search path: the preflight's jobs (which have them) and the app's (which do not) share their composition
    groups = tuple(o.input_line for o, p in zip(parsed, plain) if not p and not _hydra_value(o))
    key = (str(loader.get_search_path()), _conf_edited(), config_name, groups)
    if key not in _SKELETONS:
        _SKELETONS[key] = frozen(compose(config_name=config_name, overrides=list(groups)))
    cfg = thawed(_SKELETONS[key])
    apply([o for o, p in zip(parsed, plain) if p], cfg)
    return cfg


def _plain(o, loader) -> bool | None:
    """A value override that the config groups' composition does not depend on (see cached_compose); None: not
    known (no shortcut)."""
    key = o.key_or_group
    group = hydra_compat.is_group(loader, key)
    if group is None:
        return None
    return (o.package is None and not o.is_sweep_override() and not key.startswith("hydra")
            and not isinstance(o.value(), dict) and not is_group_override(o.input_line) and not group)


def _hydra_value(o) -> bool:
    key = o.key_or_group
    return key.startswith("hydra.") and not key.startswith("hydra.searchpath") and o.package is None


def _conf_edited() -> int:
    """The newest modification time of conf/'s YAML files (a YAML edited since); os.scandir, 3x Path.rglob's speed."""
    newest, folders = 0, [str(CONF_DIR)]
    while folders:
        try:
            with os.scandir(folders.pop()) as entries:
                for e in entries:
                    if e.is_dir(follow_symlinks=False):
                        folders.append(e.path)
                    elif e.name.endswith(".yaml"):
                        newest = max(newest, e.stat().st_mtime_ns)
        except OSError:  # a folder it cannot read, as rglob: Hydra says what it makes of its files
            continue
    return newest


def sweep_configs(loader, master: DictConfig, job_overrides) -> list[DictConfig]:
    """Hydra's ``load_sweep_config(master, overrides)`` for every job of a batch (~0.3 s each), composing once per
    distinct set of config-group choices: a job that differs from an earlier one only in the values of plain
    ``key=value`` overrides (``cell=0`` ... ``cell=12`` of a preset) is that job's config with its own values set
    as Hydra sets them (``hydra_compat.apply_overrides``), its own task overrides and its own override_dirname.
    tests/test_hydra_composition.py checks every job's config equals Hydra's own, for sweeps of values, of groups
    and of both. Without the shortcuts (another Hydra, or switched off): Hydra's load_sweep_config for each job."""
    from hydra.core.override_parser.types import OverrideType
    from omegaconf import open_dict

    apply, dirname_of = hydra_compat.apply_overrides(), hydra_compat.overrides_dirname()
    if apply is None or dirname_of is None:
        return [loader.load_sweep_config(master, list(overrides)) for overrides in job_overrides]
    dirname = master.hydra.job.config.override_dirname
    first: dict[tuple, object] = {}  # frozen: (everything but the values of plain key=value overrides) -> config
    out = []
    for overrides in job_overrides:
        parsed = parse_overrides(overrides)
        plain = [_plain(o, loader) for o in parsed]
        if None in plain:
            out.append(loader.load_sweep_config(master, list(overrides)))
            continue
        values = [o.type == OverrideType.CHANGE and p for o, p in zip(parsed, plain)]
        shape = tuple(o.key_or_group if v else o.input_line for o, v in zip(parsed, values))
        if shape not in first:
            out.append(loader.load_sweep_config(master, list(overrides)))
            first[shape] = frozen(out[-1])
            continue
        cfg = thawed(first[shape])
        apply([o for o, v in zip(parsed, values) if v], cfg)
        task = [o for o in parsed if not o.is_hydra_override()]
        with open_dict(cfg.hydra):
            cfg.hydra.overrides.task = [o.input_line for o in task]
            cfg.hydra.job.override_dirname = dirname_of(
                overrides=task, kv_sep=dirname.kv_sep, item_sep=dirname.item_sep, exclude_keys=dirname.exclude_keys)
        OmegaConf.copy_cache(from_config=master, to_config=cfg)
        out.append(cfg)
    return out


@contextlib.contextmanager
def composer(config_name: str = "config"):
    """Hydra's compose (cached_compose), inside the running app (which initialised Hydra) or on its own."""
    from hydra import initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    def _compose(overrides):
        return cached_compose(config_name, list(overrides))

    if GlobalHydra.instance().is_initialized():
        yield _compose
    else:
        with initialize_config_dir(config_dir=str(CONF_DIR), **hydra_compat.version_base(), job_name="ctrl_exp"):
            yield _compose


NOT_IN_STRUCT = re.compile(r"Could not override '([^']+)'")


def cell_overrides(entry: dict) -> list[str]:
    out = []
    for k in GRID_KEYS:
        if k in entry and k != "set":
            v = entry[k]
            out.append(f"{k}={v!r}" if isinstance(v, str) and k == "omega" else f"{k}={v}")
    return out + list(entry.get("set") or [])


def _grid_keys(entry: dict) -> set[str]:
    return {k for k in entry if k != "set"} | {key_of(o) for o in entry.get("set") or []}


def _cell(compose, user: list[str], grid: list, i: int, applied: dict[str, int]) -> dict:
    """grid[i]'s config; an override of its own ``set`` that its set-up does not read (learner.tau on a QL cell) or
    whose key its config does not have is refused in one line naming grid[i].set, never dropped without a word."""
    from hydra.errors import ConfigCompositionException

    own = list(grid[i].get("set") or [])

    def refused(line: str, why: str | None) -> ConfigError:
        expected = f"grid[{i}]'s set-up does not read it; expected {why}" if why else \
            f"expected a key that grid[{i}]'s config has (a key it lacks is added with a plus: +{line.lstrip('+')})"
        return ConfigError(f"grid[{i}].set", line, "", message=f"{line} in grid[{i}].set is not allowed: {expected}")

    try:
        c = _compose_cell(compose, user, cell_overrides(grid[i]), applied)
    except ConfigCompositionException as err:
        m = NOT_IN_STRUCT.search(str(err))
        line = next((o for o in own if m and key_of(o) == m.group(1)), None)
        if line is None:
            raise
        rest = {**grid[i], "set": [o for o in own if o != line]}
        try:  # the cell without it: does its set-up read the key at all?
            why = reaches(_compose_cell(compose, user, cell_overrides(rest), {}), line)
        except (ConfigCompositionException, ConfigError):
            why = None
        raise refused(line, why) from None
    for line in own:
        if (instead := deletion(line)) is not None:
            raise ConfigError(f"grid[{i}].set", line, "", message=f"{line} in grid[{i}].set is not allowed: "
                              f"expected {instead}")
        why = reaches(c, line)
        if why:
            raise refused(line, why)
    return c


def _compose_cell(compose, user: list[str], cell: list[str], applied: dict[str, int]) -> dict:
    """One grid cell: the user's overrides, then the cell's choices. A value override whose key the
    cell's config does not have (reward.prize on a gym-reward cell), or that its set-up does not read (a tutor on a
    QL cell, reward.velocity_weight on the cart-pole's gym reward: ``reaches``), does not apply to that cell."""
    from hydra.errors import ConfigCompositionException

    active = list(user)
    while True:
        try:
            cfg = compose(active + cell)
        except ConfigCompositionException as err:
            m = NOT_IN_STRUCT.search(str(err))
            dropped = [o for o in active if m and not o.startswith("+") and key_of(o) == m.group(1)]
            if not dropped:
                raise
            active = [o for o in active if o not in dropped]
            continue
        c = OmegaConf.to_container(cfg, resolve=True)
        c.pop("hydra", None)
        unread = [o for o in active if reaches(c, o) is not None]
        if not unread:
            break
        active = [o for o in active if o not in unread]
    for o in active:
        applied[o] = applied.get(o, 0) + 1
    return c


def interpolates(cfg: DictConfig, *starts: str) -> bool:
    """Whether a value outside Hydra's node holds an interpolation beginning with one of ``starts`` (``${hydra``:
    Hydra's node or resolver, which differ between the preflight, the launcher and the job; ``${now:``: the time)."""
    import json

    text = json.dumps(_outside_hydra(cfg, resolve=False), default=str)
    return any(start in text for start in starts)


def without_hydra(cfg: DictConfig) -> dict:
    """``OmegaConf.to_container(cfg, resolve=True)`` without Hydra's node, as to_container makes each top-level
    entry (a missing value stays "???"). The launching process holds each job's config with its hydra node, which
    to_container cannot resolve there and masked_copy copies whole (10 ms a job, against 1.5 ms). Not for a config
    that ``interpolates`` Hydra's node (it resolves here, not in the masked copy or the job)."""
    return _outside_hydra(cfg, resolve=True)


def _outside_hydra(cfg: DictConfig, resolve: bool) -> dict:
    """Each top-level entry but ``hydra`` as to_container makes it, interpolations resolved or left as written.
    omegaconf 2.3 internals (pinned below 2.4 by hydra-core 1.3)."""
    out = {}
    for k in cfg:
        if k != "hydra":
            node = cfg._get_node(k)
            if resolve and node._is_interpolation():
                node = node._dereference_node()
            out[k] = OmegaConf.to_container(node, resolve=resolve) if OmegaConf.is_config(node) else node._value()
    return out


# a job's set-up configs, per process: the preflight, the launcher's queue and the job itself ask for them
_SETUP_CONFIGS: dict[tuple, list[dict]] = {}


def setup_configs(cfg: DictConfig | dict, overrides: list[str] | None = None,
                  config_name: str = "config") -> list[dict]:
    """The resolved per-set-up config dicts of a job: the config itself, or its grid (or one grid cell).

    overrides: the job's command-line overrides (Hydra's ``overrides.task``); needed for a grid, whose
    cells are composed anew from them."""
    import copy
    import json

    from hydra.core.global_hydra import GlobalHydra

    c = OmegaConf.to_container(cfg, resolve=True) if isinstance(cfg, DictConfig) else dict(cfg)
    c.pop("hydra", None)
    if c.get("grid") is None:
        return _setup_configs(c, overrides, config_name)
    # as parsed (the sweeper writes progress=False where the command line had progress=false), without Hydra's
    # own values, which do not change the cells (see cached_compose)
    task = [(o.type.name, o.key_or_group, o.package, repr(o.value()))
            for o in parse_overrides(overrides or ()) if not _hydra_value(o)]
    hydra = GlobalHydra.instance()
    where = str(hydra.hydra.config_loader.get_search_path()) if hydra.is_initialized() else None
    keys = [t[1] for t in task]
    if len(set(keys)) == len(keys) and not any(a.startswith(b + ".") for a in keys for b in keys):
        task = sorted(task)  # no override can undo another: their order changes nothing (the preflight's differs)
    key = (json.dumps(c, sort_keys=True, default=repr), tuple(task), config_name, where, _conf_edited())
    if key not in _SETUP_CONFIGS:
        _SETUP_CONFIGS[key] = _setup_configs(c, overrides, config_name)
    return copy.deepcopy(_SETUP_CONFIGS[key])


def _setup_configs(c: dict, overrides: list[str] | None, config_name: str) -> list[dict]:
    grid, cell = c.get("grid"), c.get("cell")
    if grid is None:
        check(cell is None, "cell", cell, "null when no grid is given")
        return [c]
    check(isinstance(grid, list) and len(grid) > 0, "grid", grid, "a non-empty list of {agent, reward, omega}")
    for i, entry in enumerate(grid):
        check(isinstance(entry, dict) and bool(entry) and set(entry) <= set(GRID_KEYS), f"grid[{i}]", entry,
              f"a mapping with keys among {list(GRID_KEYS)}")
        check(isinstance(entry.get("set") or [], list) and all(isinstance(o, str) and "=" in o
                                                              for o in entry.get("set") or []),
              f"grid[{i}].set", entry.get("set"), "a list of overrides key=value")
    if cell is not None:
        check(isinstance(cell, int) and not isinstance(cell, bool) and 0 <= cell < len(grid), "cell", cell,
              f"an index into the grid, 0 ... {len(grid) - 1}")
    if overrides is None:
        raise TypeError("setup_configs needs the job's overrides to compose the cells of a grid")
    user = [o for o in overrides if key_of(o) not in ("cell", "grid")]
    set_by_grid = {k for entry in grid for k in _grid_keys(entry)}
    for o in user:
        if key_of(o) in set_by_grid:
            raise ConfigError(key_of(o), o.split("=", 1)[-1], "", message=(
                f"{o} is not allowed: expected no value here: the grid sets {key_of(o)} per set-up "
                f"({', '.join(sorted(set_by_grid))}); drop experiment= or this override"))
    chosen = range(len(grid)) if cell is None else [cell]
    applied: dict[str, int] = {}
    with composer(config_name) as compose:
        configs = [_cell(compose, user, grid, i, applied) for i in chosen]
    if cell is None:
        for o in user:
            if not applied.get(o, 0):
                raise ConfigError(key_of(o), o.split("=", 1)[-1], "", message=(
                    f"{o} is not allowed: expected a key that at least one set-up of the grid has and reads"))
    for c_ in configs:
        c_["grid"], c_["cell"] = None, None
    return configs


def options(c: dict) -> Options:
    check_keys(c)
    rob = c["robustness"]
    perturbation = check_perturbation(rob["perturbation"])
    jobs = c.get("jobs")
    check(jobs is None or jobs == -1 or (isinstance(jobs, int) and not isinstance(jobs, bool) and jobs >= 1),
          "jobs", jobs, "null, -1 or an integer >= 1")
    design, compared = sequential_design(c) if c["sessions"] == "auto" else (None, ())
    sessions = design.maximum if design else spec.checked("sessions", c["sessions"])
    from .search import settings as search_settings

    searched = search_settings(c)
    check(not (searched and design), "sessions", "auto", "an integer with search.trials > 0 (a search compares its "
          "trials, not each with a baseline)")
    return Options(sessions=sessions, sequential=design, compared=compared, search=searched,
                   seed=spec.checked("seed", c["seed"]),
                   robustness_setups=spec.checked("robustness.setups", rob["setups"]),
                   robustness_seed=spec.checked("robustness.seed", rob["seed"]), perturbation=perturbation,
                   jobs=jobs)


SEQUENTIAL_METRICS = ("E_t", "J_avg", "J_avg_t")


def sequential_design(c: dict):
    """sessions=auto's design from the sequential section, checked (one line per mistake)."""
    from .sequential import Design

    q = _section(c, "sequential")
    batch = spec.checked("sequential.batch", q.get("batch"))
    maximum = spec.checked("sequential.maximum", q.get("maximum"))
    check(maximum >= batch, "sequential.maximum", maximum, f"an integer >= sequential.batch = {batch} (at least one "
          "batch)")
    check(maximum // batch <= 20, "sequential.batch", batch, f"at least sequential.maximum / 20 = {maximum / 20:g} "
          "(at most 20 looks)")
    for name in ("alpha", "beta", "effect"):
        spec.checked(f"sequential.{name}", q.get(name))
    chosen = q.get("metrics")
    check(isinstance(chosen, list) and chosen and all(m in SEQUENTIAL_METRICS for m in chosen), "sequential.metrics",
          chosen, f"a non-empty list of {list(SEQUENTIAL_METRICS)}")
    check(c.get("baseline", True) is True, "baseline", c.get("baseline"), "true with sessions=auto (each tutored "
          "set-up is compared with its baseline, computed beside it)")
    return Design(batch=batch, maximum=maximum, alpha=float(q["alpha"]), beta=float(q["beta"]),
                  effect=float(q["effect"])), tuple(chosen)
