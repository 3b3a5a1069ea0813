# Gym's Pendulum-v1 (docs/model.md#plant); integrator: semi_implicit (Gym's, default) or euler (the paper's wording)
name: pendulum
m: 1.0
l: 1.0
g: 10.0
dt: 0.05
max_speed: 8.0
max_torque: 2.0
theta0: 3.141592653589793
theta_dot0: 0.0
integrator: semi_implicit
