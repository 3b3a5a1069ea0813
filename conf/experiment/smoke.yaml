# @package _global_
# A tiny grid for trying things out and for tests: seconds, not minutes.
sessions: 3
episodes: 60
steps: 80
metrics:
  n_minus: 60
robustness:
  setups: 20
grid:
  - {agent: ql, reward: distance}
  - {agent: ctql, reward: distance}
  - {agent: pctql, reward: distance, omega: 0.05}
  - {agent: ql, reward: gym}
  - {agent: pctql, reward: gym, omega: 0.05}
hydra:
  sweeper:
    params:
      cell: range(0,5)
