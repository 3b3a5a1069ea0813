# @package _global_
# Control-tutored deep Q-learning on the cart-pole (docs/dqn.md): DQN alone, CT-DQN and pCT-DQN (omega = 0.05,
# 0.2) tutored by the LQR tutor (it balances the cart-pole alone) or the pole-only tutor (it cannot keep the cart
# on the track), gymnasium's +1-per-step reward. 12 jobs, 7 distinct set-ups.
#   python -m ctrl_exp -m experiment=ctdqn_cartpole results_dir=outputs/store/ctdqn_cartpole
defaults:
  - override /env: cartpole
  - override /learner: dqn
  - override /reward: gym
sessions: 10
episodes: 100
steps: 500            # gymnasium's CartPole-v1 truncates at 500 steps; a terminated episode's other steps idle
learning:
  gamma: 0.99         # survival rewards pay off over hundreds of steps
robustness:
  setups: 200
hydra:
  sweeper:
    params:
      agent: ql,ctql,pctql
      omega: 0.05,0.2
      tutor: cartpole_lqr,cartpole_pole_only
