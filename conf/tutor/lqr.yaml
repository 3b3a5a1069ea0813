# discrete-time LQR on the linearised model: minimise sum x'Qx + r u^2
method: lqr
q: [[1.0, 0.0], [0.0, 1.0]]
r: 1.0
eps_c: 0.03
action: nearest      # nearest: the grid torque nearest to v(x); continuous: v(x) saturated is applied, its nearest index credited
