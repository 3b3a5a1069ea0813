# @package _global_
# The paper's grid (docs/model.md#sizes): 13 set-ups x S = 10 sessions x E = 10000 episodes x N = 400 steps.
#   python -m ctrl_exp -m experiment=paper   (the launcher spreads the 13 set-ups over the cores)
#   python -m ctrl_exp experiment=paper      (one process runs them all, sessions over the cores)
grid:
  - {agent: ql, reward: distance}
  - {agent: ctql, reward: distance}
  - {agent: pctql, reward: distance, omega: 0.001}
  - {agent: pctql, reward: distance, omega: 0.005}
  - {agent: pctql, reward: distance, omega: 0.01}
  - {agent: pctql, reward: distance, omega: 0.05}
  - {agent: pctql, reward: distance, omega: 0.1}
  - {agent: ql, reward: gym}
  - {agent: pctql, reward: gym, omega: 0.001}
  - {agent: pctql, reward: gym, omega: 0.005}
  - {agent: pctql, reward: gym, omega: 0.01}
  - {agent: pctql, reward: gym, omega: 0.05}
  - {agent: pctql, reward: gym, omega: 0.1}
hydra:
  sweeper:
    params:
      cell: range(0,13)
