"""The plant: Gym's inverted pendulum (``Pendulum-v1``), docs/model.md#plant.

State ``x = [theta, theta_dot]``: angle in rad (0 = upright, kept unwrapped internally as Gym does,
wrapped to [-pi, pi) wherever it is observed) and angular velocity in rad/s, clipped to
``[-max_speed, max_speed]``. Action: a torque in N m, clipped to ``[-max_torque, max_torque]``.

Dynamics, with ``T = dt``:
``theta_dot' = clip(theta_dot + (3 g / (2 l) sin(theta) + 3 / (m l^2) u) T)``
``theta' = theta + T theta_dot'`` (``semi_implicit``, Gym's) or ``theta + T theta_dot`` (``euler``,
the paper's wording). Gym's integrator is the default because it is what the paper ran.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .errors import check, number, positive

INTEGRATORS = {"semi_implicit": 0, "euler": 1}
# physically meaningful ranges (docs/model.md#plant): outside them the dynamics overflow or are not a pendulum
RANGES = {"m": (1e-3, 1e3), "l": (1e-2, 1e2), "g": (1e-3, 1e3), "dt": (1e-4, 1.0), "max_speed": (1e-3, 1e3),
          "max_torque": (1e-3, 1e4)}


def wrap_angle(theta: float) -> float:
    """Angle in [-pi, pi) (Gym's ``angle_normalize``)."""
    return ((theta + math.pi) % (2 * math.pi)) - math.pi


@dataclass(frozen=True)
class Pendulum:
    """Physical constants and bounds; every field is configuration (``env`` group).

    m: mass [kg]; l: rod length [m]; g: gravity [m/s^2]; dt: sampling time T [s];
    max_speed: velocity bound [rad/s]; max_torque: torque bound [N m];
    theta0, theta_dot0: initial state of every learning episode; integrator: see module doc.
    """

    m: float = 1.0
    l: float = 1.0
    g: float = 10.0
    dt: float = 0.05
    max_speed: float = 8.0
    max_torque: float = 2.0
    theta0: float = math.pi
    theta_dot0: float = 0.0
    integrator: str = "semi_implicit"

    def __post_init__(self):
        for name, (lo, hi) in RANGES.items():
            value = positive(f"env.{name}", getattr(self, name))
            check(lo <= value <= hi, f"env.{name}", value, f"a number in [{lo:g}, {hi:g}]")
        for name in ("theta0", "theta_dot0"):
            number(f"env.{name}", getattr(self, name))
        check(self.integrator in INTEGRATORS, "env.integrator", self.integrator,
              f"one of {sorted(INTEGRATORS)}")

    @property
    def inertia(self) -> float:
        return self.m * self.l**2 / 3

    @property
    def integrator_code(self) -> int:
        return INTEGRATORS[self.integrator]

    @property
    def x_max(self) -> float:
        """Norm of the largest state, ||[pi, max_speed]|| (docs/model.md#metrics)."""
        return math.hypot(math.pi, self.max_speed)

    def step(self, theta: float, theta_dot: float, u: float) -> tuple[float, float]:
        """One sampling period; plain Python, mirrored operation for operation by the kernel."""
        u = min(max(u, -self.max_torque), self.max_torque)
        new_theta_dot = theta_dot + (3 * self.g / (2 * self.l) * math.sin(theta)
                                     + 3.0 / (self.m * self.l**2) * u) * self.dt
        new_theta_dot = min(max(new_theta_dot, -self.max_speed), self.max_speed)
        if self.integrator == "semi_implicit":
            return theta + new_theta_dot * self.dt, new_theta_dot
        return theta + theta_dot * self.dt, new_theta_dot
