"""The plant as a gymnasium environment, to take ctrl-exp's pendulum to other RL libraries.

Needs gymnasium (``pip install ctrl-exp[gym]``). Observation: ``[theta, theta_dot]`` with theta wrapped
to [-pi, pi) (not Gym's cos/sin encoding: the paper's agents see the angle). Action: a torque
(``Box``), or with ``discrete=True`` an index into the paper's 25 torques. Reward: ``distance`` or
``gym`` as in the learning engine (docs/model.md#rewards). Episodes are truncated after ``steps`` steps.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np

from .agents import Reward
from .grid import Grid
from .plants.pendulum import Pendulum, wrap_angle


class CtrlPendulumEnv(gym.Env):
    metadata = {"render_modes": []}

    def __init__(self, plant: Pendulum | None = None, reward: str = "distance", steps: int = 400,
                 discrete: bool = False, grid: Grid | None = None):
        self.plant = plant or Pendulum()
        self.reward = Reward(reward)
        self.steps = steps
        self.actions = (grid or Grid.paper()).actions if discrete else None
        high = np.array([math.pi, self.plant.max_speed])
        self.observation_space = gym.spaces.Box(-high, high, dtype=np.float64)
        if discrete:
            self.action_space = gym.spaces.Discrete(len(self.actions))
        else:
            mt = self.plant.max_torque
            self.action_space = gym.spaces.Box(-mt, mt, shape=(1,), dtype=np.float64)
        self.state = (self.plant.theta0, self.plant.theta_dot0)
        self._k = 0

    def _obs(self):
        return np.array([wrap_angle(self.state[0]), self.state[1]])

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        options = options or {}
        self.state = (float(options.get("theta0", self.plant.theta0)),
                      float(options.get("theta_dot0", self.plant.theta_dot0)))
        self._k = 0
        return self._obs(), {}

    def step(self, action):
        u = float(self.actions[int(action)]) if self.actions is not None else float(np.asarray(action).ravel()[0])
        u = min(max(u, -self.plant.max_torque), self.plant.max_torque)
        old = self._obs()
        self.state = self.plant.step(*self.state, u)
        new = self._obs()
        rw = self.reward
        d_new = new[0] ** 2 + rw.velocity_weight * new[1] ** 2
        if rw.name == "distance":
            r = old[0] ** 2 + rw.velocity_weight * old[1] ** 2 - d_new
            r += rw.prize if math.hypot(*new) < rw.prize_radius else 0.0
        else:
            r = -(d_new + rw.torque_weight * u * u)
        self._k += 1
        return new, float(r), False, self._k >= self.steps, {}
