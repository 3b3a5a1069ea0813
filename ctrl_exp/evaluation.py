"""Control evaluation after learning (SPEC 6): greedy rollouts of the learned Q-table.

The nominal set-up starts from the learning initial state on the nominal plant; the robustness set-ups
are one Latin-hypercube design (pyDOE2) over theta0, theta_dot0, m and l, shared by every set-up and
session so that their comparison is paired.
"""

from __future__ import annotations

import math

import numpy as np
import pyDOE2

from . import kernel
from .agents import Setup
from .errors import check, integer, number


def check_perturbation(value) -> float:
    check(0 <= number("robustness.perturbation", value) < 1, "robustness.perturbation", value,
          "a fraction in [0, 1)")
    return float(value)


def robustness_design(n: int, seed: int, plant, perturbation: float = 0.05) -> np.ndarray:
    """n rows (m, l, theta0, theta_dot0): theta0 in [-pi, pi], theta_dot0 in [-max_speed, max_speed],
    m and l within +-perturbation of nominal. Depends only on its arguments."""
    integer("robustness.setups", n, 0)
    check_perturbation(perturbation)
    if n == 0:
        return np.empty((0, 4))
    unit = pyDOE2.lhs(4, samples=n, random_state=seed)
    lo = np.array([plant.m * (1 - perturbation), plant.l * (1 - perturbation), -math.pi, -plant.max_speed])
    hi = np.array([plant.m * (1 + perturbation), plant.l * (1 + perturbation), math.pi, plant.max_speed])
    return lo + unit * (hi - lo)


def nominal_setup(setup: Setup) -> np.ndarray:
    p = setup.plant
    return np.array([[p.m, p.l, p.theta0, p.theta_dot0]])


def rollouts(setup: Setup, q: np.ndarray, setups: np.ndarray, trajectory: bool = False):
    """Greedy rollouts from each row of setups. Returns (k_g, e_g / x_max, goal, trajectory or None);
    k_g is -1 and e_g NaN where the goal is not reached."""
    grid, p = setup.grid, setup.plant
    n = setups.shape[0]
    k_g, e_g, goal = np.empty(n, dtype=np.int64), np.empty(n), np.empty(n, dtype=np.bool_)
    traj = np.empty((setup.steps + 1, 3) if trajectory else (0, 3))
    kernel.greedy_rollouts(np.ascontiguousarray(q.reshape(-1, grid.shape[2])), grid.angles,
                           grid.angles_lut, grid.velocities, grid.velocities_lut, grid.actions,
                           np.ascontiguousarray(setups, dtype=float),
                           p.integrator_code, p.g, p.dt, p.max_speed, p.max_torque, setup.steps,
                           setup.eta, setup.n_minus, k_g, e_g, goal, traj)
    return k_g, e_g / p.x_max, goal, (traj if trajectory else None)
