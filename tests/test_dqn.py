"""learner=dqn against independent truth: a numpy update step written from the definitions (forward pass, Huber
gradient by hand, global-norm clipping, Adam), gymnasium's plants replaying a greedy rollout, the pure-Python
reference's plants and tutors, a uniformly random policy; and the batching: a session's numbers are the same
trained alone, in another block or at another place in it."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("jax")

from ctrl_exp import dqn_train as dt  # noqa: E402
from ctrl_exp.agents import Reward, Setup  # noqa: E402
from ctrl_exp.dqn import DQN  # noqa: E402
from ctrl_exp.errors import ConfigError  # noqa: E402
from ctrl_exp.evaluation import nominal_setup, robustness_design  # noqa: E402
from ctrl_exp.plants.cartpole import CartPole  # noqa: E402

from . import reference  # noqa: E402

SMALL = DQN(hidden=(16,), buffer=400, batch=16, learning_starts=40, train_every=1, target_period=30)


@pytest.fixture(scope="module")
def pctdqn():
    """pCT-DQN with omega = 0.2 on the pendulum: 12 sessions (two blocks), then sessions 3 and 11 alone."""
    setup = Setup(agent="pctql", omega=0.2, learner="dqn", dqn=SMALL, episodes=4, steps=50, n_minus=40,
                  reward=Reward(name="gym"))
    return setup, dt.train(setup, 0, list(range(12))), dt.train(setup, 0, [3]), dt.train(setup, 0, [11, 2])


def test_a_sessions_numbers_do_not_depend_on_the_others_trained_with_it(pctdqn):
    setup, all12, alone3, pair = pctdqn
    for got, i in ((alone3, 0), (pair, 0), (pair, 1)):
        s = [3] if got is alone3 else [11, 2]
        for field in ("j", "tutor_fraction", "goal", "settling"):
            assert np.array_equal(getattr(got, field)[i], getattr(all12, field)[s[i]]), field
        assert np.array_equal(got.params[i], all12.params[s[i]])
    assert not np.array_equal(all12.params[0], all12.params[1])  # every session its own stream


def test_training_in_chunks_for_a_progress_bar_gives_the_same_bits(pctdqn):
    setup, all12, *_ = pctdqn
    done = []
    chunked = dt.train(setup, 0, [0, 1], progress=done.append)  # 4 episodes: one call per episode
    assert sum(done) == 2 * setup.episodes and len(done) == setup.episodes
    for i in (0, 1):
        assert np.array_equal(chunked.j[i], all12.j[i]) and np.array_equal(chunked.params[i], all12.params[i])


def test_pctdqn_asks_the_tutor_with_probability_omega(pctdqn):
    setup, all12, *_ = pctdqn
    share = all12.tutor_fraction.mean()  # 12 x 4 x 50 steps, each the tutor with probability 0.2
    assert abs(share - 0.2) < 4 * math.sqrt(0.2 * 0.8 / (12 * 4 * 50)), share


def test_dqn_never_asks_the_tutor_and_ctdqn_asks_it_where_max_q_is_at_most_the_threshold():
    base = dict(learner="dqn", dqn=SMALL, episodes=4, steps=50, n_minus=40, reward=Reward(name="gym"))
    assert (dt.train(Setup(agent="ql", **base), 0, [0]).tutor_fraction == 0).all()
    # a threshold above every Q-value: the tutor at every step; below every one: never
    assert (dt.train(Setup(agent="ctql", state_threshold=1e9, **base), 0, [0]).tutor_fraction == 1).all()
    assert (dt.train(Setup(agent="ctql", state_threshold=-1e9, **base), 0, [0]).tutor_fraction == 0).all()


def test_set_ups_of_one_plant_and_size_share_one_compiled_program_and_keep_their_own_numbers():
    """The scheme, the reward and the tutor are arguments of the compiled session loop (a grid of them compiles
    once per plant and size); a set-up trained after others in the same program gets the bits it gets alone."""
    base = dict(learner="dqn", dqn=SMALL, episodes=2, steps=30, n_minus=20)
    setups = [Setup(agent="ql", reward=Reward(name="distance"), **base),
              Setup(agent="ctql", reward=Reward(name="gym"), **base),
              Setup(agent="pctql", omega=0.3, tutor="energy", reward=Reward(name="gym"), **base),
              Setup(agent="pctql", omega=0.3, tutor="energy", pump_gain=None, reward=Reward(name="distance"), **base)]
    assert len({id(dt.program(dt.constants(s))) for s in setups}) == 1
    other = Setup(agent="ql", reward=Reward(name="distance"), **{**base, "steps": 31})
    assert dt.program(dt.constants(other)) is not dt.program(dt.constants(setups[0]))
    together = [dt.train(s, 0, [0]) for s in setups]
    assert together[0].tutor_fraction.max() == 0 < together[2].tutor_fraction.min()
    assert not np.array_equal(together[2].params[0], together[3].params[0])  # the pumping gain reached the run
    dt._PROGRAMS.clear()
    alone = dt.train(setups[3], 0, [0])
    assert np.array_equal(alone.j, together[3].j) and np.array_equal(alone.params[0], together[3].params[0])


def _replay_pendulum(traj, plant):
    env = gym.make("Pendulum-v1", g=plant.g).unwrapped
    env.reset(seed=0)
    env.state = np.array([plant.theta0, plant.theta_dot0])
    for k in range(len(traj) - 1):
        env.step(np.array([traj[k, 2]], dtype=np.float64))
        theta, theta_dot = env.state
        assert reference.wrap(theta) == traj[k + 1, 0] and theta_dot == traj[k + 1, 1], k


def test_the_greedy_rollout_replays_bit_for_bit_in_gymnasium(pctdqn):
    setup, all12, *_ = pctdqn
    rows = nominal_setup(setup)
    k_g, e_g, goal, traj = dt.rollouts(setup, all12.params[0], all12.unravel, rows)
    assert traj.shape == (setup.steps + 1, 3) and np.isnan(traj[-1, 2])
    assert set(np.round(traj[:-1, 2], 12)) <= set(np.round(setup.grid.actions, 12))
    _replay_pendulum(traj, setup.plant)
    norms = np.hypot(traj[:, 0], traj[:, 1])  # the metrics from the trajectory, by their definition
    inside = norms <= setup.eta
    settle = next((k for k in range(len(norms)) if inside[k:].all()), None)
    if settle is not None and settle <= setup.n_minus:
        assert goal[0] and k_g[0] == settle and e_g[0] == pytest.approx(norms[settle:].mean() / setup.plant.x_max)
    else:
        assert not goal[0] and k_g[0] == -1 and np.isnan(e_g[0])


def test_the_cartpoles_greedy_rollout_replays_in_gymnasium_and_ends_where_it_terminates():
    plant = CartPole()
    setup = Setup(agent="ql", learner="dqn", dqn=SMALL, plant=plant, k=(0.0,) * 4, episodes=2, steps=60, n_minus=30,
                  grid=_cartpole_grid(plant),
                  reward=Reward(name="gym"))
    trained = dt.train(setup, 0, [0])
    design = robustness_design(5, 2022, plant)
    rows = np.vstack([nominal_setup(setup), design])
    k_g, e_g, goal, traj = dt.rollouts(setup, trained.params[0], trained.unravel, rows)
    env = gym.make("CartPole-v1").unwrapped
    env.reset(seed=0)
    env.state = np.array(plant.initial)
    for k in range(setup.steps):
        if np.isnan(traj[k, 4]):
            assert np.isnan(traj[k:]).all()  # after the termination nothing
            break
        _, _, terminated, _, _ = env.step(int(traj[k, 4] > 0))  # gymnasium's actions: 0 pushes left, 1 right
        if terminated:
            assert np.isnan(traj[k + 1]).all() and not goal[0]
            break
        assert np.array_equal(np.asarray(env.state), traj[k + 1, :4]), k


def _cartpole_grid(plant):
    from ctrl_exp.grid import Grid

    return Grid.of(plant)


def test_the_plants_and_tutors_are_the_references():
    """The JAX plants and tutors, compiled as the programs compile them (jit, vmap, the parameters per session:
    dqn_train.per_session), against tests/reference.py, bit for bit, on random states."""
    import jax
    import jax.numpy as jnp

    rng = np.random.default_rng(5)
    pendulum = Setup(agent="ctql", tutor="energy", switch_angle=0.4, pump_gain=None, learner="dqn")
    pumped = Setup(agent="ctql", tutor="energy", switch_angle=0.4, pump_gain=3.0, learner="dqn",
                   model=(1.1, 0.9, 10.0))
    for setup in (pendulum, pumped, Setup(agent="ctql", tutor="near_top", learner="dqn")):
        c = dt.constants(setup)
        P = jnp.asarray(dt.plant_vector(setup))
        states = np.column_stack([rng.uniform(-8, 8, (200, 2)), np.zeros((200, 2))])
        u = rng.uniform(-3, 3, 200)
        step = jax.jit(lambda s, u, P: jax.vmap(dt.pendulum_step)(s, u, dt.per_session(P, 200)))
        tutor = jax.jit(jax.vmap(lambda s, c=c: dt.tutor_action(c, dt.observe(c.plant, s))))
        got, v = np.asarray(step(jnp.asarray(states), jnp.asarray(u), P)), np.asarray(tutor(jnp.asarray(states)))
        for i in range(200):
            s = tuple(states[i, :2])
            assert tuple(got[i, :2]) == reference.plant_step(setup, s, u[i]), i
            assert v[i] == reference.tutor_action(setup, s), i
    plant = CartPole()
    setup = Setup(agent="ctql", learner="dqn", plant=plant, k=(-1.0, -2.0, -30.0, -5.0), grid=_cartpole_grid(plant))
    c, P = dt.constants(setup), jnp.asarray(dt.plant_vector(setup))
    states, u = rng.uniform(-0.3, 0.3, (200, 4)), rng.uniform(-12, 12, 200)
    step = jax.jit(lambda s, u, P: jax.vmap(dt.cartpole_step)(s, u, dt.per_session(P, 200)))
    tutor = jax.jit(jax.vmap(lambda s: dt.tutor_action(c, s)))
    norm = jax.jit(lambda s, P: jax.vmap(lambda s, P: dt.norm(c.plant, s, P))(s, dt.per_session(P, 200)))
    got, v, n = (np.asarray(f(*a)) for f, a in ((step, (jnp.asarray(states), jnp.asarray(u), P)),
                                                 (tutor, (jnp.asarray(states),)), (norm, (jnp.asarray(states), P))))
    for i in range(200):
        s = tuple(states[i])
        assert tuple(got[i]) == reference.plant_step(setup, s, u[i]), i
        assert v[i] == reference.tutor_action(setup, s), i
        assert n[i] == reference.norm(setup, s), i


@pytest.mark.parametrize("double", [False, True])
def test_one_update_is_the_numpy_update_from_the_definitions(double):
    """Forward pass, the target (DQN: the target network's max; Double DQN: the target network's value of the
    network's greedy action), the Huber loss's gradient by hand, clipping to the global norm, Adam's first step."""
    import jax
    import jax.numpy as jnp

    dqn = DQN(hidden=(5,), buffer=32, batch=8, learning_rate=0.01, max_grad_norm=0.2, huber_delta=1.0, double=double)
    setup = Setup(agent="ql", learner="dqn", dqn=dqn, episodes=1, steps=10, n_minus=5, gamma=0.9)
    c = dt.constants(setup)
    st = jax.jit(lambda k: dt.initial_state(c, k, jnp.zeros(4)))(dt.session_key(0, 0))
    rng = np.random.default_rng(1)
    n_a = c.sizes[-1]
    st = {**st, "obs": jnp.asarray(rng.normal(size=(32, 3)), jnp.float32),
          "next_obs": jnp.asarray(rng.normal(size=(32, 3)), jnp.float32),
          "action": jnp.asarray(rng.integers(0, n_a, 32), jnp.int32),
          "r": jnp.asarray(rng.normal(scale=3, size=32), jnp.float32),
          "terminal": jnp.asarray(rng.random(32) < 0.3), "count": jnp.int64(32),
          "target": dt.init_network(jax.random.PRNGKey(7), c.sizes)}  # another network: its greedy actions differ
    new = jax.jit(lambda st: dt.update(c, st))(st)
    # the batch the update drew (its key's first split), then everything in float64 numpy
    _, sub = jax.random.split(st["key"])
    i = np.asarray(jax.random.randint(sub, (8,), 0, 32))
    (w1, b1), (w2, b2) = [(np.asarray(w, np.float64), np.asarray(b, np.float64)) for w, b in st["params"]]
    (t1, tb1), (t2, tb2) = [(np.asarray(w, np.float64), np.asarray(b, np.float64)) for w, b in st["target"]]
    x, a, r = np.asarray(st["obs"])[i].astype(float), np.asarray(st["action"])[i], np.asarray(st["r"])[i]
    nxt, term = np.asarray(st["next_obs"])[i].astype(float), np.asarray(st["terminal"])[i]
    q_next = np.maximum(nxt @ t1 + tb1, 0) @ t2 + tb2
    greedy = (np.maximum(nxt @ w1 + b1, 0) @ w2 + b2).argmax(axis=1)
    if double:  # the two networks disagree on some of these actions: the test tells the targets apart
        assert (greedy != q_next.argmax(axis=1)).any()
    value = q_next[np.arange(8), greedy] if double else q_next.max(axis=1)
    target = r + np.where(term, 0.0, 0.9 * value)
    z = x @ w1 + b1
    h = np.maximum(z, 0)
    q = (h @ w2 + b2)[np.arange(8), a]
    dq = np.clip(q - target, -1.0, 1.0) / 8  # d mean(huber) / dq
    dout = np.zeros((8, n_a))
    dout[np.arange(8), a] = dq
    g_w2, g_b2 = h.T @ dout, dout.sum(axis=0)
    dz = (dout @ w2.T) * (z > 0)
    g_w1, g_b1 = x.T @ dz, dz.sum(axis=0)
    grads = [g_w1, g_b1, g_w2, g_b2]
    total = math.sqrt(sum((g * g).sum() for g in grads))
    scale = min(1.0, 0.2 / total)
    expected = []
    for p, g in zip([w1, b1, w2, b2], grads):
        g = g * scale
        m, v = 0.1 * g, 0.001 * g * g  # Adam's moments after one step (b1 = 0.9, b2 = 0.999), bias-corrected below
        expected.append(p - 0.01 * (m / 0.1) / (np.sqrt(v / 0.001) + 1e-8))
    got = [np.asarray(t) for pair in new["params"] for t in pair]
    for e, g in zip(expected, got):
        np.testing.assert_allclose(g, e, rtol=2e-5, atol=2e-6)
    assert total > 0.2  # the clipping was exercised


def test_the_target_network_is_copied_at_tau_1_and_moved_tau_of_the_way_below():
    """towards: tau = 1 is DQN's copy (the network's own arrays), tau = 0.25 is 0.25 p + 0.75 t per weight; and the
    session loop uses it: a soft target (target_period 1, tau 0.1) learns other numbers than a copy every step."""
    import jax.numpy as jnp

    def constants(**kw):
        return dt.constants(Setup(agent="ql", learner="dqn", dqn=DQN(learning_starts=50, target_period=1, **kw),
                                  episodes=3, steps=50, n_minus=20))

    rng = np.random.default_rng(3)
    params = [(jnp.asarray(rng.normal(size=(3, 4)), jnp.float32), jnp.asarray(rng.normal(size=4), jnp.float32))]
    target = [(jnp.asarray(rng.normal(size=(3, 4)), jnp.float32), jnp.asarray(rng.normal(size=4), jnp.float32))]
    st = {"params": params, "target": target}
    assert dt.towards(constants(), st) is params
    moved = dt.towards(constants(tau=0.25), st)
    for (w, b), (pw, pb), (tw, tb) in zip(moved, params, target):
        assert w.dtype == jnp.float32
        np.testing.assert_allclose(np.asarray(w), 0.25 * np.asarray(pw) + 0.75 * np.asarray(tw), rtol=1e-6)
        np.testing.assert_allclose(np.asarray(b), 0.25 * np.asarray(pb) + 0.75 * np.asarray(tb), rtol=1e-6)
    setups = [Setup(agent="ql", learner="dqn", dqn=DQN(learning_starts=50, target_period=1, tau=tau, batch=16),
                    episodes=3, steps=50, n_minus=20) for tau in (1.0, 0.1)]
    copied, soft = (dt.train(s, 0, [0]) for s in setups)
    assert not np.array_equal(copied.params, soft.params)


def test_dqn_learns_the_swing_up_at_a_small_budget_and_a_random_policy_does_not():
    """60 episodes of 200 steps (gym reward): the last ten episodes' mean J of each of two sessions is above -800;
    a uniformly random policy's, on the plain-Python plant, below -1000."""
    setup = Setup(agent="ql", learner="dqn", dqn=DQN(learning_starts=500), episodes=60, steps=200, n_minus=150,
                  reward=Reward(name="gym"))
    trained = dt.train(setup, 0, [0, 1])
    assert (trained.j[:, -10:].mean(axis=1) > -800).all(), trained.j[:, -10:].mean(axis=1)
    rng = np.random.default_rng(0)
    actions = setup.grid.actions
    random_j = []
    for _ in range(20):
        s, j = (math.pi, 0.0), 0.0
        for _ in range(200):
            u = actions[int(rng.random() * len(actions))]
            s = reference.plant_step(setup, s, u)
            th = reference.wrap(s[0])
            j -= th * th + 0.1 * s[1] * s[1] + 0.001 * u * u
        random_j.append(j)
    assert np.mean(random_j) < -1000, np.mean(random_j)


@pytest.mark.parametrize("kw, parameter", [
    ({"hidden": ()}, "learner.hidden"), ({"hidden": (0,)}, "learner.hidden"), ({"hidden": (5000,)}, "learner.hidden"),
    ({"learning_rate": 0.0}, "learner.learning_rate"), ({"learning_rate": 1.5}, "learner.learning_rate"),
    ({"buffer": 63}, "learner.buffer"), ({"batch": 0}, "learner.batch"),
    ({"target_period": 0}, "learner.target_period"),
    ({"train_every": 0}, "learner.train_every"), ({"learning_starts": -1}, "learner.learning_starts"),
    ({"eps_start": 1.01}, "learner.eps_start"), ({"eps_start": -0.1}, "learner.eps_start"),
    ({"eps_decay": 0.0}, "learner.eps_decay"), ({"eps_decay": 1.5}, "learner.eps_decay"),
    ({"max_grad_norm": 0.0}, "learner.max_grad_norm"), ({"huber_delta": -1.0}, "learner.huber_delta"),
    ({"batch": 2.5}, "learner.batch"), ({"tau": 0.0}, "learner.tau"), ({"tau": 1.5}, "learner.tau"),
    ({"double": 1}, "learner.double")])
def test_settings_outside_their_ranges_are_refused_naming_the_parameter(kw, parameter):
    with pytest.raises(ConfigError) as err:
        DQN(**kw)
    assert err.value.parameter == parameter
    DQN(buffer=64, batch=64)  # a buffer of exactly one batch is enough


def test_learner_dqn_without_the_extra_says_how_to_install_it(monkeypatch, capsys, tmp_path):
    import importlib.util

    from ctrl_exp.preflight import preflight

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name in ("jax", "optax")
                        else real(name, *a))
    with pytest.raises(SystemExit) as exc:
        preflight(["learner=dqn", f"results_dir={tmp_path}/s"], "config")
    err = capsys.readouterr().err
    assert exc.value.code == 2 and err.startswith("error: learner=dqn needs jax and optax") and "'.[deep]'" in err


def _run(overrides):
    from hydra import compose, initialize_config_dir

    from ctrl_exp.config import CONF_DIR
    from ctrl_exp.runner import run

    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose(config_name="config", overrides=overrides)
        return run(cfg, overrides=overrides)


# SMALL's settings and the fixture's sizes: the same compiled programs (a set-up's numbers are their arguments)
DQN_RUN = ["learner=dqn", "agent=pctql", "omega=0.2", "reward=gym", "episodes=4", "steps=50", "metrics.n_minus=40",
           "robustness.setups=4", "learner.hidden=[16]", "learner.buffer=400", "learner.batch=16",
           "learner.learning_starts=40", "learner.train_every=1", "learner.target_period=30", "progress=false"]


def test_dqn_sessions_are_stored_one_by_one_and_a_report_tests_ctdqn_against_dqn(tmp_path, capsys):
    """sessions=2 then 3 (one more, in a block of its own) is the store of sessions=3 at once, baseline included;
    the report names the set-ups DQN and pCT-DQN and tests one against the other."""
    from ctrl_exp.report import build

    from .helpers import store_digest

    _run([*DQN_RUN, "sessions=2", f"results_dir={tmp_path}/grown"])
    _run([*DQN_RUN, "sessions=3", f"results_dir={tmp_path}/grown"])
    out = capsys.readouterr().out
    assert "added    pCT-DQN ω=0.2" in out and "(sessions 2 added to the stored ones)" in out
    dirs = _run([*DQN_RUN, "sessions=3", f"results_dir={tmp_path}/whole", "jobs=2"])  # two workers: the same bits
    assert store_digest(tmp_path / "grown") == store_digest(tmp_path / "whole")
    (d,) = dirs
    assert np.load(d / "sessions" / "00002" / "q.npy").dtype == np.float32  # the network's parameters
    page = build(tmp_path / "whole", tmp_path / "r").read_text()
    assert "pCT-DQN" in page and "against DQN over sessions" in page and "p (Welch vs DQN)" in page
    assert "the paper's claims are about (tabular Q-learning on the pendulum" in page  # not checked on DQN
    assert "Learning rate: alpha_e" not in page.split('id="deviations"')[1]  # the tabular learners' (DQN: Adam)
    # the network reads the state as it is: the plant line names the actions, never a state grid; the glossary names
    # the page's own probabilistic scheme
    assert "25 actions (the default), the state unquantised (DQN)" in page and "grid 4" not in page
    assert "<dd>pCT-DQN follows the RL policy with probability &beta;" in page and "pCTQL follows" not in page
