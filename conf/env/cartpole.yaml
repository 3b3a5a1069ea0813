# gymnasium's CartPole-v1 (docs/model.md#cart-pole): its constants, Euler kinematics and termination
# (|x| > 2.4 m or |theta| > 12 degrees). Picking this plant also picks its LQR tutor and grid.
defaults:
  - override /tutor@_global_.tutor: cartpole_lqr
  - override /metrics@_global_.metrics: cartpole
name: cartpole
gravity: 9.8
masscart: 1.0
masspole: 0.1
length: 0.5            # half the pole's length [m]
force_mag: 10.0        # |u| <= force_mag [N]
tau: 0.02              # sampling time [s]
x_threshold: 2.4       # terminates at |x| > this [m]
theta_threshold: 0.20943951023931953  # terminates at |theta| > this [rad] (12 degrees)
x_dot_scale: 2.0       # distances scale x_dot by this [m/s] (and x, theta by their thresholds)
theta_dot_scale: 3.0   # distances scale theta_dot by this [rad/s]
x0: 0.0                # initial state of every learning episode
x_dot0: 0.0
theta0: 0.05
theta_dot0: 0.0
