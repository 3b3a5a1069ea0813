"""The cart-pole against independent truth: gymnasium's CartPole-v1, the pure-Python reference, a finite-difference
Jacobian, the plain-Python rollout; through the runner, the store and the report; and its bad input."""

import math

import gymnasium as gym
import numpy as np
import pyarrow.parquet as pq
import pytest
from hydra import compose, initialize_config_dir

from ctrl_exp import CONF_DIR, kernel
from ctrl_exp.agents import Reward, Setup
from ctrl_exp.evaluation import nominal_setup, robustness_design, rollouts, tutor_competence
from ctrl_exp.grid import Grid
from ctrl_exp.plants import CartPole
from ctrl_exp.preflight import preflight
from ctrl_exp.tutor import gain

from . import reference
from .helpers import assert_kernel_equals_reference

PLANT = CartPole()
K_LQR = tuple(gain(PLANT, "lqr", q=np.diag([1.0, 1.0, 10.0, 1.0]).tolist(), r=0.1))
K_POLE = (0.0, 0.0, -30.0, -4.0)


def _setup(**kw):
    kw = {"plant": PLANT, "grid": Grid.of(PLANT), "k": K_LQR, "episodes": 30, "steps": 120, "n_minus": 60,
          "gamma": 0.99, "eta_fraction": 0.25, **kw}
    return Setup(**kw)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_dynamics_and_termination_match_gymnasium_bit_for_bit(seed):
    env = gym.make("CartPole-v1").unwrapped
    env.reset(seed=seed)
    state = tuple(map(float, env.state))
    actions = np.random.default_rng(seed).integers(0, 2, 200)
    steps = 0
    for a in actions:
        _, _, terminated, _, _ = env.step(int(a))
        u = 10.0 if a == 1 else -10.0
        state = PLANT.step(*state, u)  # the compiled step
        assert state == tuple(env.state)
        assert PLANT.terminated(state[0], state[2]) == terminated
        steps += 1
        if terminated:
            break
    assert terminated and steps < 200  # random forces drop the pole: termination exercised


def test_reference_twin_equals_gymnasium():
    env = gym.make("CartPole-v1").unwrapped
    env.reset(seed=5)
    state = tuple(map(float, env.state))
    setup = _setup()
    for a in [1, 1, 0, 1, 0, 0, 0, 1] * 4:
        terminated = env.step(a)[2]
        state = reference.plant_step(setup, state, 10.0 if a else -10.0)
        assert state == tuple(env.state) and reference.terminal(setup, state) == terminated
        if terminated:
            break


def test_forces_beyond_the_bound_are_clipped():
    x = (0.1, -0.2, 0.03, 0.4)
    assert PLANT.step(*x, 25.0) == PLANT.step(*x, 10.0) and PLANT.step(*x, -1e9) == PLANT.step(*x, -10.0)


def test_linearisation_is_the_jacobian_of_the_step():
    a, b = PLANT.linearised()
    h = 1e-6
    jac = np.empty((4, 4))
    for i in range(4):
        e = np.zeros(4)
        e[i] = h
        jac[:, i] = (np.array(PLANT.step(*e, 0.0)) - np.array(PLANT.step(*(-e), 0.0))) / (2 * h)
    np.testing.assert_allclose(jac, a, atol=1e-7)
    du = (np.array(PLANT.step(0, 0, 0, 0, h)) - np.array(PLANT.step(0, 0, 0, 0, -h))) / (2 * h)
    np.testing.assert_allclose(du, b[:, 0], atol=1e-9)


def _gym_tutor_episode(k, x0, steps=500):
    """The tutor alone on gymnasium's own env: the nearest of its two forces to -K x."""
    env = gym.make("CartPole-v1").unwrapped
    env.reset(seed=0)
    env.state = np.array(x0, dtype=np.float64)
    for t in range(steps):
        v = -float(np.dot(k, env.state))
        _, _, terminated, _, _ = env.step(1 if v > 0 else 0)
        if terminated:
            return t + 1, env.state
    return steps, env.state


def test_lqr_tutor_balances_gymnasiums_cartpole_and_the_pole_only_tutor_cannot():
    for x0 in ([0.0, 0.0, 0.05, 0.0], [1.0, 0.3, -0.08, 0.4], [-0.8, -0.5, 0.1, -0.5]):
        assert _gym_tutor_episode(K_LQR, x0)[0] == 500
    # the weak tutor holds the pole but never stops the cart: from any cart velocity it runs off the track
    for x0 in ([1.0, 0.3, -0.08, 0.4], [0.0, 0.5, 0.0, 0.0], [-0.8, -0.5, 0.1, -0.5]):
        t, state = _gym_tutor_episode(K_POLE, x0)
        assert t < 500 and abs(state[0]) > 2.4 and abs(state[2]) < 0.21
    # the compiled tutor-alone rollout says the same on the plant's design
    rows = np.vstack([nominal_setup(_setup()), robustness_design(30, 2022, PLANT)])
    assert tutor_competence(_setup(agent="ctql", steps=500, n_minus=300), rows)[2].all()
    assert tutor_competence(_setup(agent="ctql", k=K_POLE, steps=500, n_minus=300), rows)[2].mean() < 0.5


@pytest.mark.parametrize("agent", list(kernel.AGENTS))
@pytest.mark.parametrize("reward", list(kernel.REWARDS))
@pytest.mark.parametrize("learner", list(kernel.LEARNERS))
def test_kernel_equals_reference(agent, reward, learner):
    """Every scheme x reward x learner on the cart-pole, terminations included."""
    setup = _setup(agent=agent, omega=0.3, reward=Reward(reward), learner=learner)
    fast, q_ref = assert_kernel_equals_reference(setup, seed=7, session=3)
    assert np.count_nonzero(q_ref) > 0
    if reward == "gym":
        assert np.all(fast.j == np.round(fast.j)) and fast.j.max() <= setup.steps  # +1 per step
    if agent == "ql":
        assert fast.j.min() < setup.steps if reward == "gym" else True  # QL alone drops the pole: terminations


def test_goal_episodes_match_reference():
    """With the LQR tutor most of the time the episodes reach the goal set: goal flags and settling steps."""
    setup = _setup(agent="pctql", omega=0.9, episodes=10, steps=200, n_minus=150)
    fast, _ = assert_kernel_equals_reference(setup, seed=1, session=0)
    assert fast.goal.any()


@pytest.mark.parametrize("by_tutor", [False, True])
def test_rollouts_equal_a_plain_python_rollout(by_tutor):
    setup = _setup(agent="ctql", steps=300, n_minus=200, k=K_POLE if by_tutor else K_LQR)
    grid = setup.grid
    q = np.random.default_rng(0).normal(size=grid.shape)
    rows = np.vstack([nominal_setup(setup), robustness_design(8, 1, PLANT)])
    if by_tutor:
        k_g, e_g, goal = tutor_competence(setup, rows)
    else:
        k_g, e_g, goal, traj = rollouts(setup, q, rows, trajectory=True)
    for i, (mp, length, *x0) in enumerate(rows):
        plant = CartPole(masspole=mp, length=length)
        state, norms, ended = tuple(x0), [reference.norm(setup, tuple(x0))], False
        for k in range(setup.steps):
            if by_tutor:
                u = grid.actions[reference.nearest(list(grid.actions), reference.tutor_action(setup, state))]
            else:
                u = grid.actions[int(np.argmax(q.reshape(-1, 2)[grid.cell(state)]))]
                if i == 0:
                    assert tuple(traj[k]) == (*state, u)
            state = reference.plant_step(setup, state, u, plant)
            if reference.terminal(setup, state, plant):
                ended = True
                break
            norms.append(reference.norm(setup, state))
        if ended:
            assert not goal[i] and k_g[i] == -1
            if i == 0 and not by_tutor:
                assert np.isnan(traj[k + 1:]).all()
            continue
        n = np.array(norms)
        inside = n <= setup.eta
        k_bar = len(n)
        while k_bar > 0 and inside[k_bar - 1]:
            k_bar -= 1
        assert goal[i] == (k_bar <= setup.n_minus)
        if goal[i]:
            assert k_g[i] == k_bar and np.isclose(e_g[i] * 2.0, n[k_bar:].mean(), rtol=1e-12)
    assert (not goal.all()) or by_tutor is False


def _run(overrides):
    from ctrl_exp.runner import run
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose(config_name="config", overrides=overrides)
        return run(cfg, overrides=overrides)


def test_runner_store_and_report_speak_the_cartpoles_state(tmp_path):
    from ctrl_exp.report import build
    (d,) = _run(["env=cartpole", "agent=pctql", "omega=0.05", "reward=gym", "sessions=2", "episodes=40", "steps=100",
                 "metrics.n_minus=50",
                 "robustness.setups=5", f"results_dir={tmp_path}/s", "progress=false"])
    traj = pq.read_table(d / "sessions" / "00000" / "trajectories.parquet")
    assert traj.schema.names == ["session", "k", "x", "x_dot", "theta", "theta_dot", "u"]
    control = pq.read_table(d / "sessions" / "00001" / "control.parquet")
    assert control.schema.names[2:8] == ["masspole", "length", "x0", "x_dot0", "theta0", "theta_dot0"]
    assert pq.read_table(d / "tutor.parquet").num_rows == 6
    page = build(tmp_path / "s", tmp_path / "r").read_text()
    assert "cartpole: cart 1 kg" in page and "grid 4 × 4 × 8 × 5 × 2 (the default)" in page
    # the deviations that concern the cart-pole: not the paper's pendulum's model, reward and angle grid
    deviations = page.split("<h2 id=\"deviations\">")[1]
    assert "The cart-pole (not in the paper" in deviations
    assert "Linearised model" not in deviations and "Angle grid" not in deviations and "0.001 u^2" not in deviations
    assert "J_avg,t" in deviations and "masspole" in deviations  # what holds for every plant, its design's box


def test_cartpole_preset_composes_every_cell():
    from ctrl_exp.config import build_setup, setup_configs
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose(config_name="config", overrides=["experiment=cartpole"])
        setups = [build_setup(c) for c in setup_configs(cfg, ["experiment=cartpole"])]
    assert len(setups) == 16 and all(s.plant.name == "cartpole" and len(s.k) == 4 for s in setups)
    assert {s.learner for s in setups} == {"q", "sarsa", "expected_sarsa"}
    assert {s.k for s in setups} == {K_LQR, K_POLE}
    assert all(s.eta == 0.5 and s.steps == 500 for s in setups)


@pytest.mark.parametrize("args,needle", [
    (["env=cartpole", "discretization.angles=[-3.2,0,3.2]"], "discretization.angles"),
    (["env=cartpole", "tutor=paper"], "tutor.k="),
    (["env=cartpole", "tutor=poles", "tutor.poles=[0.9,0.8]"], "tutor.poles="),
    (["env=cartpole", "tutor=lqr"], "tutor.q="),
    (["env=cartpole", "tutor=energy"], "tutor.method="),
    (["env=cartpole", "+env.m=1.0"], "env.m"),
    (["env=cartpole", "env.theta0=0.5"], "env.x0/theta0"),
    (["env=pendulum", "tutor=cartpole_lqr"], "tutor.q="),
    # Q = 0 weighs neither the cart's position nor its speed, whose modes sit on the unit circle: no stabilising
    # solution (scipy gives one whose closed loop keeps them there)
    (["env=cartpole", "tutor.q=[[0,0,0,0],[0,0,0,0],[0,0,0,0],[0,0,0,0]]"],
     "expected weights for which the Riccati equation has a stabilising solution (with these the closed loop keeps "
     "an eigenvalue of modulus 1: a mode Q does not weigh)"),
    (["env=spring"], "env"),
    (["env.name=spring"], "env="),
    (["learner=td_lambda"], "learner"),
    (["agent=dqn"], "agent"),
])
def test_refused_before_anything_runs(args, needle, capsys, tmp_path):
    results = tmp_path / "never"
    with pytest.raises(SystemExit) as exc:
        preflight([*args, f"results_dir={results}"], "config")
    err = capsys.readouterr().err
    assert exc.value.code == 2 and err.startswith("error: ") and len(err.strip().splitlines()) == 1, err
    assert needle in err and "Traceback" not in err
    assert not results.exists()


def test_a_wrongly_sized_gain_is_refused_in_python_too():
    from ctrl_exp.errors import ConfigError
    with pytest.raises(ConfigError, match=r"^tutor.k=.*4 gains"):
        Setup(agent="ctql", plant=PLANT, grid=Grid.of(PLANT), k=(5.83, 1.83))
    with pytest.raises(ConfigError, match=r"^discretization="):
        Setup(plant=PLANT, grid=Grid.paper(), k=K_LQR)
    assert math.isclose(PLANT.x_max, 2.0)


def test_pole_placement_and_lqr_on_the_cartpoles_linearisation():
    import scipy.linalg
    a, b = PLANT.linearised()
    poles = [0.9, 0.92, 0.95, 0.97]
    k = gain(PLANT, "poles", poles=poles)
    np.testing.assert_allclose(sorted(np.linalg.eigvals(a - b @ k[None, :]).real), poles, atol=1e-9)
    p = scipy.linalg.solve_discrete_are(a, b, np.diag([1.0, 1.0, 10.0, 1.0]), np.array([[0.1]]))
    np.testing.assert_allclose((0.1 + b.T @ p @ b) @ np.array(K_LQR)[None, :], b.T @ p @ a, rtol=1e-9)
    assert np.all(np.abs(np.linalg.eigvals(a - b @ np.array(K_LQR)[None, :])) < 1)


def test_a_finer_force_grid_equals_the_reference():
    """Five forces instead of gymnasium's two, the continuous tutor action too (the LQR force, clipped, acts)."""
    grid = Grid.of(PLANT, {"actions": np.array([-10.0, -5.0, 0.0, 5.0, 10.0])})
    for action in ("nearest", "continuous"):
        setup = _setup(agent="pctql", omega=0.5, grid=grid, tutor_action=action)
        fast, _ = assert_kernel_equals_reference(setup, seed=3, session=1)
        assert fast.q.shape[-1] == 5


def test_weights_of_the_cartpoles_gym_reward_are_refused_not_ignored(capsys, tmp_path):
    with pytest.raises(SystemExit) as exc:
        preflight(["env=cartpole", "reward=gym", "reward.torque_weight=0.5", f"results_dir={tmp_path}/n"], "config")
    err = capsys.readouterr().err
    assert exc.value.code == 2 and err.startswith("error: reward.torque_weight=0.5") and "without weights" in err
