# @package _global_
# Control-tutored deep Q-learning on the pendulum (docs/dqn.md): DQN alone, CT-DQN (the tutor where
# max_u Q(x, u) <= 0) and pCT-DQN (the tutor with probability omega = 0.05, 0.2), tutored by the paper's
# linear K (it cannot swing the pendulum up alone) or the energy-pumping tutor (it can), both rewards, Gym's
# integrator. 24 jobs, 14 distinct set-ups (DQN ignores the tutor and omega, CT-DQN omega): a few minutes here.
#   python -m ctrl_exp -m experiment=ctdqn results_dir=outputs/store/ctdqn
#   python -m ctrl_exp.report results_dir=outputs/store/ctdqn name=ctdqn
defaults:
  - override /learner: dqn
sessions: 10          # one block of sessions trained at once
episodes: 150
steps: 200            # Gym's Pendulum-v1 episode
metrics:
  n_minus: 150        # the goal: within eta from some step <= 150 of 200 on
robustness:
  setups: 200
hydra:
  sweeper:
    params:
      agent: ql,ctql,pctql
      omega: 0.05,0.2
      tutor: paper,energy
      reward: distance,gym
