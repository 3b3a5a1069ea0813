# A tutor that helps only near the goal: the linear feedback -K x within switch_angle of the top, no torque elsewhere
method: near_top
inner: gain
k: [5.83, 1.83]
switch_angle: 0.5
eps_c: 0.03
action: nearest      # nearest: the grid torque nearest to v(x); continuous: v(x) saturated is applied, its nearest index credited
