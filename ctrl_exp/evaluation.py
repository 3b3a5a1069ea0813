"""Control evaluation after learning (docs/model.md#metrics, #robustness): greedy rollouts of the learned Q-table.

The nominal set-up starts from the learning initial state on the nominal plant; the robustness set-ups
are one Latin-hypercube design over theta0, theta_dot0, m and l, shared by every set-up and session so
that their comparison is paired. The design comes from pyDOE2 on Python < 3.12 and from pyDOE3, its
maintained fork, on 3.12+: the same ``lhs(..., random_state=seed)`` gives the same bits in both.
"""

from __future__ import annotations

import math
import sys
import warnings

import numpy as np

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
    unit = _lhs(4, n, seed)
    lo = np.array([plant.m * (1 - perturbation), plant.l * (1 - perturbation), -math.pi, -plant.max_speed])
    hi = np.array([plant.m * (1 + perturbation), plant.l * (1 + perturbation), math.pi, plant.max_speed])
    return lo + unit * (hi - lo)


def _lhs(factors: int, samples: int, seed: int) -> np.ndarray:
    """The classic random Latin hypercube of pyDOE2/pyDOE3, seeded through ``RandomState(seed)``.
    Imported here, not at module level: the libraries cost half a second and most commands never need them."""
    if sys.version_info < (3, 12):
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", "the imp module is deprecated", DeprecationWarning)
            import pyDOE2
        return pyDOE2.lhs(factors, samples=samples, random_state=seed)
    from pyDOE3 import lhs

    with warnings.catch_warnings():
        # pyDOE3's seed= draws from a Generator: another design. random_state= keeps pyDOE2's bits.
        warnings.filterwarnings("ignore", "Passing a seed or integer to random_state is deprecated",
                                DeprecationWarning)
        return lhs(factors, samples=samples, random_state=seed)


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


def tutor_competence(setup: Setup, setups: np.ndarray):
    """The tutor alone (its nominal action: no exploration, no learning) from each row of setups, as
    ``rollouts`` does for a learned policy: (k_g, e_g / x_max, goal). It depends on the set-up only, not
    on a session: one evaluation per set-up tells how good the tutor is on its own."""
    from .agents import kernel_parameters

    grid, p = setup.grid, setup.plant
    fp, _ = kernel_parameters(setup)
    n = setups.shape[0]
    k_g, e_g, goal = np.empty(n, dtype=np.int64), np.empty(n), np.empty(n, dtype=np.bool_)
    kernel.tutor_rollouts(grid.angles, grid.angles_lut, grid.velocities, grid.velocities_lut, grid.actions,
                          grid.actions_lut, fp, kernel.TUTORS[setup.tutor], p.integrator_code,
                          np.ascontiguousarray(setups, dtype=float), setup.steps, setup.eta, setup.n_minus,
                          k_g, e_g, goal)
    return k_g, e_g / p.x_max, goal
