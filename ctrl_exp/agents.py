"""QL, CTQL and pCTQL (docs/model.md#agents): what a set-up is, and one learning session of it.

A session is E episodes of N steps with one Q-table, initialised to 0. Its only source of randomness
is ``session_rng(seed, session)``: session s gets the same stream in every set-up (common random
numbers), and no global state is read, so results do not depend on the process that runs them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from . import codes
from .dqn import DQN
from .errors import as_declared, check, number, positive
from .grid import Grid
from .plants import PLANTS, Pendulum
from .spec import checked, default, kernel_values

AGENTS = tuple(codes.AGENTS)
REWARDS = tuple(codes.REWARDS)
LEARNERS = tuple(codes.LEARNERS)
TUTORS = tuple(codes.TUTORS)
# how a set-up is called: the scheme's prefix and the learner's name
NAMES = {"q": ("QL", "CTQL", "pCTQL"), "sarsa": ("SARSA", "CT-SARSA", "pCT-SARSA"),
         "expected_sarsa": ("Expected SARSA", "CT-Expected-SARSA", "pCT-Expected-SARSA"),
         "dqn": ("DQN", "CT-DQN", "pCT-DQN")}


def tutor_kind(method: str) -> str:
    """The engine's kind of tutor (TUTORS) for a tutor.method: the shaped ones (energy, near_top) as themselves,
    a -K x tutor (gain, poles, lqr) linear."""
    return method if method in TUTORS else "linear"


def beta_from_omega(omega: float, eps_c: float) -> float:
    """omega = (1 - beta)(1 - eps_c): the probability that pCTQL takes the tutor's nominal action."""
    return 1.0 - omega / (1.0 - eps_c)


def check_omega(omega, eps_c: float) -> float:
    hi = 1.0 - eps_c
    check(0.0 <= number("omega", omega) <= hi, "omega", omega, f"a number in [0, 1 - eps_c] = [0, {hi:g}]")
    return float(omega)


@dataclass(frozen=True)
class Reward:
    """``distance`` (r^a): d(x_prev) - d(x) + prize if ||x|| < prize_radius, d = theta^2 + w theta_dot^2 (the
    cart-pole's: the scaled position and angle squared plus w times the scaled velocities squared).
    ``gym`` (r^g): the pendulum's -(theta^2 + w theta_dot^2 + torque_weight u^2) at the new state x_{k+1}
    (Gym evaluates its cost at the pre-step state; the paper's r^g is written at X_k, the new state); the
    cart-pole's +1 per step, gymnasium's (it has no weights)."""

    name: str = default("reward.name")  # every default here is conf/'s (spec.default)
    velocity_weight: float = default("reward.velocity_weight")
    torque_weight: float = default("reward.torque_weight", ("reward=gym",))
    prize: float = default("reward.prize")
    prize_radius: float = default("reward.prize_radius")

    def __post_init__(self):
        as_declared(self)  # 1 and 1.0 are one value
        check(self.name in REWARDS, "reward", self.name, f"one of {list(REWARDS)}")
        for name in ("velocity_weight", "torque_weight", "prize", "prize_radius"):
            checked(f"reward.{name}", getattr(self, name))


@dataclass(frozen=True, eq=False)
class Setup:
    """Everything that determines a session's numbers, validated."""

    # every default is conf/'s (spec.default): the paper's pCTQL set-up that conf/config.yaml composes
    agent: str = default("agent.name")
    omega: float = default("omega")
    reward: Reward = field(default_factory=Reward)
    plant: Pendulum = field(default_factory=Pendulum)  # or any plant of plants.PLANTS
    grid: Grid = field(default_factory=Grid.paper)
    k: tuple[float, ...] = default("tutor.k", convert=tuple)  # one gain per state variable
    eps_c: float = default("tutor.eps_c")
    eps_rl: float = default("agent.eps_rl")
    gamma: float = default("learning.gamma")
    alpha_scale: float = default("learning.alpha_scale")
    episodes: int = default("episodes")
    steps: int = default("steps")
    eta_fraction: float = default("metrics.eta_fraction")
    n_minus: int = default("metrics.n_minus")
    learner: str = default("learner.name")
    # linear: -K x (tutor.method gain, poles or lqr); energy: energy pumping far from the top, -K x near it
    tutor: str = default("tutor.method", convert=tutor_kind)
    switch_angle: float = default("tutor.switch_angle", ("tutor=energy",))  # |theta| within which -K x acts
    pump_gain: float | None = default("tutor.pump_gain", ("tutor=energy",))  # None: bang-bang pumping
    model: tuple[float, float, float] | None = None  # energy tutor's belief (m, l, g); None = the plant's
    tutor_action: str = default("tutor.action")  # nearest: the grid action nearest to v(x); continuous
    state_threshold: float = default("agent.state_threshold", ("agent=ctql",))  # CTQL's state rule
    q_init: float = default("learning.q_init")  # every Q-value at the start of a session
    dqn: DQN | None = None  # learner=dqn's hyper-parameters (None: the tabular learners)

    def __post_init__(self):
        as_declared(self)  # 1 and 1.0 are one value
        check(self.agent in AGENTS, "agent", self.agent, f"one of {list(AGENTS)}")
        check(self.learner in LEARNERS, "learner", self.learner, f"one of {list(LEARNERS)}")
        if self.learner == "dqn" and self.dqn is None:
            object.__setattr__(self, "dqn", DQN())
        check(self.learner == "dqn" or self.dqn is None, "learner", self.learner, "dqn, the learner with a network")
        check(self.tutor in TUTORS, "tutor.method", self.tutor, f"one of {list(TUTORS)}")
        plant = self.plant
        check(type(plant) in PLANTS.values(), "env", plant, f"one of {list(PLANTS)}")
        check(self.reward.name in plant.rewards, "reward", self.reward.name,
              f"a reward the {plant.name} offers: {list(plant.rewards)}")
        if self.reward.name == "gym":
            for name in sorted({"velocity_weight", "torque_weight"} - set(plant.gym_reward_weights)):  # never unused
                default = getattr(Reward(), name)
                check(getattr(self.reward, name) == default, f"reward.{name}", getattr(self.reward, name),
                      f"its default {default:g}: the {plant.name}'s gym reward is +1 per step, without weights")
        check(self.agent == "ql" or self.tutor in plant.tutors, "tutor.method", self.tutor,
              f"a tutor for the {plant.name}: {list(plant.tutors)}")
        check(len(self.k) == len(plant.state), "tutor.k", list(self.k),
              f"{len(plant.state)} gains, one per state variable {list(plant.state)}")
        check(tuple(self.grid.dims) == plant.grid_names, "discretization",
              list(self.grid.dims), f"the {plant.name}'s grid: {list(plant.grid_names)}")
        checked("tutor.action", self.tutor_action)
        checked("agent.state_threshold", self.state_threshold)
        checked("learning.q_init", self.q_init)
        if self.tutor != "linear":
            checked("tutor.switch_angle", self.switch_angle)
            checked("tutor.pump_gain", self.pump_gain)
            if self.model is not None:
                for name, value in zip(("m", "l", "g"), self.model):
                    positive(f"tutor.model.{name}", value)
        checked("tutor.eps_c", self.eps_c)
        checked("agent.eps_rl", self.eps_rl)
        if self.agent == "pctql":
            check_omega(self.omega, self.eps_c)
        for key, value in (("learning.gamma", self.gamma), ("learning.alpha_scale", self.alpha_scale),
                           ("episodes", self.episodes), ("steps", self.steps), ("metrics.n_minus", self.n_minus),
                           ("metrics.eta_fraction", self.eta_fraction)):
            checked(key, value)
        check(self.n_minus < self.steps, "metrics.n_minus", self.n_minus,
              f"an integer in [0, steps) = [0, {self.steps}) (the goal test's window within an episode: with so few "
              "steps, set metrics.n_minus too)")
        for value in self.k:
            number("tutor.k", value)

    @property
    def beta(self) -> float:
        """Probability of the RL branch: 1 for QL, undefined (NaN) for CTQL's state rule."""
        if self.agent == "pctql":
            return beta_from_omega(self.omega, self.eps_c)
        return 1.0 if self.agent == "ql" else math.nan

    @property
    def effective_omega(self) -> float:
        """omega where it means something (pCTQL), NaN otherwise."""
        return self.omega if self.agent == "pctql" else math.nan

    @property
    def eta(self) -> float:
        return self.eta_fraction * self.plant.x_max

    @property
    def believed(self) -> tuple[float, float, float]:
        """The model (m, l, g) the energy tutor is synthesised on."""
        return self.model if self.model is not None else self._true_model

    @property
    def _true_model(self) -> tuple[float, float, float]:
        """The plant's own (m, l, g); 0 for a plant without them."""
        return tuple(float(getattr(self.plant, n, 0.0)) for n in ("m", "l", "g"))

    @property
    def label(self) -> str:
        name = NAMES[self.learner][AGENTS.index(self.agent)]
        if self.agent != "ql" and self.tutor != "linear":
            wrong = [f"{n}={b:g}" for n, b, t in zip("mlg", self.believed, self._true_model)
                     if self.tutor == "energy" and b != t]
            name += f" [{', '.join([f'{self.tutor} tutor', *wrong])}]"
        return f"{name} ω={self.omega:g}" if self.agent == "pctql" else name


@dataclass
class Session:
    """What one session returns: per-episode arrays and the final Q-table (angle x velocity x action)."""

    j: np.ndarray
    tutor_fraction: np.ndarray
    goal: np.ndarray
    settling: np.ndarray
    q: np.ndarray


def kernel_grid(setup: Setup) -> tuple:
    """The kernel's grid arguments: dims, luts, actions, action_lut."""
    dims, luts = setup.grid.kernel_arrays()
    return dims, luts, setup.grid.actions, setup.grid.actions_lut


def plant_parameters(setup: Setup) -> np.ndarray:
    from . import kernel  # numba: only where a session or rollout runs

    return kernel.pack_plant(setup.plant.name, setup.plant.kernel_params())


def session_rng(seed: int, session: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([seed, session]))


def train(setup: Setup, seed: int, session: int, episodes: int | None = None, first_episode: int = 0,
          q: np.ndarray | None = None, rng: np.random.Generator | None = None) -> Session:
    """One session. ``episodes``/``first_episode``/``q``/``rng`` let a caller run it in chunks (for a
    progress bar): chunks run in order with the same q and rng give the same bits as one call."""
    grid = setup.grid
    n = setup.episodes if episodes is None else episodes
    q = np.full((math.prod(grid.shape[:-1]), grid.shape[-1]), float(setup.q_init)) if q is None else q
    rng = session_rng(seed, session) if rng is None else rng
    out = Session(np.empty(n), np.empty(n), np.empty(n, dtype=np.bool_), np.empty(n, dtype=np.int64),
                  q.reshape(grid.shape))
    fp, ip = kernel_parameters(setup, first_episode)
    from . import kernel

    kernel.train_session(q, *kernel_grid(setup), fp, ip, plant_parameters(setup), rng, out.j, out.tutor_fraction,
                         out.goal, out.settling)
    return out


def kernel_parameters(setup: Setup, first_episode: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """The kernel's two parameter arrays for a set-up, every entry by name: the settings that are parameters as
    themselves, as spec.py declares them (``Setting.kernel``), and those derived from several settings."""
    from . import kernel

    given = {**kernel_values(setup), **derived_parameters(setup, first_episode)}  # disjoint (tests/test_spec.py)
    return kernel.pack({n: v for n, v in given.items() if n in kernel.FLOATS},
                       {n: v for n, v in given.items() if n not in kernel.FLOATS})


def derived_parameters(setup: Setup, first_episode: int = 0) -> dict:
    """The kernel's parameters that no one setting is: the start state and the gains (padded to the kernel's
    dimensions), the action bound, beta, eta, the energy tutor's model, the plant's code, and the episode a chunk
    starts at."""
    from . import kernel

    p = setup.plant
    state = (*p.initial, 0.0, 0.0, 0.0)[:kernel.MAX_DIMS]
    k = (*setup.k, 0.0, 0.0, 0.0)[:kernel.MAX_DIMS]
    return {**{f"s{i}": v for i, v in enumerate(state)}, **{f"k{i}": v for i, v in enumerate(k)},
            "action_bound": p.action_bound, "beta": setup.beta if setup.agent == "pctql" else 1.0,
            "eta": setup.eta, **dict(zip(("model_m", "model_l", "model_g"), setup.believed)),
            "plant": kernel.PLANTS[p.name], "circular": int(p.circular), "first_episode": first_episode}
