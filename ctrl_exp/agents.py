"""QL, CTQL and pCTQL (docs/model.md#agents): what a set-up is, and one learning session of it.

A session is E episodes of N steps with one Q-table, initialised to 0. Its only source of randomness
is ``session_rng(seed, session)``: session s gets the same stream in every set-up (common random
numbers), and no global state is read, so results do not depend on the process that runs them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from . import kernel
from .errors import check, integer, number, positive, probability
from .grid import Grid
from .plant import Pendulum

AGENTS = tuple(kernel.AGENTS)
REWARDS = tuple(kernel.REWARDS)


def beta_from_omega(omega: float, eps_c: float) -> float:
    """omega = (1 - beta)(1 - eps_c): the probability that pCTQL takes the tutor's nominal action."""
    return 1.0 - omega / (1.0 - eps_c)


def check_omega(omega, eps_c: float) -> float:
    hi = 1.0 - eps_c
    check(0.0 <= number("omega", omega) <= hi, "omega", omega, f"a number in [0, 1 - eps_c] = [0, {hi:g}]")
    return float(omega)


@dataclass(frozen=True)
class Reward:
    """``distance`` (r^a): d(x_prev) - d(x) + prize if ||x|| < prize_radius, d = theta^2 + w theta_dot^2.
    ``gym`` (r^g): -(theta^2 + w theta_dot^2 + torque_weight u^2) at the new state x_{k+1}
    (Gym evaluates its cost at the pre-step state; the paper's r^g is written at X_k, the new state)."""

    name: str = "distance"
    velocity_weight: float = 0.1
    torque_weight: float = 0.001
    prize: float = 5.0
    prize_radius: float = 0.05

    def __post_init__(self):
        check(self.name in REWARDS, "reward", self.name, f"one of {list(REWARDS)}")
        for name in ("velocity_weight", "torque_weight", "prize", "prize_radius"):
            number(f"reward.{name}", getattr(self, name))

    def identity(self) -> dict:
        if self.name == "distance":
            return {"name": self.name, "velocity_weight": self.velocity_weight, "prize": self.prize,
                    "prize_radius": self.prize_radius}
        return {"name": self.name, "velocity_weight": self.velocity_weight,
                "torque_weight": self.torque_weight}


@dataclass(frozen=True, eq=False)
class Setup:
    """Everything that determines a session's numbers, validated."""

    agent: str = "pctql"
    omega: float = 0.01
    reward: Reward = field(default_factory=Reward)
    plant: Pendulum = field(default_factory=Pendulum)
    grid: Grid = field(default_factory=Grid.paper)
    k: tuple[float, float] = (5.83, 1.83)
    eps_c: float = 0.03
    eps_rl: float = 0.03
    gamma: float = 0.97
    alpha_scale: float = 1000.0
    episodes: int = 10000
    steps: int = 400
    eta_fraction: float = 0.05
    n_minus: int = 300

    def __post_init__(self):
        check(self.agent in AGENTS, "agent", self.agent, f"one of {list(AGENTS)}")
        probability("tutor.eps_c", self.eps_c)
        probability("agent.eps_rl", self.eps_rl)
        if self.agent == "pctql":
            check_omega(self.omega, self.eps_c)
        check(0 < number("learning.gamma", self.gamma) <= 1, "learning.gamma", self.gamma, "a number in (0, 1]")
        positive("learning.alpha_scale", self.alpha_scale)
        integer("episodes", self.episodes)
        integer("steps", self.steps)
        check(integer("metrics.n_minus", self.n_minus, 0) < self.steps, "metrics.n_minus", self.n_minus,
              f"an integer in [0, steps) = [0, {self.steps})")
        positive("metrics.eta_fraction", self.eta_fraction)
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
    def label(self) -> str:
        if self.agent == "pctql":
            return f"pCTQL ω={self.omega:g}"
        return {"ql": "QL", "ctql": "CTQL"}[self.agent]


@dataclass
class Session:
    """What one session returns: per-episode arrays and the final Q-table (angle x velocity x action)."""

    j: np.ndarray
    tutor_fraction: np.ndarray
    goal: np.ndarray
    settling: np.ndarray
    q: np.ndarray


def session_rng(seed: int, session: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([seed, session]))


def train(setup: Setup, seed: int, session: int, episodes: int | None = None, first_episode: int = 0,
          q: np.ndarray | None = None, rng: np.random.Generator | None = None) -> Session:
    """One session. ``episodes``/``first_episode``/``q``/``rng`` let a caller run it in chunks (for a
    progress bar): chunks run in order with the same q and rng give the same bits as one call."""
    grid, p = setup.grid, setup.plant
    n = setup.episodes if episodes is None else episodes
    q = np.zeros((grid.shape[0] * grid.shape[1], grid.shape[2])) if q is None else q
    rng = session_rng(seed, session) if rng is None else rng
    out = Session(np.empty(n), np.empty(n), np.empty(n, dtype=np.bool_), np.empty(n, dtype=np.int64),
                  q.reshape(grid.shape))
    kernel.train_session(
        q, grid.angles, grid.angles_lut, grid.velocities, grid.velocities_lut, grid.actions,
        grid.actions_lut, kernel.AGENTS[setup.agent],
        kernel.REWARDS[setup.reward.name], p.integrator_code, p.m, p.l, p.g, p.dt, p.max_speed,
        p.max_torque, p.theta0, p.theta_dot0, setup.gamma, setup.alpha_scale, setup.eps_rl, setup.eps_c,
        setup.beta if setup.agent == "pctql" else 1.0, setup.k[0], setup.k[1],
        setup.reward.velocity_weight, setup.reward.torque_weight, setup.reward.prize,
        setup.reward.prize_radius, setup.eta, setup.n_minus, setup.steps, first_episode,
        rng, out.j, out.tutor_fraction, out.goal, out.settling)
    return out
