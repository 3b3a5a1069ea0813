# a deliberately weak cart-pole tutor: it balances the pole (K acts on theta and theta_dot only) but ignores
# the cart, which drifts until |x| > 2.4 m ends the episode: it cannot do the job alone
method: gain
k: [0.0, 0.0, -30.0, -4.0]
eps_c: 0.03
action: nearest
