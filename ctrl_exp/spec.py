"""Every setting of a set-up, declared once: its type, allowed values, unit, one line of doc, and whether it changes
the numbers (its store-identity decision).

A setting's default is written once, in the YAML of ``conf/`` that every run composes; the engine's dataclasses
(agents.Setup, agents.Reward, dqn.DQN, the plants) read theirs from there (``default``, ``conf_default``), and the
configuration reference (docs/configuration.md, ``python -m ctrl_exp.spec``) shows them composed as a run gets them.
From these declarations derive the keys a config section may hold (``config.SECTIONS``), the checks of a value
(``checked``: type, range, choices, null), the store identity (identity.py), the tabular kernel's parameters that
are settings as themselves (``kernel``, ``kernel_values``), the reference, and the tests that hold the engine to
them: every declared range is refused just outside and accepted inside, every field of the engine's dataclasses has
a declaration, every default is the composed one, every setting that changes the numbers changes the store identity
where it is read, and no other does, and every kernel parameter comes from one declaration or is derived once
(tests/test_spec.py).

Identity decisions:
- ``key``: in the set-up's store identity as itself, where the set-up reads it;
- ``via <entry>``: in the identity through what it determines (the tutor's poles through the gain K they give);
- ``run``: how a command runs (folders, workers, checks): never in the identity, never changes a number.

The store identity (identity.py) is built from these declarations: each setting that enters it says where (``at``,
a dotted path), its value there from the engine's Setup (``value``; by default the Setup's attribute of its name),
which set-ups read it (``reads``, the machine form of ``read_by``) and, for the settings added after the paper's
keys were fixed, the value at which it is left out (``omitted``), so that those keys stay what they were.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable
from dataclasses import dataclass

from .codes import AGENTS, LEARNERS, REWARDS, TUTORS

KEY, RUN = "key", "run"
ALWAYS = object()  # ``omitted``'s default: never left out
SHAPED = ("method", ("energy", "near_top"))  # Setting.by_tutor of the keys the shaped tutors alone read
ENERGY = ("method", ("energy",))  # ... and of the keys the energy tutor alone reads


@dataclass(frozen=True)
class Setting:
    key: str  # the dotted config key
    type: str  # int, float, bool, str, list, matrix, mapping, path
    doc: str
    unit: str = ""
    lo: float | None = None  # the allowed range [lo, hi], open where lo_open / hi_open
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    choices: tuple = ()
    nullable: bool = False
    identity: str = KEY  # key, via <entry>, run
    read_by: str = ""  # which set-ups read it ("" = every one)
    where: tuple = ()  # the group choices of a set-up that reads it (its default is theirs)
    required: bool = False  # every config has it (deleting it with ~key is refused)
    at: str | None = None  # where it sits in the store identity (a dotted path); None: not there as itself
    value: Callable | None = None  # (setup, seed, robustness) -> its value there; None: the Setup's attribute ``at``
    reads: Callable | None = None  # setup -> whether that set-up reads it; None: every one
    omitted: object = ALWAYS  # left out of the identity at this value (added after the paper's keys were fixed)
    kernel: str = ""  # the tabular kernel's parameter it is (kernel.FLOATS / INTS), "" if none as itself
    packed: Callable | None = None  # setup -> its value there; None: its identity value (``value``, ``at``)
    needs: str = ""  # what a set-up that reads it is (config.unread's refusal of an override no set-up reads)
    # a tutor key: which tutors' configs read it, by their method or their inner (how their -K x is obtained: a
    # linear tutor's own method, the shaped tutors' tutor.inner): ("inner", ("gain",)); () every tutor's
    by_tutor: tuple = ()

    def kernel_value(self, setup):
        if self.packed is not None:
            return self.packed(setup)
        return self.value(setup, None, None) if self.value is not None else getattr(setup, self.at)

    @property
    def allowed(self) -> str:
        """What the reference says is allowed."""
        if self.choices:
            text = "one of " + ", ".join(f"`{c}`" for c in self.choices)
        elif self.lo is not None or self.hi is not None:
            lo = "-inf" if self.lo is None else _plain(self.lo, grouped=True)
            hi = "inf" if self.hi is None else _plain(self.hi, grouped=True)
            left = "(" if self.lo_open or self.lo is None else "["
            right = ")" if self.hi_open or self.hi is None else "]"
            text = f"{left}{lo}, {hi}{right}"
        else:
            text = {"bool": "true, false", "path": "a folder", "list": "a list of numbers",
                    "matrix": "a list of lists of numbers", "mapping": "a mapping"}.get(self.type, "any " + self.type)
        return text + (" or null" if self.nullable else "")

    @property
    def expected(self) -> str:
        """What a refusal says is expected: "an integer in [1, 10000]", "a number > 0", "null or a number > 0"."""
        if self.choices:
            text = "one of " + str(list(self.choices))
        elif self.type == "bool":
            text = "true or false"
        else:
            kind = "an integer" if self.type == "int" else "a number" if self.lo is not None or self.hi is not None \
                else "a finite number"
            lo, hi = self.lo, self.hi
            if lo is not None and hi is not None:
                left, right = "(" if self.lo_open else "[", ")" if self.hi_open else "]"
                text = f"{kind} in {left}{_plain(lo)}, {_plain(hi)}{right}"
            elif lo is not None:
                text = f"{kind} {'>' if self.lo_open else '>='} {_plain(lo)}"
            elif hi is not None:
                text = f"{kind} {'<' if self.hi_open else '<='} {_plain(hi)}"
            else:
                text = kind
        return ("null or " if self.nullable else "") + text

    def read_by_tutor(self, method: str, inner: str) -> bool:
        """Whether a tutor of this method and inner reads this key."""
        return not self.by_tutor or {"method": method, "inner": inner}[self.by_tutor[0]] in self.by_tutor[1]

    @property
    def changes_numbers(self) -> bool:
        return self.identity != RUN

    @property
    def section(self) -> str:
        return self.key.split(".", 1)[0] if "." in self.key else ""

    @property
    def name(self) -> str:
        return self.key.rsplit(".", 1)[-1]


def checked(key: str, value, where: tuple = ()):
    """``value`` held to ``key``'s declaration: its type (an int is welcome as a float; a bool is neither; a number
    Python cannot hold as a float is not one), its range, its choices, null where nullable. A float comes back as a
    float. Refused in one line (errors.ConfigError) naming the key, the value and what the declaration allows."""
    from .errors import _is_number, check

    s = find(key, where)
    if value is None and s.nullable:
        return None
    if s.choices:
        check(value in s.choices, key, value, s.expected)
        return value
    if s.type == "bool":  # true or false alone: 1 or "yes" would be another store key for one configuration
        check(isinstance(value, bool), key, value, s.expected)
        return value
    if s.type == "int":
        ok = isinstance(value, int) and not isinstance(value, bool)
    else:
        ok = _is_number(value)
    if ok:  # the type first: what is not a number is not compared
        ok = (s.lo is None or (value > s.lo if s.lo_open else value >= s.lo)) and \
            (s.hi is None or (value < s.hi if s.hi_open else value <= s.hi))
    check(ok, key, value, s.expected)
    return float(value) if s.type == "float" else value


def _plain(x: float, grouped: bool = False) -> str:
    """A bound as a refusal writes it: 1, 0.5, 1e-06, pi, pi/2, 2^63 - 1; grouped (the reference): 10,000."""
    if x in (math.pi, math.pi / 2):
        return "pi" if x == math.pi else "pi/2"
    if float(x).is_integer() and abs(x) >= 2**31:
        return f"2^{round(math.log2(x + 1))} - 1"
    return (f"{int(x):,}" if grouped else str(int(x))) if float(x).is_integer() else f"{x:g}"


def _s(key, type_, doc, **kw) -> Setting:
    return Setting(key, type_, doc, **kw)


def _t(key, type_, doc, by=(), **kw) -> Setting:
    """A tutor key, read by the tutors ``by`` names (Setting.by_tutor) in CTQL and pCTQL, which its reference's
    "read by" says."""
    if not by:
        text = "CTQL and pCTQL"
    elif by[0] == "inner":
        text = f"CTQL and pCTQL with tutor.method={by[1][0]} or tutor.inner={by[1][0]}"
    else:
        text = "the " + " and ".join(by[1]) + f" tutor{'s' if len(by[1]) > 1 else ''}"
    return Setting(f"tutor.{key}", type_, doc, read_by=text, by_tutor=by, **kw)


def tutor_keys(method: str, inner: str) -> set[str]:
    """The keys of a tutor's config that its set-up reads (config.unread: any other is refused)."""
    return {s.name for s in settings() if s.section == "tutor" and s.read_by_tutor(method, inner)}


# which set-ups read a setting (``reads``)
def _tutored(s) -> bool:
    return s.agent != "ql"


def _shaped(s) -> bool:
    return s.agent != "ql" and s.tutor != "linear"


def _energy(s) -> bool:
    return s.agent != "ql" and s.tutor == "energy"


TABULAR = "a tabular learner (learner=q, sarsa or expected_sarsa)"


def _tabular(s) -> bool:
    return s.learner != "dqn"


def _dqn(s) -> bool:
    return s.learner == "dqn"


def reward_reads(reward: str, gym_weights: tuple) -> set[str]:
    """The reward settings a reward reads: the distance reward all but the torque's weight; the gym reward the
    weights of its plant's cost (Plant.gym_reward_weights: the cart-pole's has none)."""
    if reward == "distance":
        return {"velocity_weight", "prize", "prize_radius"}
    return set(gym_weights)


def _reward(name: str) -> dict:
    """Where a reward setting sits in the identity, and which set-ups read it."""
    return {"at": f"reward.{name}", "value": lambda s, *_: getattr(s.reward, name), "kernel": name,
            "reads": lambda s: name in reward_reads(s.reward.name, s.plant.gym_reward_weights)}


@functools.cache
def conf_file(name: str) -> dict:
    """conf/<name>.yaml as plain data, read with PyYAML's safe loader (what Hydra composes: a test holds this
    reading equal to OmegaConf's for every file, so that a value such as 1e-3 cannot be read as a string here)."""
    import yaml

    from . import CONF_DIR

    with open(CONF_DIR / f"{name}.yaml", encoding="utf-8") as f:
        return yaml.load(f, Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader)) or {}


def _default_options() -> dict[str, str]:
    """conf/config.yaml's default option of each config group (agent: pctql, ...; its other entries, such as
    ``override hydra/launcher``, are never a setting's section)."""
    return {group: option for entry in conf_file("config")["defaults"] if isinstance(entry, dict)
            for group, option in entry.items()}


def conf_default(key: str, where: tuple = ()):
    """A setting's default, read where conf/ declares it: in its config group's option file (the option ``where``
    picks, e.g. ``("learner=dqn",)``; else config.yaml's default option), or else in config.yaml. The engine's
    dataclasses (agents.Setup, agents.Reward, dqn.DQN, the plants) take their defaults from here, so that each
    default is written once, in the YAML that every run composes."""
    import copy

    section, _, rest = key.partition(".")
    picked = dict(w.split("=", 1) for w in where)
    option = picked.get(section) or _default_options().get(section)
    node, path = (conf_file(f"{section}/{option}"), rest) if rest and option else (conf_file("config"), key)
    for part in path.split("."):
        node = node[part]
    return copy.deepcopy(node)


def default(key: str, where: tuple = (), convert: Callable | None = None, **field_kw) -> dataclasses.Field:
    """A dataclass field whose default is ``conf_default(key, where)`` (through ``convert``), read when an instance
    is made without it: a command that gives every value reads no YAML for it."""
    def read():
        value = conf_default(key, where)
        return convert(value) if convert else value

    return dataclasses.field(default_factory=read, **field_kw)


@dataclass(frozen=True)
class _Declared:
    doc: str
    unit: str
    choices: tuple


def declared(doc: str, unit: str = "", choices: tuple = ()):
    """A plant's field, declared where it lives: one line of doc, its unit and choices. ``plant_fields`` gives it
    its default, conf/env/<plant>.yaml's value of the field's own name; its range is the plant module's RANGES,
    which its checks read."""
    return _Declared(doc, unit, choices)


def plant_fields(cls):
    """A plant class's ``declared`` fields made dataclass fields (apply it below ``@dataclass``): each reads its
    default from conf/env/<cls.name>.yaml by its own name, and carries its doc, unit and choices as metadata."""
    for name, value in list(vars(cls).items()):
        if isinstance(value, _Declared):
            setattr(cls, name, default(f"env.{name}", (f"env={cls.name}",),
                                       metadata={"doc": value.doc, "unit": value.unit, "choices": value.choices}))
    return cls


def _plant_settings() -> list[Setting]:
    """Each plant's fields, from its dataclass (``declared``) and its module's range table (plants/)."""
    import importlib

    from .plants import PLANTS

    # the plant's name: in the identity of every plant but the pendulum, whose keys were fixed before there was another
    out = [Setting("env.name", "str", "the plant (chosen with the config group: env=cartpole)", choices=tuple(PLANTS),
                   at="plant.name", value=lambda s, *_: s.plant.name, omitted="pendulum")]
    for name, cls in PLANTS.items():
        ranges = importlib.import_module(cls.__module__).RANGES  # every plant module has one
        for f in dataclasses.fields(cls):
            meta = f.metadata
            lo, hi = ranges.get(f.name, (None, None))
            kind = "str" if meta["choices"] else "float"
            kw = {"choices": meta["choices"]} if meta["choices"] else {"lo": lo, "hi": hi}
            out.append(Setting(f"env.{f.name}", kind, meta["doc"], unit=meta["unit"], read_by=f"the {name}",
                               where=(f"env={name}",), at=f"plant.{f.name}",
                               value=lambda s, *_, n=f.name: getattr(s.plant, n),
                               reads=lambda s, cls=cls: type(s.plant) is cls, **kw))
    return out


@functools.cache
def settings() -> tuple[Setting, ...]:
    """Every declared setting, in the reference's order."""
    pctql, ctql = "pCTQL", "CTQL"
    return (
        _s("agent.name", "str", "the tutoring scheme: never the tutor (ql), where max_u Q(x, u) <= the threshold "
           "(ctql), with probability omega (pctql)", choices=tuple(AGENTS), required=True, at="agent",
           kernel="scheme", packed=lambda s: AGENTS[s.agent]),
        _s("agent.eps_rl", "float", "the RL policy's exploration: a random action with this probability", lo=0,
           hi=1, hi_open=True, required=True, at="eps_rl", kernel="eps_rl"),
        _s("agent.state_threshold", "float", "CTQL's state rule: the RL policy where max_u Q(x, u) > this (the "
           "paper: 0)", read_by=ctql, where=("agent=ctql",), at="state_threshold",
           reads=lambda s: s.agent == "ctql", omitted=0.0, kernel="state_threshold",
           needs="agent=ctql: the threshold of CTQL's state rule"),
        _s("omega", "float", "pCTQL's probability of the tutor's nominal action, in [0, 1 - tutor.eps_c]", lo=0,
           hi=1, read_by=pctql, required=True, at="omega", reads=lambda s: s.agent == "pctql",
           needs="agent=pctql: omega is pCTQL's probability of the tutor; QL and CTQL have none"),
        _s("learner.name", "str", "the update: q (max_u Q), sarsa (the action taken), expected_sarsa (E under the "
           "epsilon-greedy policy): tabular; dqn (a Q-network, docs/dqn.md)", choices=tuple(LEARNERS), required=True,
           at="learner", omitted="q", kernel="learner", packed=lambda s: LEARNERS[s.learner]),
        *_dqn_settings(),
        _s("learning.gamma", "float", "the discount", lo=0, hi=1, lo_open=True, required=True, at="gamma",
           kernel="gamma"),
        _s("learning.alpha_scale", "float", "the learning rate alpha_e = (1 + e / alpha_scale)^(-1/2)", lo=0,
           lo_open=True, required=True, read_by="the tabular learners", at="alpha_scale", reads=_tabular,
           kernel="alpha_scale", needs=f"{TABULAR}: DQN's step size is learner.learning_rate"),
        _s("learning.q_init", "float", "every Q-value at the start of a session (the paper: 0)",
           read_by="the tabular learners", at="q_init", reads=_tabular, omitted=0.0,
           needs=f"{TABULAR}: DQN has no table to start from"),
        _s("reward.name", "str", "distance (r^a: the decrease of theta^2 + w theta_dot^2, a prize near the top) or "
           "gym (r^g: Gym's cost; the cart-pole's +1 a step)", choices=tuple(REWARDS), required=True,
           at="reward.name", value=lambda s, *_: s.reward.name, kernel="reward",
           packed=lambda s: REWARDS[s.reward.name]),
        _s("reward.velocity_weight", "float", "w: the velocity's weight in the distance or cost",
           read_by="both rewards of the pendulum, the distance reward of the cart-pole", **_reward("velocity_weight")),
        _s("reward.torque_weight", "float", "the torque's weight in Gym's cost", read_by="the pendulum's gym reward",
           where=("reward=gym",), **_reward("torque_weight")),
        _s("reward.prize", "float", "the distance reward's prize within prize_radius of the top",
           read_by="the distance reward", **_reward("prize")),
        _s("reward.prize_radius", "float", "||x|| below which the prize is paid", read_by="the distance reward",
           **_reward("prize_radius")),
        _t("method", "str", "how the tutor acts: -K x with K given (gain), placed (poles) or LQR (lqr); energy "
           "pumping far from the top (energy); -K x near the top only (near_top)",
           choices=("gain", "poles", "lqr", "energy", "near_top"), identity="via tutor.k and tutor.kind",
           at="tutor.kind", value=lambda s, *_: s.tutor, reads=_shaped, kernel="tutor",
           packed=lambda s: TUTORS[s.tutor]),
        _t("k", "list", "the gain K of v(x) = -K x, one entry per state variable", by=("inner", ("gain",)),
           at="tutor.k", value=lambda s, *_: list(s.k), reads=_tutored),
        _t("poles", "list", "closed-loop poles of the linearised plant (pole placement)",
           identity="via tutor.k", by=("inner", ("poles",)), where=("tutor=poles",)),
        _t("q", "matrix", "LQR state weight Q (positive semi-definite)", identity="via tutor.k",
           by=("inner", ("lqr",)), where=("tutor=lqr",)),
        _t("r", "float", "LQR input weight r", lo=0, lo_open=True, identity="via tutor.k",
           by=("inner", ("lqr",)), where=("tutor=lqr",)),
        _t("eps_c", "float", "the tutor's exploration: a random action with this probability", lo=0, hi=1,
           hi_open=True, required=True, at="tutor.eps_c", value=lambda s, *_: s.eps_c,
           reads=_tutored, kernel="eps_c"),
        _t("inner", "str", "how the energy and near_top tutors' K near the top is obtained",
           choices=("gain", "poles", "lqr"), identity="via tutor.k", by=SHAPED, where=("tutor=energy",)),
        _t("switch_angle", "float", "|theta| within which -K x acts", unit="rad", lo=0, hi=math.pi,
           lo_open=True, by=SHAPED, where=("tutor=energy",),
           at="tutor.switch_angle", value=lambda s, *_: s.switch_angle, reads=_shaped, kernel="switch_angle"),
        _t("pump_gain", "float", "null: bang-bang pumping; a number: u = gain (E* - E) theta_dot, saturated",
           lo=0, lo_open=True, nullable=True, by=ENERGY, where=("tutor=energy",),
           at="tutor.pump_gain", value=lambda s, *_: s.pump_gain, reads=_energy, kernel="pump_gain",
           packed=lambda s: s.pump_gain or 0.0),  # 0: bang-bang
        _t("model", "mapping", "what the energy tutor believes (m, l, g); null entries: the plant's",
           nullable=True, by=ENERGY, where=("tutor=energy",), at="tutor.model",
           value=lambda s, *_: list(s.believed), reads=_energy),
        _t("action", "str", "nearest: the grid action nearest to v(x); continuous: v(x) saturated is applied, "
           "its nearest index credited", choices=("nearest", "continuous"), at="tutor.action",
           value=lambda s, *_: s.tutor_action, reads=_tutored, omitted="nearest", kernel="continuous_tutor",
           packed=lambda s: int(s.tutor_action == "continuous")),
        _s("metrics.eta_fraction", "float", "the goal set ||x|| <= eta, eta = eta_fraction x_max", lo=0,
           lo_open=True, required=True, at="eta_fraction"),
        _s("metrics.n_minus", "int", "the goal is reached when the state stays within eta from some k <= n_minus on",
           lo=0, hi=None, required=True, at="n_minus", kernel="n_minus"),
        _s("robustness.setups", "int", "Latin-hypercube starts and constants for the control evaluation (0: none)",
           lo=0, required=True, at="robustness.setups", value=lambda s, seed, r: r["setups"]),
        _s("robustness.seed", "int", "the design's seed", lo=0, hi=2**32 - 1, required=True, at="robustness.seed",
           value=lambda s, seed, r: r["seed"]),
        _s("robustness.perturbation", "float", "m and l (the cart-pole's masspole and length) within +- this "
           "fraction of nominal", lo=0, hi=1, hi_open=True, required=True, at="robustness.perturbation",
           value=lambda s, seed, r: float(r["perturbation"])),
        _s("discretization.<state>", "list", "the grid of a state variable (null: the plant's default); increasing",
           nullable=True, identity="via grid", at="grid", value=lambda s, *_: s.grid.named(), reads=_tabular,
           needs="a tabular learner: DQN sees the state itself and reads only discretization.actions"),
        _s("discretization.actions", "list", "the actions (null: the plant's default), within the plant's bound",
           nullable=True, identity="via grid", at="grid.actions", value=lambda s, *_: s.grid.actions.tolist()),
        _s("episodes", "int", "E: episodes per session", lo=1, hi=10_000_000, required=True, at="episodes"),
        _s("steps", "int", "N: steps per episode", lo=1, hi=1_000_000, required=True, at="steps", kernel="steps"),
        _s("seed", "int", "base seed: session s draws from SeedSequence([seed, s]) in every set-up", lo=0,
           hi=2**63 - 1, required=True, at="seed", value=lambda s, seed, r: seed),
        _s("sessions", "int", "S: sessions per set-up, stored one by one (sessions=20 after 10 computes 10-19); auto: "
           "batches until every comparison is decided (the sequential section)", lo=1, hi=10_000, identity=RUN,
           required=True),
        _s("sequential.batch", "int", "sessions=auto: sessions per set-up added before each look", lo=2, hi=10_000,
           identity=RUN, where=("sessions=auto",)),
        _s("sequential.maximum", "int", "sessions=auto: sessions per set-up at the last look (at least the batch)",
           lo=2, hi=10_000, identity=RUN, where=("sessions=auto",)),
        _s("sequential.alpha", "float", "sessions=auto: each comparison's type I error over all its looks", lo=0,
           hi=0.5, lo_open=True, hi_open=True, identity=RUN, where=("sessions=auto",)),
        _s("sequential.beta", "float", "sessions=auto: the futility bound plans for power 1 - beta", lo=0, hi=0.5,
           lo_open=True, hi_open=True, identity=RUN, where=("sessions=auto",)),
        _s("sequential.effect", "float", "sessions=auto: the standardised difference the futility bound plans for",
           lo=0, lo_open=True, identity=RUN, where=("sessions=auto",)),
        _s("sequential.metrics", "list", "sessions=auto: the metrics compared (E_t, J_avg, J_avg_t)", identity=RUN,
           where=("sessions=auto",)),
        _s("search.trials", "int", "Optuna trials, each a set-up of its own in the store (0: no search; "
           "docs/search.md)", lo=0, hi=10_000, identity=RUN),
        _s("search.space", "mapping", "search.trials > 0: config key -> range in Hydra's sweep grammar "
           "(interval(a, b), tag(log, interval(a, b)), range(a, b), choice(x, y))", identity=RUN),
        _s("search.objectives", "list", "search.trials > 0: E_t (minimised; censored: E + 1), goal_share (maximised): "
           "two make a multi-objective search", identity=RUN),
        _s("search.sampler", "str", "search.trials > 0: Optuna's sampler", choices=("tpe", "random", "nsga2"),
           identity=RUN),
        _s("search.sampler_options", "mapping", "search.trials > 0: further arguments of Optuna's sampler",
           identity=RUN),
        _s("search.seed", "int", "search.trials > 0: the sampler's seed", lo=0, hi=2**32 - 1, identity=RUN),
        _s("search.confirm", "int", "search.trials > 0: fresh sessions measuring the best set-up again (0: none)",
           lo=0, hi=10_000, identity=RUN),
        _s("results_dir", "path", "the results store", identity=RUN),
        _s("baseline", "bool", "also compute each tutored set-up's untutored baseline (the same learner, QL for "
           "CTQL), which the report tests it against; stored once, shared by every set-up that needs it",
           identity=RUN),
        _s("force", "bool", "recompute the set-ups' sessions asked for (stored parts beyond them are dropped)",
           identity=RUN),
        _s("verify", "bool", "check every stored part's sha256 against its manifest before reusing it (sizes: "
           "always)", identity=RUN),
        _s("memory_fraction", "float", "refuse a command whose estimated memory exceeds this fraction of the "
           "machine's", lo=0, hi=1, lo_open=True, identity=RUN),
        _s("jobs", "int", "workers for the sessions of one job: null = as the work pays for, -1 = every core",
           nullable=True, identity=RUN),
        _s("progress", "bool", "progress bars (on a terminal)", identity=RUN),
        _s("grid", "list", "a preset's set-ups ({agent, learner, reward, tutor, omega, set}): each a set-up of its "
           "own", nullable=True, identity=RUN),
        _s("cell", "int", "run only grid[cell] (presets sweep it)", nullable=True, identity=RUN),
        *_plant_settings(),
    )


def _dqn_settings() -> list[Setting]:
    """learner=dqn's hyper-parameters (dqn.DQN checks them)."""
    def dqn(name: str) -> dict:
        return {"read_by": "DQN", "where": ("learner=dqn",), "at": f"dqn.{name}", "reads": _dqn,
                "needs": "learner=dqn: the Q-network's settings (the tabular learners have none)",
                "value": lambda s, *_: getattr(s.dqn, name)}

    return [
        _s("learner.hidden", "list", "the Q-network's hidden layer sizes (ReLU), 1 to 8 layers of 1 to 4096",
           **dqn("hidden")),
        _s("learner.learning_rate", "float", "Adam's step size", lo=0, hi=1, lo_open=True, **dqn("learning_rate")),
        _s("learner.buffer", "int", "the replay buffer's capacity in transitions (at least learner.batch)", lo=1,
           hi=10_000_000, **dqn("buffer")),
        _s("learner.batch", "int", "transitions per update, drawn uniformly from the buffer", lo=1, hi=65536,
           **dqn("batch")),
        _s("learner.train_every", "int", "an update every this many steps", lo=1, **dqn("train_every")),
        _s("learner.learning_starts", "int", "no update before this many steps of a session", lo=0,
           **dqn("learning_starts")),
        _s("learner.target_period", "int", "steps between copies of the network into the target network", lo=1,
           **dqn("target_period")),
        _s("learner.eps_start", "float", "the RL policy's exploration at the first step; it decays linearly to "
           "agent.eps_rl", lo=0, hi=1, **dqn("eps_start")),
        _s("learner.eps_decay", "float", "the fraction of a session's steps over which the exploration decays", lo=0,
           hi=1, lo_open=True, **dqn("eps_decay")),
        _s("learner.max_grad_norm", "float", "the gradient's global norm is clipped to this", lo=0, lo_open=True,
           **dqn("max_grad_norm")),
        _s("learner.huber_delta", "float", "the Huber loss's delta", lo=0, lo_open=True, **dqn("huber_delta")),
        _s("learner.tau", "float", "every learner.target_period steps the target network moves this fraction of the "
           "way to the network: 1 copies it (DQN's), below 1 a soft (Polyak) update", lo=0, hi=1, lo_open=True,
           omitted=1.0, **dqn("tau")),
        _s("learner.double", "bool", "Double DQN (van Hasselt et al. 2016): the target's action is the network's "
           "greedy one, valued by the target network (false: the target network's max)", omitted=False,
           **dqn("double")),
    ]


def kernel_values(setup) -> dict:
    """The tabular kernel's parameters that are settings as themselves (``Setting.kernel``), by the kernel's names
    (agents.kernel_parameters adds those derived from several: the start state, the gains, beta, eta, the model)."""
    return {s.kernel: s.kernel_value(setup) for s in settings() if s.kernel}


def dotted(d: dict, prefix: str = "") -> dict:
    """A nested mapping's leaves by dotted key ({tutor: {k: [..]}} -> {"tutor.k": [..]}); a list is a leaf."""
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(dotted(v, key + "."))
        else:
            out[key] = v
    return out


@functools.cache
def find(key: str, where: tuple = ()) -> Setting | None:
    """The declared setting of a dotted key (where two plants declare one key, the one ``where`` picks), or None."""
    return next((s for s in settings() if s.key == key and (not where or s.where == where)), None)


def flags() -> list[str]:
    """The top-level true/false settings (force, verify, baseline, progress): checked as such wherever given."""
    return [s.key for s in settings() if s.type == "bool" and not s.section]


def top_level() -> set[str]:
    """The keys a set-up's config may hold at its top: the top-level settings and the sections."""
    return {s.key for s in settings() if not s.section} | {s.section for s in settings() if s.section}


def required(section: str = "") -> set[str]:
    """The keys of a section (or of the top level) every config must have."""
    return {s.name if section else s.key for s in settings() if s.section == section and s.required}


def section_keys(section: str) -> set[str]:
    """The keys a config section may hold, as declared (config.SECTIONS)."""
    from .plants import PLANTS

    keys = {s.name for s in settings() if s.section == section}
    if section == "discretization":
        keys = (keys - {"<state>"}) | {n for p in PLANTS.values() for n in p.grid_names}
    return keys


def reference() -> str:
    """docs/configuration.md: every setting with its default as a run composes it (the paper's pendulum, and the
    cart-pole's for its keys), type, allowed values, unit, what reads it and its identity decision."""
    import json

    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from . import CONF_DIR, hydra_compat

    composed = {}
    with initialize_config_dir(config_dir=str(CONF_DIR), **hydra_compat.version_base()):
        for s in settings():
            if s.where not in composed:
                cfg = compose("config", list(s.where))
                composed[s.where] = OmegaConf.to_container(cfg, resolve=False)

    def default(s: Setting):
        node = composed[s.where]
        for part in s.key.split("."):
            if not isinstance(node, dict) or part not in node:
                return "(the plant's)"
            node = node[part]
        return json.dumps(node) if not isinstance(node, str) else node

    lines = [
        "# Configuration reference",
        "",
        "Generated from `ctrl_exp/spec.py` by `python -m ctrl_exp.spec > docs/configuration.md` (a test fails when",
        "it is stale). Defaults are those a run composes (`conf/config.yaml` with its default groups: the paper's",
        "pCTQL set-up on the pendulum; the cart-pole's with `env=cartpole`). Every key is a command-line override",
        "(`key=value`); a config group (`agent=`, `learner=`, `reward=`, `tutor=`, `env=`, `metrics=`,",
        "`experiment=`) takes exactly one option.",
        "",
        "**Identity**: `key` = part of the set-up's store identity where the set-up reads it (another value is",
        "another set-up); `via x` = in the identity through what it determines; `run` = how the command runs,",
        "never in the identity. Numbers are one value however written (`1`, `1.0`, `1e0`; `-0.0` is `0.0`).",
        "",
    ]
    sections = {"top level": []}
    for s in settings():
        sections.setdefault(s.section or "top level", []).append(s)
    for section, group in sections.items():
        lines += [f"## {section}", "", "| key | default | type | allowed | unit | read by | identity | what |",
                  "|---|---|---|---|---|---|---|---|"]
        for s in group:
            read = s.read_by or "every set-up"
            read += f" (default with {' '.join(s.where)})" if s.where else ""
            lines.append(f"| `{s.key}` | `{default(s)}` | {s.type} | {s.allowed} | {s.unit} | {read} | "
                         f"{s.identity} | {s.doc} |")
        lines.append("")
    return "\n".join(lines)


if __name__ == "__main__":
    print(reference())
