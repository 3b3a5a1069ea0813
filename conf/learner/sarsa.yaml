# SARSA: target r + gamma Q(x', a'), a' the next action actually taken (RL's or the tutor's), chosen before the update
name: sarsa
