# Energy-shaping swing-up (docs/model.md#tutor): far from the top the torque pumps the energy
# E = 1/2 (m l^2 / 3) theta_dot^2 + m g (l/2) cos(theta) towards the upright rest value m g l / 2
# (dE/dt = theta_dot u): u = max_torque * sign((E* - E) theta_dot) (bang-bang, pump_gain: null) or
# u = clip(pump_gain (E* - E) theta_dot); within switch_angle of the top, the linear feedback -K x.
method: energy
inner: gain          # how K is obtained: gain (k below), poles or lqr (with poles / q, r)
k: [5.83, 1.83]
switch_angle: 0.5    # rad, in (0, pi]
pump_gain: null      # null: bang-bang; a number > 0: proportional pumping (cannot start from rest: theta_dot = 0)
model:               # what the tutor believes; null = the plant's value (give a wrong one on purpose to study it)
  m: null
  l: null
  g: null
eps_c: 0.03
action: nearest      # nearest: the grid torque nearest to v(x); continuous: v(x) saturated is applied, its nearest index credited
