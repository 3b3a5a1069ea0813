# the cart-pole's tutor: discrete-time LQR on its linearisation at the top (docs/model.md#cart-pole); with
# gymnasium's two forces its nearest action is the sign of -K x
method: lqr
q: [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 10.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
r: 0.1
eps_c: 0.03
action: nearest
