# The energy-shaping tutor built on a mis-specified model: it believes the rod 30% longer than it is
defaults:
  - energy
  - _self_
model:
  l: 1.3
