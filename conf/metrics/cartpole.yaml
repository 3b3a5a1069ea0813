# the cart-pole's goal set (docs/model.md#cart-pole), in the scaled coordinates (x_max = 2): eta = 0.25 * 2 = 0.5,
# e.g. |x| <= 1.2 m or |theta| <= 6 degrees alone. With gymnasium's two forces (+-10 N) the LQR tutor chatters at
# ||x|| of 0.1 to 0.2 and a learned balancing policy at 0.15 (median) to 0.47 (max): a tighter eta would call
# every bang-bang controller a failure
eta_fraction: 0.25
n_minus: 300
