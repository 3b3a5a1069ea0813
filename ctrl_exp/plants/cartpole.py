"""The cart-pole: gymnasium's ``CartPole-v1``, bit for bit (docs/model.md#cart-pole).

State ``x = [x, x_dot, theta, theta_dot]``: the cart's position [m] (0 = centre of the track) and velocity
[m/s], the pole's angle from upright [rad] (positive: leaning towards +x) and its angular velocity [rad/s].
Action: a force on the cart [N], clipped to ``[-force_mag, force_mag]``; gymnasium's two actions are the
two ends, +-10 N (the default action grid), a finer force grid is a configuration option.
An episode terminates when ``|x| > x_threshold`` (2.4 m) or ``|theta| > theta_threshold`` (12 degrees).

Dynamics (gymnasium's, with T = tau, M = masscart + masspole, ``length`` the pole's half-length):
``temp = (u + masspole length theta_dot^2 sin theta) / M``
``theta_acc = (g sin theta - cos theta temp) / (length (4/3 - masspole cos^2 theta / M))``
``x_acc = temp - masspole length theta_acc cos theta / M``
then Euler: ``x' = x + T x_dot``, ``x_dot' = x_dot + T x_acc``, ``theta' = theta + T theta_dot``,
``theta_dot' = theta_dot + T theta_acc``. The compiled step is ``kernel.cartpole_step``, the only definition:
``CartPole.step`` calls it.

Distances (the goal set, the prize, the distance reward) are measured in coordinates scaled by their
bounds, ``z = [x / x_threshold, x_dot / x_dot_scale, theta / theta_threshold, theta_dot / theta_dot_scale]``,
so that metres and radians add up: ``||x|| = ||z||`` and x_max = ||[1, 1, 1, 1]|| = 2.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ..errors import as_declared, check
from ..spec import checked, declared, plant_fields

RANGES = {"gravity": (1e-3, 1e3), "masscart": (1e-3, 1e3), "masspole": (1e-4, 1e3), "length": (1e-3, 1e2),
          "force_mag": (1e-3, 1e4), "tau": (1e-4, 1.0), "x_threshold": (1e-2, 1e3),
          "theta_threshold": (1e-3, math.pi / 2), "x_dot_scale": (1e-3, 1e3), "theta_dot_scale": (1e-3, 1e3)}
# the robustness design's initial states: a box well inside the termination bounds
DESIGN_BOX = {"x0": (-1.0, 1.0), "x_dot0": (-0.5, 0.5), "theta0": (-0.1, 0.1), "theta_dot0": (-0.5, 0.5)}


@dataclass(frozen=True)
@plant_fields
class CartPole:
    """Physical constants, bounds and the learning episodes' initial state (``env=cartpole``).

    gravity [m/s^2], masscart and masspole [kg], length: the pole's half-length [m], force_mag: the force bound
    [N], tau: sampling time [s]; x_threshold [m], theta_threshold [rad]: termination bounds; x_dot_scale [m/s],
    theta_dot_scale [rad/s]: the velocities' scales in distances; x0, x_dot0, theta0, theta_dot0: initial state.
    """

    name: ClassVar[str] = "cartpole"
    state: ClassVar[tuple] = ("x", "x_dot", "theta", "theta_dot")
    grid_names: ClassVar[tuple] = ("x", "x_dot", "theta", "theta_dot")
    circular: ClassVar[bool] = False
    labels: ClassVar[dict] = {"x": "x [m]", "x_dot": r"$\dot{x}$ [m/s]", "theta": r"$\theta$ [rad]",
                              "theta_dot": r"$\dot{\theta}$ [rad/s]", "u": "u [N]"}
    action: ClassVar[str] = "force u [N]"
    rewards: ClassVar[tuple] = ("distance", "gym")
    gym_reward_weights: ClassVar[tuple] = ()  # its gym reward is +1 per step
    tutors: ClassVar[tuple] = ("linear",)
    action_bound_key: ClassVar[str] = "force_mag"  # the field that bounds an action (clipped to it)
    perturbed: ClassVar[tuple] = ("masspole", "length")
    design_names: ClassVar[tuple] = ("masspole", "length", "x0", "x_dot0", "theta0", "theta_dot0")

    gravity: float = declared("gravity", "m/s^2")
    masscart: float = declared("cart mass", "kg")
    masspole: float = declared("pole mass", "kg")
    length: float = declared("half the pole's length", "m")
    force_mag: float = declared("|u| <= force_mag", "N")
    tau: float = declared("sampling time", "s")
    x_threshold: float = declared("an episode ends at |x| > this", "m")
    theta_threshold: float = declared("an episode ends at |theta| > this (12 degrees)", "rad")
    x_dot_scale: float = declared("distances scale x_dot by this", "m/s")
    theta_dot_scale: float = declared("distances scale theta_dot by this", "rad/s")
    x0: float = declared("initial cart position of every learning episode", "m")
    x_dot0: float = declared("initial cart velocity", "m/s")
    theta0: float = declared("initial pole angle", "rad")
    theta_dot0: float = declared("initial pole angular velocity", "rad/s")

    def __post_init__(self):
        as_declared(self)  # 1 and 1.0 are one value
        for f in dataclasses.fields(self):  # each as spec.py declares it (its range: RANGES above)
            checked(f"env.{f.name}", getattr(self, f.name), ("env=cartpole",))
        check(abs(self.x0) <= self.x_threshold and abs(self.theta0) <= self.theta_threshold, "env.x0/theta0",
              [self.x0, self.theta0], "an initial state inside the termination bounds")

    @property
    def integrator(self) -> str:
        return "euler"  # gymnasium's kinematics_integrator

    @property
    def initial(self) -> tuple[float, ...]:
        return (self.x0, self.x_dot0, self.theta0, self.theta_dot0)

    @property
    def action_bound(self) -> float:
        return getattr(self, self.action_bound_key)

    @property
    def x_max(self) -> float:
        return 2.0  # ||[1, 1, 1, 1]|| in the scaled coordinates

    def kernel_params(self) -> dict:
        return {n: getattr(self, n) for n in RANGES}

    def default_grid(self) -> dict[str, np.ndarray]:
        """Non-uniform, finest near the upright centre: 4 x 4 x 8 x 5 = 640 cells (nearest-value cells with
        edges at x = 0, +-1.05 m; x_dot = 0, +-0.625 m/s; theta = 0, +-0.9, +-3, +-6.75 degrees; theta_dot =
        +-0.25, +-1.125 rad/s); actions: gymnasium's two forces. Measured: Q-learning with gymnasium's reward
        keeps the pole up for most of the 500 steps after 20000 episodes (docs/findings.md)."""
        deg = math.pi / 180
        return {"x": np.array([-1.6, -0.5, 0.5, 1.6]), "x_dot": np.array([-1.0, -0.25, 0.25, 1.0]),
                "theta": np.array([-9.0, -4.5, -1.5, -0.3, 0.3, 1.5, 4.5, 9.0]) * deg,
                "theta_dot": np.array([-1.75, -0.5, 0.0, 0.5, 1.75]),
                "actions": np.array([-self.force_mag, self.force_mag])}

    def linearised(self) -> tuple[np.ndarray, np.ndarray]:
        """The Euler discretisation of the dynamics linearised at the upright rest state (x_{k+1} = A x_k +
        B u_k): theta_acc = (g theta - u / M) / den, x_acc = u / M - masspole length theta_acc / M, with den =
        length (4/3 - masspole / M)."""
        mass = self.masscart + self.masspole
        den = self.length * (4.0 / 3.0 - self.masspole / mass)
        th_th, th_u = self.gravity / den, -1.0 / (mass * den)
        x_th, x_u = -self.masspole * self.length * th_th / mass, 1.0 / mass - self.masspole * self.length * th_u / mass
        t = self.tau
        a = np.eye(4) + t * np.array([[0, 1, 0, 0], [0, 0, x_th, 0], [0, 0, 0, 1], [0, 0, th_th, 0]], dtype=float)
        b = t * np.array([[0.0], [x_u], [0.0], [th_u]])
        return a, b

    def design_bounds(self, perturbation: float) -> tuple[np.ndarray, np.ndarray]:
        """masspole and length within +-perturbation, the initial state in DESIGN_BOX."""
        lo = [self.masspole * (1 - perturbation), self.length * (1 - perturbation)]
        hi = [self.masspole * (1 + perturbation), self.length * (1 + perturbation)]
        return (np.array(lo + [b[0] for b in DESIGN_BOX.values()]),
                np.array(hi + [b[1] for b in DESIGN_BOX.values()]))

    def nominal_row(self) -> list[float]:
        return [self.masspole, self.length, *self.initial]

    def describe(self) -> str:
        return (f"cart {self.masscart:g} kg, pole {self.masspole:g} kg, half-length {self.length:g} m, "
                f"g = {self.gravity:g} m/s², T = {self.tau:g} s, |u| ≤ {self.force_mag:g} N, terminates at "
                f"|x| > {self.x_threshold:g} m or |θ| > {math.degrees(self.theta_threshold):.3g}°, "
                f"x0 = [{', '.join(f'{v:g}' for v in self.initial)}]")

    def _compiled(self):
        from .. import kernel

        return kernel, tuple(map(float, kernel.pack_plant(self.name, self.kernel_params())))

    def step(self, x: float, x_dot: float, theta: float, theta_dot: float, u: float) -> tuple[float, ...]:
        """One sampling period: the compiled step itself."""
        kernel, params = self._compiled()
        return kernel.cartpole_step(params, float(x), float(x_dot), float(theta), float(theta_dot), float(u))

    def terminated(self, x: float, theta: float) -> bool:
        """|x| > x_threshold or |theta| > theta_threshold: the compiled test itself."""
        kernel, params = self._compiled()
        return bool(kernel.terminal(kernel.PLANTS[self.name], params, float(x), 0.0, float(theta), 0.0))
