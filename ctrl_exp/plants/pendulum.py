"""The inverted pendulum: Gym's ``Pendulum-v1``, docs/model.md#plant.

State ``x = [theta, theta_dot]``: angle in rad (0 = upright, kept unwrapped internally as Gym does,
wrapped to [-pi, pi) wherever it is observed) and angular velocity in rad/s, clipped to
``[-max_speed, max_speed]``. Action: a torque in N m, clipped to ``[-max_torque, max_torque]``.
It never terminates; an episode is N steps.

Dynamics, with ``T = dt``:
``theta_dot' = clip(theta_dot + (3 g / (2 l) sin(theta) + 3 / (m l^2) u) T)``
``theta' = theta + T theta_dot'`` (``semi_implicit``, Gym's) or ``theta + T theta_dot`` (``euler``,
the paper's wording). Gym's integrator is the default because it is what the paper ran.
The compiled step is ``kernel.pendulum_step``; ``Pendulum.step`` mirrors it operation for operation (tested).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ..errors import as_declared
from ..spec import checked, declared, plant_fields

INTEGRATORS = {"semi_implicit": 0, "euler": 1}
# physically meaningful ranges (docs/model.md#plant): outside them the dynamics overflow or are not a pendulum
RANGES = {"m": (1e-3, 1e3), "l": (1e-2, 1e2), "g": (1e-3, 1e3), "dt": (1e-4, 1.0), "max_speed": (1e-3, 1e3),
          "max_torque": (1e-3, 1e4)}


def wrap_angle(theta: float) -> float:
    """Angle in [-pi, pi) (Gym's ``angle_normalize``)."""
    return ((theta + math.pi) % (2 * math.pi)) - math.pi


def _half_grid(breaks: list[float], counts: list[int]) -> np.ndarray:
    """Points from breaks[0] to breaks[-1]: counts[0] in [b0, b1], counts[i] in (b_i, b_i+1] after."""
    parts = [np.linspace(breaks[0], breaks[1], counts[0])]
    for lo, hi, n in zip(breaks[1:-1], breaks[2:], counts[1:]):
        parts.append(np.linspace(lo, hi, n + 1)[1:])
    return np.concatenate(parts)


def mirrored(negative_half: np.ndarray) -> np.ndarray:
    """The negative half (ending at 0) and its mirror image, 0 once."""
    return np.concatenate([negative_half, -negative_half[-2::-1]])


@dataclass(frozen=True)
@plant_fields
class Pendulum:
    """Physical constants and bounds; every field is configuration (``env`` group).

    m: mass [kg]; l: rod length [m]; g: gravity [m/s^2]; dt: sampling time T [s];
    max_speed: velocity bound [rad/s]; max_torque: torque bound [N m];
    theta0, theta_dot0: initial state of every learning episode; integrator: see module doc.
    """

    name: ClassVar[str] = "pendulum"
    state: ClassVar[tuple] = ("theta", "theta_dot")  # the store's trajectory columns
    grid_names: ClassVar[tuple] = ("angles", "velocities")  # discretization keys, one per state variable
    circular: ClassVar[bool] = True  # the angle's ends -pi and pi are one cell
    labels: ClassVar[dict] = {"theta": r"$\theta$ [rad]", "theta_dot": r"$\dot{\theta}$ [rad/s]",
                              "u": "u [N m]"}
    action: ClassVar[str] = "torque u [N m]"
    rewards: ClassVar[tuple] = ("distance", "gym")
    gym_reward_weights: ClassVar[tuple] = ("velocity_weight", "torque_weight")  # the keys its gym reward reads
    tutors: ClassVar[tuple] = ("linear", "energy", "near_top")
    action_bound_key: ClassVar[str] = "max_torque"  # the field that bounds an action (clipped to it)
    # the robustness design's rows: perturbed constants, then the initial state
    perturbed: ClassVar[tuple] = ("m", "l")
    design_names: ClassVar[tuple] = ("m", "l", "theta0", "theta_dot0")

    m: float = declared("mass", "kg")
    l: float = declared("rod length", "m")
    g: float = declared("gravity", "m/s^2")
    dt: float = declared("sampling time T", "s")
    max_speed: float = declared("velocity bound: theta_dot is clipped to it", "rad/s")
    max_torque: float = declared("torque bound: u is clipped to it", "N m")
    theta0: float = declared("initial angle of every learning episode (0 = upright)", "rad")
    theta_dot0: float = declared("initial angular velocity of every learning episode", "rad/s")
    integrator: str = declared("semi_implicit (Gym's: the angle steps with the new velocity) or euler (the paper's "
                               "wording)", choices=tuple(INTEGRATORS))

    def __post_init__(self):
        as_declared(self)  # 1 and 1.0 are one value
        for f in dataclasses.fields(self):  # each as spec.py declares it (its range: RANGES above, its choices)
            checked(f"env.{f.name}", getattr(self, f.name), ("env=pendulum",))

    @property
    def inertia(self) -> float:
        return self.m * self.l**2 / 3

    @property
    def integrator_code(self) -> int:
        return INTEGRATORS[self.integrator]

    @property
    def initial(self) -> tuple[float, ...]:
        return (self.theta0, self.theta_dot0)

    @property
    def action_bound(self) -> float:
        return getattr(self, self.action_bound_key)

    @property
    def x_max(self) -> float:
        """Norm of the largest state, ||[pi, max_speed]|| (docs/model.md#metrics)."""
        return math.hypot(math.pi, self.max_speed)

    def kernel_params(self) -> dict:
        return {"m": self.m, "l": self.l, "g": self.g, "dt": self.dt, "max_speed": self.max_speed,
                "max_torque": self.max_torque, "integrator": self.integrator_code}

    def default_grid(self) -> dict[str, np.ndarray]:
        """The paper's non-uniform grid (docs/model.md#grid): 38 angle cells, 37 velocities, 25 torques."""
        return {"angles": mirrored(_half_grid([-math.pi, -math.pi / 9, -math.pi / 36, 0.0], [8, 7, 5])),
                "velocities": mirrored(_half_grid([-8.0, -1.0, 0.0], [10, 9])),
                "actions": mirrored(_half_grid([-2.0, -0.2, 0.0], [9, 4]))}

    def linearised(self) -> tuple[np.ndarray, np.ndarray]:
        """The discretised linearisation at the top, ``A = [[1, T], [3 g T / (2 l), 1]]``, ``B = [[0], [T / I]]``
        (the paper prints A with a typo)."""
        a = np.array([[1.0, self.dt], [3 * self.g * self.dt / (2 * self.l), 1.0]])
        b = np.array([[0.0], [self.dt / self.inertia]])
        return a, b

    def design_bounds(self, perturbation: float) -> tuple[np.ndarray, np.ndarray]:
        """The robustness design's box: m and l within +-perturbation, theta0 in [-pi, pi], theta_dot0 in
        [-max_speed, max_speed]."""
        lo = np.array([self.m * (1 - perturbation), self.l * (1 - perturbation), -math.pi, -self.max_speed])
        hi = np.array([self.m * (1 + perturbation), self.l * (1 + perturbation), math.pi, self.max_speed])
        return lo, hi

    def nominal_row(self) -> list[float]:
        return [self.m, self.l, self.theta0, self.theta_dot0]

    def describe(self) -> str:
        """One line for the report."""
        return (f"m = {self.m:g} kg, l = {self.l:g} m, g = {self.g:g} m/s², T = {self.dt:g} s, "
                f"|u| ≤ {self.max_torque:g} N m, |θ̇| ≤ {self.max_speed:g} rad/s, "
                f"x0 = [{self.theta0:.4g}, {self.theta_dot0:g}], integrator {self.integrator}")

    def step(self, theta: float, theta_dot: float, u: float) -> tuple[float, float]:
        """One sampling period; plain Python, mirrored operation for operation by the kernel."""
        u = min(max(u, -self.max_torque), self.max_torque)
        new_theta_dot = theta_dot + (3 * self.g / (2 * self.l) * math.sin(theta)
                                     + 3.0 / (self.m * self.l**2) * u) * self.dt
        new_theta_dot = min(max(new_theta_dot, -self.max_speed), self.max_speed)
        if self.integrator == "semi_implicit":
            return theta + new_theta_dot * self.dt, new_theta_dot
        return theta + theta_dot * self.dt, new_theta_dot
