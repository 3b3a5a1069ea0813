# @package _global_
# CTQL with the gym reward (docs/model.md#rewards): max Q never exceeds 0, so CTQL never leaves the tutor.
defaults:
  - override /agent: ctql
  - override /reward: gym
