"""Deep Q-learning (``learner=dqn``): its settings, checked; plain Python, so that validating a set-up never imports
JAX. The training program is ``dqn_train.py`` (JAX, the optional extra ``pip install -e '.[deep]'``).

The network's defaults and why they were chosen: docs/dqn.md.
"""

from __future__ import annotations

import importlib.util
from dataclasses import dataclass

from .errors import ConfigError, as_declared, check, integer
from .spec import checked, default

BLOCK = 10  # sessions trained at once (dqn_train): the last block of a set-up is padded with sessions never stored


def _default(name: str, convert=None):
    """A hyper-parameter's default: conf/learner/dqn.yaml's (written once, there)."""
    return default(f"learner.{name}", ("learner=dqn",), convert)


def blocks(sessions: list[int]) -> list[list[int]]:
    """The sessions in blocks of at most BLOCK, as they are trained."""
    return [sessions[i:i + BLOCK] for i in range(0, len(sessions), BLOCK)]


@dataclass(frozen=True)
class DQN:
    """A DQN learner's hyper-parameters (conf/learner/dqn.yaml). The discount is learning.gamma, the final
    exploration agent.eps_rl, as for the tabular learners."""

    hidden: tuple[int, ...] = _default("hidden", tuple)  # the MLP's hidden layer sizes (ReLU)
    learning_rate: float = _default("learning_rate")  # Adam's step size
    buffer: int = _default("buffer")  # the replay buffer's capacity, in transitions (the oldest is overwritten)
    batch: int = _default("batch")  # transitions per update, drawn uniformly from the buffer
    train_every: int = _default("train_every")  # an update every this many steps
    learning_starts: int = _default("learning_starts")  # no update before this many steps of the session
    target_period: int = _default("target_period")  # steps between copies of the network into the target
    eps_start: float = _default("eps_start")  # the exploration at the first step, decaying linearly to agent.eps_rl
    eps_decay: float = _default("eps_decay")  # ... over this fraction of the session's steps
    max_grad_norm: float = _default("max_grad_norm")  # the gradient's global norm is clipped to this
    huber_delta: float = _default("huber_delta")  # the Huber loss's delta
    tau: float = _default("tau")  # the target's step towards the network every target_period steps (1: a copy)
    double: bool = _default("double")  # Double DQN: the target's action by the network, its value by the target

    def __post_init__(self):
        hidden = self.hidden  # a list: its own check
        check(isinstance(hidden, (list, tuple)) and 1 <= len(hidden) <= 8, "learner.hidden", _plain(hidden),
              "a list of 1 to 8 layer sizes, e.g. [64, 64]")
        for size in hidden:
            check(integer("learner.hidden", size, 1) <= 4096, "learner.hidden", _plain(hidden),
                  "layer sizes in [1, 4096]")
        object.__setattr__(self, "hidden", tuple(int(v) for v in hidden))
        as_declared(self)
        for name in KEYS:  # each as spec.py declares it; the buffer also holds a batch
            if name != "hidden":
                checked(f"learner.{name}", getattr(self, name))
        check(self.buffer >= self.batch, "learner.buffer", self.buffer,
              f"an integer >= learner.batch = {self.batch} (the buffer holds the transitions a batch is drawn from)")

    def sizes(self, plant, n_actions: int) -> tuple[int, ...]:
        """The network's layer sizes: its input (``n_features``), the hidden layers, one output per action."""
        return (n_features(plant), *self.hidden, n_actions)

    def parameters(self, plant, n_actions: int) -> int:
        """The network's weights and biases."""
        sizes = self.sizes(plant, n_actions)
        return sum((a + 1) * b for a, b in zip(sizes[:-1], sizes[1:]))

    def session_bytes(self, plant, n_actions: int) -> float:
        """What one session holds while it trains: the network, its target and Adam's two moments (float32), and
        the replay buffer (two observations, action, reward and the terminal flag per transition)."""
        return 4.0 * 4 * self.parameters(plant, n_actions) + self.buffer * (2 * 4.0 * n_features(plant) + 9)




# the learner's keys besides name (conf/learner/dqn.yaml; spec.py declares them)
KEYS = tuple(DQN.__dataclass_fields__)


def n_features(plant) -> int:
    """What the network sees: the pendulum's (cos theta, sin theta, theta_dot / max_speed), the cart-pole's four
    coordinates over their bounds (an angle whose ends are one, as cos and sin: one more input)."""
    return len(plant.state) + int(plant.circular)


def _plain(value):
    return list(value) if isinstance(value, tuple) else value


def check_installed() -> None:
    """learner=dqn needs JAX and optax (the extra ``deep``): one line saying how to install them, before anything
    runs."""
    missing = [m for m in ("jax", "optax") if importlib.util.find_spec(m) is None]
    if missing:
        raise ConfigError("learner", "dqn", "", message=(
            f"learner=dqn needs {' and '.join(missing)}, not installed: pip install -e '.[deep]' (JAX and optax, "
            "the deep learner's optional extra)"))
