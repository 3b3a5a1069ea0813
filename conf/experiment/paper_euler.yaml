# @package _global_
# The paper's grid with the paper's wording of the integrator (forward Euler), where the tutor alone swings
# the pendulum up. Compare with experiment=paper (Gym's integrator, the default).
defaults:
  - paper

env:
  integrator: euler
