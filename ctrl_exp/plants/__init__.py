"""The plants, one module each, found through this registry (docs/model.md#plant, #cart-pole).

A plant class owns its state's names and units, its grid's names and default values, its initial state,
its bounds and x_max, its linearisation for the tutor's synthesis, the robustness design's box, the rewards and
tutors it offers; its compiled dynamics (step, observation, termination, distances) are in ``kernel.py``
under its kernel code ``kernel.PLANTS[name]``.
"""

from __future__ import annotations

from .cartpole import CartPole
from .pendulum import Pendulum

PLANTS = {"pendulum": Pendulum, "cartpole": CartPole}
