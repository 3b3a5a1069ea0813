"""The declared settings (ctrl_exp/spec.py) hold the engine to them: every key of a config is declared, every
declared range is the engine's, and every setting's identity decision is what the store does."""

import dataclasses
import math

import pytest
from hydra import initialize_config_dir
from omegaconf import OmegaConf

from ctrl_exp import identity, spec
from ctrl_exp.agents import Reward
from ctrl_exp.config import CONF_DIR, SECTIONS, build_setup, cached_compose, options
from ctrl_exp.errors import ConfigError
from ctrl_exp.preflight import check_sizes

from .helpers import ROOT

SETTINGS = spec.settings()


def _config(*overrides) -> dict:
    """The composed config. cached_compose is Hydra's compose (tests/test_hydra_composition.py holds it to it) at a
    fiftieth of its cost: these tests compose a few hundred configs."""
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        c = OmegaConf.to_container(cached_compose("config", list(overrides)), resolve=True)
    c.pop("hydra", None)
    return c


def _identity(c: dict) -> dict:
    o = options(c)
    check_sizes(c, 1)
    return identity.of(build_setup(c), o.seed, o.robustness)


def _leaves(d: dict, prefix="") -> set[str]:
    out = set()
    for k, v in d.items():
        if isinstance(v, dict) and k not in ("model",):
            out |= _leaves(v, f"{prefix}{k}.")
        else:
            out.add(f"{prefix}{k}")
    return out


def test_the_configuration_reference_is_generated_from_the_spec():
    assert (ROOT / "docs" / "configuration.md").read_text() == spec.reference() + "\n", \
        "stale: python -m ctrl_exp.spec > docs/configuration.md"


def test_every_key_of_every_config_option_is_declared():
    """A key added to a YAML file, or a field to a plant or the reward, without a declaration fails here: it would
    have no identity decision."""
    declared = {s.key for s in SETTINGS} | {"env.name"}
    options_ = [f"{g}={p.stem}" for g in ("agent", "learner", "reward", "tutor", "env", "metrics")
                for p in sorted((CONF_DIR / g).glob("*.yaml"))]
    for o in ["", *options_]:
        c = _config(*([o] if o else []))
        keys = {k for k in _leaves(c) if not k.startswith("discretization.")}
        assert keys <= declared, (o, sorted(keys - declared))
    assert {f"reward.{f.name}" for f in dataclasses.fields(Reward)} <= declared
    for section, (allowed, _) in SECTIONS.items():  # what a config section may hold is what is declared
        assert allowed == spec.section_keys(section), section


def test_every_setting_has_an_identity_decision():
    for s in SETTINGS:
        assert s.identity in (spec.KEY, spec.RUN) or s.identity.startswith("via "), s.key
        assert s.doc and s.type, s.key


def test_the_identity_is_built_from_the_declarations_alone():
    """A setting that changes the numbers says where it sits in the store identity, and a run setting has no place
    there; every entry of a set-up's identity comes from one declaration (the store version aside)."""
    for s in SETTINGS:
        assert (s.at is not None) == (s.identity != spec.RUN) or s.identity.startswith("via "), s.key
        assert s.at is None or s.identity != spec.RUN, s.key
    places = {s.at for s in SETTINGS if s.at}
    for overrides in ([], ["agent=ctql", "agent.state_threshold=0.5", "tutor.action=continuous"],
                      ["tutor=energy"], ["learner=dqn"], ["env=cartpole", "tutor=cartpole_lqr", "reward=gym"]):
        ident = _identity(_config(*overrides))
        for leaf in _leaves(ident) - {"store_version"}:
            assert any(leaf == p or leaf.startswith(p + ".") for p in places), (overrides, leaf)


# another valid value of each setting that a test can set alone (the others by their kind)
OTHER = {"tutor.k": "[6.0,2.0]", "tutor.poles": "[0.97,0.7]", "tutor.q": "[[2.0,0.0],[0.0,1.0]]",
         "tutor.model": "{l: 1.2}", "tutor.method": "energy", "tutor.inner": ("poles", "+tutor.poles=[0.975,0.75]"),
         "discretization.actions": "[-2.0,0.0,2.0]", "agent.name": "ctql", "reward.name": "gym",
         "learner.name": "sarsa", "tutor.action": "continuous", "env.integrator": "euler",
         "tutor.pump_gain": "2.0", "results_dir": "elsewhere", "jobs": "1", "omega": "0.02", "steps": "500",
         "metrics.n_minus": "301", "robustness.setups": "7", "seed": "1",
         "robustness.seed": "3", "episodes": "7", "sessions": "3", "cell": None, "grid": None,
         "discretization.<state>": None, "learner.hidden": "[32,32]",
         "sequential.metrics": "[J_avg]", "search.space": ("{omega: 'interval(0.01, 0.1)'}", "search.trials=2"),
         "search.objectives": "[E_t,goal_share]", "search.sampler": "random",
         "search.sampler_options": "{n_startup_trials: 3}",
         "search.trials": ("2", "+search.space.omega='interval(0.01, 0.1)'")}


def _other(s: spec.Setting, default):
    if s.key in OTHER:
        return OTHER[s.key]
    if s.type == "bool":
        return str(not default).lower()
    if s.type in ("float", "int"):
        value = float(default) * 0.9 if default else 0.5
        if s.hi is not None and value >= s.hi:
            value = (s.lo + s.hi) / 2 if s.lo is not None else s.hi / 2
        return str(int(value) if s.type == "int" else value)
    raise AssertionError(f"no other value for {s.key}")


@pytest.mark.parametrize("s", SETTINGS, ids=lambda s: f"{s.key}@{','.join(s.where)}")
def test_an_identity_decision_is_what_the_store_does(s):
    """A setting that changes the numbers changes the identity of a set-up that reads it; a run setting never."""
    where = list(s.where) + (["agent=ctql"] if s.read_by == "CTQL" else [])
    c = _config(*where)
    node = c
    for part in s.key.split(".")[:-1]:
        node = node.get(part, {})
    default = node.get(s.name) if isinstance(node, dict) else None
    if s.key == "env.name":  # the plant is chosen with its config group, which brings the plant's own keys
        assert _identity(_config(*where, "env=cartpole")) != _identity(c) and s.changes_numbers
        return
    other = _other(s, default)
    if other is None:
        pytest.skip(f"{s.key}: a preset's structure or a plant's grid name (tested by the presets and the grids)")
    prefix = "++" if s.key in ("tutor.model", "search.space", "search.sampler_options") else ""
    other, *more = (other,) if isinstance(other, str) else other
    changed = _config(*where, f"{prefix}{s.key}={other}", *more)
    assert (_identity(changed) != _identity(c)) == s.changes_numbers, (s.key, other)


def _just_outside(s: spec.Setting):
    """Values just beyond each declared bound (the bound itself where it is open)."""
    out = []
    for bound, is_open, sign in ((s.lo, s.lo_open, -1), (s.hi, s.hi_open, 1)):
        if bound is None:
            continue
        if is_open:
            out.append(bound)
        elif s.type == "int":
            out.append(int(bound) + sign)
        else:
            out.append(bound + sign * max(abs(bound) * 1e-9, 1e-12))
    return out


BOUNDED = [s for s in SETTINGS if s.type in ("float", "int") and (s.lo is not None or s.hi is not None)
           and s.key not in ("omega", "memory_fraction", "learner.buffer", "learner.batch", "sequential.batch",
                             "sequential.maximum", "search.trials")]
# omega's bound is 1 - eps_c; memory_fraction: test_resources; the buffer holds at least a batch: test_dqn; the
# maximum at least a batch: test_sequential; a search needs a space: test_search


@pytest.mark.parametrize("s", BOUNDED, ids=lambda s: s.key)
def test_a_declared_range_is_the_engines(s):
    """Just outside a declared bound: refused, naming the key; the bounds themselves (where closed): accepted."""
    where = list(s.where) + (["env.theta0=0.0"] if s.key == "env.theta_threshold" else [])
    extra = ["steps=400", "metrics.n_minus=300"] if s.key != "steps" else ["metrics.n_minus=0"]
    if s.key == "metrics.n_minus":
        extra = []
    for value in _just_outside(s):
        text = repr(value) if isinstance(value, float) else str(value)
        with pytest.raises(ConfigError) as err:
            _identity(_config(*where, *extra, f"{s.key}={text}"))
        assert err.value.parameter == s.key, (s.key, value, str(err.value))
    for bound, is_open in ((s.lo, s.lo_open), (s.hi, s.hi_open)):
        if bound is not None and not is_open and not (s.key == "steps" and bound == 1):
            if s.key in ("episodes", "steps") and bound > 1000:
                continue  # accepted by the checks, but a session of that size is not run here
            value = int(bound) if s.type == "int" else float(bound)
            _identity(_config(*where, *extra, f"{s.key}={value!r}"))


def test_every_plant_field_is_declared_with_its_range():
    from ctrl_exp.plants import PLANTS

    for name, cls in PLANTS.items():
        declared = {s.key: s for s in SETTINGS if s.where == (f"env={name}",)}
        for f in dataclasses.fields(cls):
            s = declared[f"env.{f.name}"]
            assert s.read_by == f"the {name}" and s.unit is not None
            assert s.type == ("str" if f.name == "integrator" else "float")
            assert math.isfinite(s.lo) if s.lo is not None else True


@pytest.mark.parametrize("path", sorted(p.relative_to(CONF_DIR).with_suffix("").as_posix()
                                        for p in CONF_DIR.rglob("*.yaml")))
def test_the_engine_reads_each_config_file_as_hydra_does(path):
    """The engine's defaults are read from conf/ with PyYAML: the same values as OmegaConf's reading (where
    PyYAML alone would read 1e-3 as a string, this fails)."""
    assert spec.conf_file(path) == OmegaConf.to_container(OmegaConf.load(CONF_DIR / f"{path}.yaml"))


@pytest.mark.parametrize("s", [s for s in SETTINGS if "<" not in s.key and s.section != "env"],
                         ids=lambda s: f"{s.key}@{','.join(s.where)}")
def test_a_default_read_from_conf_is_the_composed_one(s):
    """conf_default finds a setting's default where a run composes it (its group's option file, or config.yaml)."""
    node = _config(*s.where)
    for part in s.key.split("."):
        node = node[part]
    assert spec.conf_default(s.key, s.where) == node


@pytest.mark.parametrize("plant", ["pendulum", "cartpole"])
def test_the_engines_default_set_up_is_what_a_run_without_overrides_gets(plant):
    """Setup(), Reward(), DQN() and the plants take their defaults from conf/: the set-up of a run without
    overrides, field for field (the store identity and every field the kernel gets)."""
    from ctrl_exp.agents import Setup
    from ctrl_exp.dqn import DQN
    from ctrl_exp.plants import PLANTS

    c = _config(f"env={plant}")
    composed = build_setup(c)
    assert PLANTS[plant]() == composed.plant
    if plant == "pendulum":
        default = Setup()
        for f in dataclasses.fields(Setup):
            mine, theirs = getattr(default, f.name), getattr(composed, f.name)
            assert (mine.named() == theirs.named()) if f.name == "grid" else mine == theirs, f.name
        dqn = build_setup(_config("learner=dqn"))
        assert DQN() == dqn.dqn and Setup(learner="dqn").dqn == dqn.dqn
        assert Reward("gym") == build_setup(_config("reward=gym")).reward


def test_every_kernel_parameter_is_one_declared_setting_or_derived_once():
    """The tabular kernel's parameters: those that are settings as themselves come from spec.py's declarations
    (Setting.kernel), the rest from agents.derived_parameters; none from both, none missing."""
    from ctrl_exp import kernel
    from ctrl_exp.agents import Setup, derived_parameters

    declared = [s.kernel for s in SETTINGS if s.kernel]
    derived = derived_parameters(Setup())
    assert len(declared) == len(set(declared)) and not set(declared) & set(derived)
    assert set(declared) | set(derived) == set(kernel.FLOATS) | set(kernel.INTS)


@pytest.mark.parametrize("s", [s for s in SETTINGS if s.kernel], ids=lambda s: s.key)
def test_a_setting_reaches_its_kernel_parameter(s):
    """Another value of a setting that is a kernel parameter is another packed entry, equal to the setting's
    value (or its code)."""
    from ctrl_exp import kernel
    from ctrl_exp.agents import kernel_parameters

    where = list(s.where) + (["agent=ctql"] if s.read_by == "CTQL" else [])
    where += ["tutor=energy"] if s.key == "tutor.method" else []
    c = _config(*where)
    node = c
    for part in s.key.split(".")[:-1]:
        node = node[part]
    other = {"agent.name": "ql", "learner.name": "sarsa", "reward.name": "gym", "tutor.method": "near_top",
             "tutor.action": "continuous", "tutor.pump_gain": "2.5"}.get(s.key) or _other(s, node[s.name])
    changed = build_setup(_config(*where, f"{s.key}={other}"))
    arrays = [kernel_parameters(build_setup(c)), kernel_parameters(changed)]
    at = ("fp", kernel.FLOATS.index(s.kernel)) if s.kernel in kernel.FLOATS else ("ip", kernel.INTS.index(s.kernel))
    before, after = (a[0 if at[0] == "fp" else 1][at[1]] for a in arrays)
    assert before != after and after == s.kernel_value(changed), (s.key, other, before, after)


@pytest.mark.parametrize("key,where,value,expected", [
    ("learning.gamma", (), 0, "a number in (0, 1]"),
    ("learning.gamma", (), 1.5, "a number in (0, 1]"),
    ("sessions", (), 0, "an integer in [1, 10000]"),
    ("episodes", (), 10_000_001, "an integer in [1, 10000000]"),  # as typed, not 1e+07
    ("sessions", (), 2.5, "an integer in [1, 10000]"),  # a float is not an integer
    ("sessions", (), True, "an integer in [1, 10000]"),  # nor is a bool
    ("learner.learning_starts", ("learner=dqn",), -1, "an integer >= 0"),
    ("tutor.eps_c", (), 1, "a number in [0, 1)"),
    ("tutor.switch_angle", ("tutor=energy",), 4, "a number in (0, pi]"),
    ("env.theta_threshold", ("env=cartpole",), 2, "a number in [0.001, pi/2]"),
    ("env.dt", ("env=pendulum",), 1e-5, "a number in [0.0001, 1]"),
    ("seed", (), -1, "an integer in [0, 2^63 - 1]"),
    ("robustness.seed", (), 2**32, "an integer in [0, 2^32 - 1]"),
    ("tutor.pump_gain", ("tutor=energy",), 0, "null or a number > 0"),
    ("sequential.alpha", (), 0.5, "a number in (0, 0.5)"),
    ("agent.state_threshold", ("agent=ctql",), "high", "a finite number"),
    ("agent.state_threshold", ("agent=ctql",), math.inf, "a finite number"),
    ("tutor.action", (), "far", "one of ['nearest', 'continuous']"),
    ("env.integrator", ("env=pendulum",), "rk4", "one of ['semi_implicit', 'euler']"),
    ("learner.double", ("learner=dqn",), 1, "true or false"),  # 1 == True, but another store key: refused
    ("learner.double", ("learner=dqn",), 0, "true or false"),
    ("learner.double", ("learner=dqn",), "yes", "true or false"),
    ("learner.double", ("learner=dqn",), None, "true or false"),
])
def test_a_refusal_names_the_key_the_value_and_the_declared_range(key, where, value, expected):
    """spec.checked against hand-written messages: the one line a user reads."""
    with pytest.raises(ConfigError) as err:
        spec.checked(key, value, where)
    assert (err.value.parameter, err.value.value, err.value.allowed) == (key, value, expected)
    assert str(err.value) == f"{key}={value!r} is not allowed: expected {expected}"


def test_a_value_inside_the_declared_range_comes_back_as_declared():
    assert spec.checked("learning.gamma", 1) == 1.0 and type(spec.checked("learning.gamma", 1)) is float
    assert spec.checked("sessions", 10000) == 10000 and type(spec.checked("sessions", 7)) is int
    assert spec.checked("tutor.pump_gain", None, ("tutor=energy",)) is None
    assert spec.checked("tutor.action", "continuous") == "continuous"
    assert spec.checked("learner.double", True, ("learner=dqn",)) is True
    assert spec.checked("learner.double", False, ("learner=dqn",)) is False
    assert spec.checked("env.theta0", -7.5, ("env=cartpole",)) == -7.5  # an initial state: any finite number
    assert spec.find("env.theta0", ("env=cartpole",)).read_by == "the cartpole"
    assert spec.find("env.theta0", ("env=pendulum",)).read_by == "the pendulum"


def test_a_default_is_read_from_its_file_when_an_instance_is_made_without_it():
    """spec.default: a field whose default is conf/'s, read (and converted) at the instance's making; a given
    value wins; the field keeps its metadata."""
    yaml_dqn = OmegaConf.to_container(OmegaConf.load(CONF_DIR / "learner" / "dqn.yaml"))
    made = dataclasses.make_dataclass("Made", [
        ("batch", int, spec.default("learner.batch", ("learner=dqn",))),
        ("hidden", tuple, spec.default("learner.hidden", ("learner=dqn",), convert=tuple)),
        ("m", float, spec.default("env.m", ("env=pendulum",), metadata={"doc": "mass"}))])
    x = made()
    assert (x.batch, x.hidden, x.m) == (yaml_dqn["batch"], tuple(yaml_dqn["hidden"]), 1.0)
    assert made(batch=3).batch == 3 and dataclasses.fields(made)[2].metadata == {"doc": "mass"}


def test_conf_default_reads_nested_keys_and_hands_out_copies():
    assert spec.conf_default("tutor.model.l", ("tutor=energy",)) is None  # a key below a section's key
    assert spec.conf_default("learning.q_init") == 0.0  # a section of config.yaml that is not a group
    q = spec.conf_default("tutor.q", ("tutor=lqr",))
    q[0][0] = 99.0  # a caller's change to a nested default reaches no other caller
    assert spec.conf_default("tutor.q", ("tutor=lqr",))[0][0] != 99.0


@pytest.mark.parametrize("s", [s for s in SETTINGS if s.type in ("int", "float") and (s.lo is not None
                                                                                     or s.hi is not None)],
                         ids=lambda s: f"{s.key}@{','.join(s.where)}")
def test_checked_refuses_just_outside_each_bound_and_accepts_the_closed_bounds(s):
    for value in _just_outside(s):
        with pytest.raises(ConfigError):
            spec.checked(s.key, int(value) if s.type == "int" else value, s.where)
    for bound, is_open in ((s.lo, s.lo_open), (s.hi, s.hi_open)):
        if bound is not None and not is_open:
            assert spec.checked(s.key, int(bound) if s.type == "int" else float(bound), s.where) == bound


def test_what_an_unread_override_needs_is_declared_and_its_readers_read_a_config():
    """config.unread refuses an override no set-up reads with the declaration's ``needs``: each such setting's
    readers are answered from a config's scheme and learner alone."""
    from itertools import product

    from ctrl_exp.config import _what_reads

    needs = [s for s in SETTINGS if s.needs]
    assert {s.key for s in needs} >= {"omega", "agent.state_threshold", "learning.alpha_scale", "learning.q_init",
                                      "discretization.<state>", "learner.batch"}
    for s, agent, learner in product(needs, ("ql", "ctql", "pctql"), ("q", "sarsa", "dqn")):
        assert s.reads is not None
        assert s.reads(_what_reads({"agent": {"name": agent}, "learner": {"name": learner}})) in (True, False)


@pytest.mark.parametrize("option", sorted(p.stem for p in (CONF_DIR / "tutor").glob("*.yaml")))
def test_each_tutor_option_holds_exactly_the_keys_its_tutor_reads(option):
    """The declarations' readers of the tutor keys (Setting.by_tutor) against the shipped options: each option's file
    writes what its tutor needs and nothing more, so its keys are the ones its set-up reads, and every other tutor
    key is refused (config.unread) with that list."""
    from ctrl_exp.config import _tutor_kind, unread

    c = _config("agent=ctql", f"tutor={option}")
    method, _, inner = _tutor_kind(c["tutor"])
    assert spec.tutor_keys(method, inner) == set(c["tutor"])
    tutor_keys = {s.name for s in SETTINGS if s.section == "tutor"}
    for key in sorted(tutor_keys - set(c["tutor"])):
        assert f"reads: {sorted(c['tutor'])}" in unread(c, f"tutor.{key}")
    assert all(unread(c, f"tutor.{key}") is None for key in c["tutor"])


@pytest.mark.parametrize("method, inner, reads", [
    ("gain", "gain", {"method", "eps_c", "action", "k"}),
    ("poles", "poles", {"method", "eps_c", "action", "poles"}),
    ("lqr", "lqr", {"method", "eps_c", "action", "q", "r"}),
    ("energy", "lqr", {"method", "eps_c", "action", "q", "r", "inner", "switch_angle", "pump_gain", "model"}),
    ("energy", "poles", {"method", "eps_c", "action", "poles", "inner", "switch_angle", "pump_gain", "model"}),
    ("near_top", "lqr", {"method", "eps_c", "action", "q", "r", "inner", "switch_angle"}),
    ("near_top", "gain", {"method", "eps_c", "action", "k", "inner", "switch_angle"}),
])
def test_a_tutor_reads_its_methods_keys_and_its_inner_gains(method, inner, reads):
    """Written out by hand (the shipped options do not combine a shaped tutor with poles or LQR)."""
    assert spec.tutor_keys(method, inner) == reads


def test_the_top_level_keys_flags_and_required_keys_are_the_composed_configs():
    """What config.TOP_LEVEL, its true/false checks and its refusal of a deleted key are built from, at import (so
    checked here directly): the keys of the config Hydra composes, its true/false values, and the keys written out
    by hand that every set-up needs."""
    c = _config()
    assert spec.top_level() == set(c)
    assert sorted(spec.flags()) == sorted(k for k, v in c.items() if isinstance(v, bool))
    assert spec.required() == {"sessions", "episodes", "steps", "seed", "omega"}
    assert spec.required("tutor") == {"eps_c"} and spec.required("agent") == {"name", "eps_rl"}
    assert spec.required("env") == set()


def test_dotted_flattens_nested_mappings_and_keeps_lists_whole():
    nested = {"omega": 0.1, "tutor": {"k": [1.0, 2.0], "model": {"m": None, "l": 1.3}}, "empty": {}}
    assert spec.dotted(nested) == {"omega": 0.1, "tutor.k": [1.0, 2.0], "tutor.model.m": None,
                                   "tutor.model.l": 1.3}
    assert spec.dotted({"a": {"b": 1}}, "x.") == {"x.a.b": 1}


def test_a_plant_field_declared_at_test_time_carries_its_doc_unit_choices_and_the_conf_default():
    """spec.declared and spec.plant_fields run when the plants' dataclasses are defined, at import: a class of their
    own made here reaches them at test time. Each field's default is its plant's YAML value of the field's name."""
    from typing import ClassVar

    @dataclasses.dataclass(frozen=True)
    @spec.plant_fields
    class Plant:
        name: ClassVar[str] = "cartpole"
        gravity: float = spec.declared("the acceleration", "m/s^2", ("a", "b"))
        masspole: float = spec.declared("pole mass")
        extra: int = 3  # not declared: left as it is

    fields = {f.name: f for f in dataclasses.fields(Plant)}
    assert dict(fields["gravity"].metadata) == {"doc": "the acceleration", "unit": "m/s^2", "choices": ("a", "b")}
    assert dict(fields["masspole"].metadata) == {"doc": "pole mass", "unit": "", "choices": ()}
    assert (Plant().gravity, Plant().masspole, Plant().extra) == (9.8, 0.1, 3)  # conf/env/cartpole.yaml
    assert Plant(gravity=1.0).gravity == 1.0


def test_a_dqn_key_under_a_tabular_learner_is_refused_naming_the_learner_it_needs():
    from ctrl_exp.config import unread

    c = {"agent": {"name": "ql"}, "learner": {"name": "q"}}
    assert unread(c, "learner.batch") == "learner=dqn: the Q-network's settings (the tabular learners have none)"
    assert unread({**c, "learner": {"name": "dqn"}}, "learner.batch") is None
