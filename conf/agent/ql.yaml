# Q-learning: the epsilon-greedy RL policy at every step
name: ql
eps_rl: 0.03
