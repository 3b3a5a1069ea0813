"""A plain pure-Python reference of one learning session, read top to bottom.

It shares no code with the compiled kernel (only the grid values as data), and it draws its random
numbers the same documented way: rng.random() for each decision, floor(u * n) for a uniform action.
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


def cell(angles, velocities, theta, theta_dot):
    i = nearest(angles, wrap(theta))
    if i == len(angles) - 1:  # pi is -pi
        i = 0
    return i, nearest(velocities, theta_dot)


def argmax(row):
    return max(range(len(row)), key=lambda a: (row[a], -a))


def tutor_torque(setup, theta, theta_dot):
    """The tutor's continuous torque (linear, or energy pumping far from the top)."""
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


def session(setup, rng):
    g_, p = setup.grid, setup.plant
    angles, velocities, actions = list(g_.angles), list(g_.velocities), list(g_.actions)
    n_a = len(actions)
    q = {}

    def row(s):
        return q.setdefault(s, [float(setup.q_init)] * n_a)

    beta = 1.0 - setup.omega / (1.0 - setup.eps_c)
    eta = setup.eta_fraction * math.hypot(math.pi, p.max_speed)

    def behaviour(s, theta, theta_dot):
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
            v = tutor_torque(setup, theta, theta_dot)
            a = nearest(actions, v)
            if setup.tutor_action == "continuous":
                return a, True, min(max(v, -p.max_torque), p.max_torque)
            return a, True, actions[a]
        a = argmax(row(s))
        return a, False, actions[a]

    episodes = []
    for e in range(setup.episodes):
        alpha = (1.0 + e / setup.alpha_scale) ** -0.5
        theta, theta_dot = p.theta0, p.theta_dot0
        states = [(wrap(theta), theta_dot)]
        total, tutor_steps = 0.0, 0
        if setup.learner == "sarsa":
            a, tutor, u = behaviour(cell(angles, velocities, theta, theta_dot), theta, theta_dot)
        for _ in range(setup.steps):
            s = cell(angles, velocities, theta, theta_dot)
            if setup.learner != "sarsa":
                a, tutor, u = behaviour(s, theta, theta_dot)
            tutor_steps += tutor
            # Gym's pendulum
            uc = min(max(u, -p.max_torque), p.max_torque)
            new_theta_dot = theta_dot + (3 * p.g / (2 * p.l) * math.sin(theta) + 3.0 / (p.m * p.l**2) * uc) * p.dt
            new_theta_dot = min(max(new_theta_dot, -p.max_speed), p.max_speed)
            if p.integrator == "semi_implicit":
                new_theta = theta + new_theta_dot * p.dt
            else:
                new_theta = theta + theta_dot * p.dt
            old_w, old_v = wrap(theta), theta_dot
            theta, theta_dot = new_theta, new_theta_dot
            w = wrap(theta)
            states.append((w, theta_dot))
            rw = setup.reward
            if rw.name == "distance":
                r = (old_w * old_w + rw.velocity_weight * old_v * old_v) - (
                    w * w + rw.velocity_weight * theta_dot * theta_dot)
                if math.sqrt(w * w + theta_dot * theta_dot) < rw.prize_radius:
                    r += rw.prize
            else:
                r = -(w * w + rw.velocity_weight * theta_dot * theta_dot + rw.torque_weight * u * u)
            s2 = cell(angles, velocities, theta, theta_dot)
            if setup.learner == "q":
                target = r + setup.gamma * max(row(s2))
            elif setup.learner == "sarsa":
                a2, tutor2, u2 = behaviour(s2, theta, theta_dot)
                target = r + setup.gamma * row(s2)[a2]
            else:  # expected SARSA under the epsilon-greedy RL policy
                target = r + setup.gamma * ((1.0 - setup.eps_rl) * max(row(s2))
                                            + setup.eps_rl * (sum(row(s2)) / n_a))
            row(s)[a] = (1.0 - alpha) * row(s)[a] + alpha * target
            if setup.learner == "sarsa":
                a, tutor, u = a2, tutor2, u2
            total += r
        # goal condition: some k_bar <= n_minus after which every state stays within eta
        k_bar = len(states)
        while k_bar > 0 and math.sqrt(states[k_bar - 1][0] ** 2 + states[k_bar - 1][1] ** 2) <= eta:
            k_bar -= 1
        goal = k_bar <= setup.n_minus
        episodes.append((total, tutor_steps / setup.steps, goal, k_bar if goal else -1))
    return episodes, q
