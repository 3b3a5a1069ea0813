"""The components' names and their integer codes in the compiled kernel: one registry each.

Plain Python, so that what only validates or composes a configuration (the preflight, a stored set-up, --help)
never imports numba; ``kernel.py`` branches on these codes (and re-exports the dicts).
"""

REWARDS = {"distance": 0, "gym": 1}
# the tutoring schemes, by the paper's names: never the tutor (QL), where max Q <= 0 (CTQL), with 1 - beta (pCTQL)
AGENTS = {"ql": 0, "ctql": 1, "pctql": 2}
LEARNERS = {"q": 0, "sarsa": 1, "expected_sarsa": 2, "dqn": 3}  # dqn: not the kernel's (dqn_train.py, JAX)
TUTORS = {"linear": 0, "energy": 1, "near_top": 2}  # near_top: -K x within switch_angle of the top, 0 elsewhere
PLANTS = {"pendulum": 0, "cartpole": 1}
MAX_DIMS = 4  # state variables a plant may have: the kernel carries s0..s3 (unused ones stay 0)
