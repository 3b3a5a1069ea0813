"""A plain pure-Python reference of one learning session, read top to bottom.

It shares no code with the compiled kernel (only the grid values and the plants' constants as data), and it
draws its random numbers the same documented way: rng.random() for each decision, floor(u * n) for a uniform
action. Both plants' dynamics are written here again, from gymnasium's definitions.
"""

import math


def wrap(theta):
    return ((theta + math.pi) % (2 * math.pi)) - math.pi


def nearest(values, x):
    best = 0
    for i in range(1, len(values)):
        if abs(values[i] - x) < abs(values[best] - x):
            best = i
    return best


def argmax(row):
    return max(range(len(row)), key=lambda a: (row[a], -a))


# ---- the plants ---------------------------------------------------------------------------------------------
def is_pendulum(setup):
    return setup.plant.name == "pendulum"


def observe(setup, state):
    return (wrap(state[0]), state[1]) if is_pendulum(setup) else tuple(state)


def cell(setup, state):
    """A tuple of indices, one per state variable (the pendulum's angle: pi is -pi)."""
    out = []
    for d, (values, x) in enumerate(zip(setup.grid.dims.values(), observe(setup, state))):
        i = nearest(list(values), x)
        if d == 0 and is_pendulum(setup) and i == len(values) - 1:
            i = 0
        out.append(i)
    return tuple(out)


def plant_step(setup, state, u, p=None):
    p = p or setup.plant
    if is_pendulum(setup):  # Gym's pendulum
        theta, theta_dot = state
        uc = min(max(u, -p.max_torque), p.max_torque)
        new_theta_dot = theta_dot + (3 * p.g / (2 * p.l) * math.sin(theta) + 3.0 / (p.m * p.l**2) * uc) * p.dt
        new_theta_dot = min(max(new_theta_dot, -p.max_speed), p.max_speed)
        if p.integrator == "semi_implicit":
            return (theta + new_theta_dot * p.dt, new_theta_dot)
        return (theta + theta_dot * p.dt, new_theta_dot)
    # gymnasium's CartPole-v1 with a force u
    x, x_dot, theta, theta_dot = state
    force = min(max(u, -p.force_mag), p.force_mag)
    total_mass = p.masspole + p.masscart
    polemass_length = p.masspole * p.length
    c, s = math.cos(theta), math.sin(theta)
    temp = (force + polemass_length * (theta_dot * theta_dot) * s) / total_mass
    thetaacc = (p.gravity * s - c * temp) / (p.length * (4.0 / 3.0 - p.masspole * (c * c) / total_mass))
    xacc = temp - polemass_length * thetaacc * c / total_mass
    return (x + p.tau * x_dot, x_dot + p.tau * xacc, theta + p.tau * theta_dot, theta_dot + p.tau * thetaacc)


def terminal(setup, state, p=None):
    p = p or setup.plant
    if is_pendulum(setup):
        return False
    return abs(state[0]) > p.x_threshold or abs(state[2]) > p.theta_threshold


def scaled(setup, obs):
    p = setup.plant
    return (obs[0] / p.x_threshold, obs[1] / p.x_dot_scale, obs[2] / p.theta_threshold, obs[3] / p.theta_dot_scale)


def norm(setup, obs):
    z = obs if is_pendulum(setup) else scaled(setup, obs)
    total = 0.0
    for v in z:
        total += v * v
    return math.sqrt(total)


def distance(setup, obs):
    w = setup.reward.velocity_weight
    if is_pendulum(setup):
        return obs[0] * obs[0] + w * obs[1] * obs[1]
    z = scaled(setup, obs)
    return z[0] * z[0] + w * z[1] * z[1] + z[2] * z[2] + w * z[3] * z[3]


def x_max(setup):
    return math.hypot(math.pi, setup.plant.max_speed) if is_pendulum(setup) else 2.0


# ---- the tutor --------------------------------------------------------------------------------------------------
def tutor_torque(setup, theta, theta_dot, obs=None):
    """The tutor's continuous action (linear, or the pendulum's energy pumping far from the top); obs: the
    observed state when it is not the pendulum's (theta, theta_dot)."""
    if obs is not None and len(obs) == 4:
        k = setup.k
        return -(k[0] * obs[0] + k[1] * obs[1] + k[2] * obs[2] + k[3] * obs[3])
    w = wrap(theta)
    if setup.tutor == "linear" or abs(w) <= setup.switch_angle:
        return -(setup.k[0] * w + setup.k[1] * theta_dot)
    if setup.tutor == "near_top":
        return 0.0
    m, l, g = setup.believed
    upright = m * g * l / 2
    energy = 0.5 * (m * l * l / 3) * theta_dot * theta_dot + m * g * l / 2 * math.cos(w)
    short = upright - energy
    u_max = setup.plant.max_torque
    if setup.pump_gain:
        return min(max(setup.pump_gain * short * theta_dot, -u_max), u_max)
    return u_max if short * theta_dot >= 0 else -u_max


def tutor_action(setup, state):
    obs = observe(setup, state)
    return tutor_torque(setup, state[0], state[1], obs if not is_pendulum(setup) else None)


# ---- one session ----------------------------------------------------------------------------------------------
def session(setup, rng):
    p = setup.plant
    actions = list(setup.grid.actions)
    bound = p.max_torque if is_pendulum(setup) else p.force_mag
    n_a = len(actions)
    q = {}

    def row(s):
        return q.setdefault(s, [float(setup.q_init)] * n_a)

    beta = 1.0 - setup.omega / (1.0 - setup.eps_c)
    eta = setup.eta_fraction * x_max(setup)

    def behaviour(s, state):
        """(action, by the tutor?) with the documented draws."""
        if setup.agent == "ql":
            tutor = False
        elif setup.agent == "ctql":
            tutor = not max(row(s)) > setup.state_threshold
        else:
            tutor = not rng.random() < beta
        eps = setup.eps_c if tutor else setup.eps_rl
        if rng.random() < eps:
            a = int(rng.random() * n_a)
            return a, tutor, actions[a]
        if tutor:
            v = tutor_action(setup, state)
            a = nearest(actions, v)
            if setup.tutor_action == "continuous":
                return a, True, min(max(v, -bound), bound)
            return a, True, actions[a]
        a = argmax(row(s))
        return a, False, actions[a]

    episodes = []
    for e in range(setup.episodes):
        alpha = (1.0 + e / setup.alpha_scale) ** -0.5
        state = tuple(p.initial)
        states = [observe(setup, state)]
        total, tutor_steps, steps, ended = 0.0, 0, 0, False
        if setup.learner == "sarsa":
            a, tutor, u = behaviour(cell(setup, state), state)
        for _ in range(setup.steps):
            s = cell(setup, state)
            if setup.learner != "sarsa":
                a, tutor, u = behaviour(s, state)
            tutor_steps += tutor
            steps += 1
            old = observe(setup, state)
            state = plant_step(setup, state, u)
            obs = observe(setup, state)
            states.append(obs)
            ended = terminal(setup, state)
            rw = setup.reward
            if rw.name == "distance":
                r = distance(setup, old) - distance(setup, obs)
                if norm(setup, obs) < rw.prize_radius:
                    r += rw.prize
            elif is_pendulum(setup):
                r = -(obs[0] * obs[0] + rw.velocity_weight * obs[1] * obs[1] + rw.torque_weight * u * u)
            else:
                r = 1.0
            s2 = cell(setup, state)
            if ended:
                target = r
            elif setup.learner == "q":
                target = r + setup.gamma * max(row(s2))
            elif setup.learner == "sarsa":
                a2, tutor2, u2 = behaviour(s2, state)
                target = r + setup.gamma * row(s2)[a2]
            else:  # expected SARSA under the epsilon-greedy RL policy
                target = r + setup.gamma * ((1.0 - setup.eps_rl) * max(row(s2))
                                            + setup.eps_rl * (sum(row(s2)) / n_a))
            row(s)[a] = (1.0 - alpha) * row(s)[a] + alpha * target
            total += r
            if ended:
                break
            if setup.learner == "sarsa":
                a, tutor, u = a2, tutor2, u2
        # goal condition: some k_bar <= n_minus after which every state stays within eta (never after an end)
        k_bar = len(states)
        while k_bar > 0 and norm(setup, states[k_bar - 1]) <= eta:
            k_bar -= 1
        goal = k_bar <= setup.n_minus and not ended
        episodes.append((total, tutor_steps / steps, goal, k_bar if goal else -1))
    return episodes, q

