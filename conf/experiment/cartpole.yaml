# @package _global_
# The second plant: gymnasium's CartPole-v1 with its +1-per-step reward (docs/model.md#cart-pole). Every learner
# alone (QL, SARSA, Expected SARSA) and tutored by the LQR tutor (CTQL, pCTQL at two omegas), the weak
# pole-only tutor (it cannot keep the cart on the track alone), and the distance reward.
# python -m ctrl_exp -m experiment=cartpole   (16 set-ups; 5 min 15 s on 2 cores shared with other work, docs/findings.md)
defaults:
  - override /env: cartpole
sessions: 5
episodes: 10000
steps: 500            # gymnasium's CartPole-v1 truncates at 500 steps
learning:
  gamma: 0.99         # survival rewards pay off over hundreds of steps
robustness:
  setups: 200
grid:
  - {agent: ql, reward: gym}
  - {agent: ctql, reward: gym}
  - {agent: pctql, reward: gym, omega: 0.01}
  - {agent: pctql, reward: gym, omega: 0.05}
  - {agent: ql, reward: gym, learner: sarsa}
  - {agent: ctql, reward: gym, learner: sarsa}
  - {agent: pctql, reward: gym, omega: 0.01, learner: sarsa}
  - {agent: pctql, reward: gym, omega: 0.05, learner: sarsa}
  - {agent: ql, reward: gym, learner: expected_sarsa}
  - {agent: ctql, reward: gym, learner: expected_sarsa}
  - {agent: pctql, reward: gym, omega: 0.01, learner: expected_sarsa}
  - {agent: pctql, reward: gym, omega: 0.05, learner: expected_sarsa}
  - {agent: ctql, reward: gym, tutor: cartpole_pole_only}
  - {agent: pctql, reward: gym, omega: 0.05, tutor: cartpole_pole_only}
  - {agent: ql, reward: distance}
  - {agent: pctql, reward: distance, omega: 0.05}
hydra:
  sweeper:
    params:
      cell: range(0,16)
