# r^a = d(x_prev) - d(x) + prize * [||x|| < prize_radius], d = theta^2 + velocity_weight * theta_dot^2
name: distance
velocity_weight: 0.1
prize: 5.0
prize_radius: 0.05
