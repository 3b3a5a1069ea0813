# Q-learning (the paper's): target r + gamma max_u Q(x', u)
name: q
