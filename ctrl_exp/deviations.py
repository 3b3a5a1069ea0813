"""Where ctrl-exp departs from the paper's text: the short form of docs/deviations.md (the reasons are there).
Shown in every report (those of the plants its store holds: ``for_plants``) and the README."""

PENDULUM_ONLY = ("Integrator:", "Linearised model:", "Reward r^g:", "Angle grid:")  # the paper's pendulum's own
CARTPOLE = ("The cart-pole (not in the paper; docs/model.md#cart-pole): gymnasium's CartPole-v1 (its dynamics, "
            "constants and termination), its +1-a-step reward (reward=gym) or a distance reward on the scaled state, "
            "an LQR tutor (tutor=cartpole_lqr) or a weak pole-only one; the paper's learners and schemes as on the "
            "pendulum.")

DEVIATIONS = [
    "Integrator: Gym's semi-implicit Euler (new velocity updates the angle), which the paper ran; the paper's "
    "wording (forward Euler) is env.integrator=euler. With forward Euler the paper's tutor alone swings the "
    "pendulum up from [pi, 0] within the paper's 400 steps (the tutor-alone table above: at this store's N).",
    "Linearised model: A = [[1, T], [3gT/(2l), 1]]; the paper prints A[0,1] = 1 + T and A[0,0] = 0 (a typo). "
    "K = [5.83, 1.83] is pole placement on the poles {0.975, 0.750} of this A.",
    "Reward r^g: -(theta^2 + 0.1 theta_dot^2 + 0.001 u^2) at the new state x_{k+1}; the paper drops the minus "
    "sign, and Gym itself evaluates the cost at the pre-step state.",
    "J_avg,t: the mean of J_e over episodes E_t ... E; the paper's factor 1/E_t is a typo.",
    "E_t: a session whose goal never holds 31 episodes in a row has no E_t; it is counted as censored, "
    "never replaced by a number.",
    "Learning rate: alpha_e = (1 + e/1000)^(-1/2) with e the 0-based episode (1.0 at the start, 0.30 at "
    "e = 10000; the paper says it starts at about 0.7).",
    "Angle grid: the 8 + 7 + 5 values of each half include -pi and pi, which are one cell: 38 angle cells.",
    "Randomness: one numpy Generator per session from SeedSequence([seed, session]), the same in every "
    "set-up (common random numbers); a uniform action is floor(u * n) of one uniform draw, n the number of "
    "actions (the pendulum's 25).",
    "Robustness: the 1000 Latin-hypercube set-ups (pyDOE2, or pyDOE3 with the same bits) are one fixed design "
    "shared by every set-up and session; theta0 in [-pi, pi], theta_dot0 in [-8, 8], m and l within +-5%.",
]


def for_plants(plants: set[str], tabular: bool = True) -> list[str]:
    """The deviations that apply to a store of these plants: the pendulum's own where it holds the pendulum, the
    cart-pole's line where it holds the cart-pole, the tabular learning rate where it holds a tabular learner (DQN's
    step size is Adam's), the rest always."""
    out = [d for d in DEVIATIONS if ("pendulum" in plants or not d.startswith(PENDULUM_ONLY))
           and (tabular or not d.startswith("Learning rate:"))]
    return out + [CARTPOLE] if "cartpole" in plants else out
