# CTQL: the RL policy where max_u Q(x, u) > 0, the tutor elsewhere
name: ctql
eps_rl: 0.03
state_threshold: 0.0  # the RL policy where max_u Q(x, u) > this (the paper: 0)
