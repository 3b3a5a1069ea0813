# the goal set ||x|| <= eta and the settling horizon (docs/model.md#metrics)
eta_fraction: 0.05    # eta = eta_fraction * x_max
n_minus: 300          # the goal is reached when the state stays within eta from some k <= n_minus on
