# @package _global_
# A small grid for newcomers and tests: seconds, not minutes, yet long enough for QL to learn a little.
sessions: 3
episodes: 1500
steps: 400
robustness:
  setups: 100
grid:
  - {agent: ql, reward: distance}
  - {agent: ctql, reward: distance}
  - {agent: pctql, reward: distance, omega: 0.01}
  - {agent: ql, reward: gym}
  - {agent: pctql, reward: gym, omega: 0.01}
hydra:
  sweeper:
    params:
      cell: range(0,5)
