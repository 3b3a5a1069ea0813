# the paper's gain: v(x) = -K x with K = [5.83, 1.83]
method: gain
k: [5.83, 1.83]
eps_c: 0.03
action: nearest      # nearest: the grid torque nearest to v(x); continuous: v(x) saturated is applied, its nearest index credited
