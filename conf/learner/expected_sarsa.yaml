# Expected SARSA: target r + gamma E[Q(x', a')] under the epsilon-greedy RL policy (agent.eps_rl)
name: expected_sarsa
