# r^g = -(theta^2 + velocity_weight * theta_dot^2 + torque_weight * u^2) at the new state
name: gym
velocity_weight: 0.1
torque_weight: 0.001
