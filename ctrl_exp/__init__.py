"""ctrl-exp: Control-Tutored Q-learning (CTQL, pCTQL) on the inverted pendulum, reproduced and extended."""

__version__ = "0.1.0"
