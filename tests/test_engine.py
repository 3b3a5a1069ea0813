"""The learning engine against independent truth: gymnasium, scipy, a pure-Python reference, hand cases."""

import math

import gymnasium as gym
import numpy as np
import pytest

from ctrl_exp import kernel, metrics
from ctrl_exp.agents import Reward, Setup, beta_from_omega, kernel_parameters, session_rng, train
from ctrl_exp.errors import ConfigError
from ctrl_exp.evaluation import nominal_setup, robustness_design, rollouts
from ctrl_exp.grid import Grid
from ctrl_exp.plants.pendulum import Pendulum
from ctrl_exp.tutor import gain, lqr, place

from . import reference
from .helpers import assert_kernel_equals_reference


# ---- plant -------------------------------------------------------------------------------------
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_plant_matches_gymnasium_pendulum(seed):
    env = gym.make("Pendulum-v1").unwrapped
    env.reset(seed=seed)
    plant = Pendulum()
    theta, theta_dot = map(float, env.state)
    fast = (theta, theta_dot)
    torques = np.random.default_rng(seed).uniform(-3, 3, 500)  # beyond the bound: clipping too
    for u in torques:
        env.step(np.array([u]))
        theta, theta_dot = plant.step(theta, theta_dot, float(u))
        fast = kernel.pendulum_step(*fast, float(u), 1.0, 1.0, 10.0, 0.05, 8.0, 2.0, 0)
        # the same operations in the same order: the same bits, Python plant and compiled kernel alike
        assert (theta, theta_dot) == tuple(env.state) == fast


def test_kernel_step_equals_python_plant():
    plant = Pendulum()
    x = (3.0, -7.9)
    for u in np.linspace(-2.5, 2.5, 11):
        assert kernel.pendulum_step(*x, u, 1.0, 1.0, 10.0, 0.05, 8.0, 2.0, 0) == plant.step(*x, u)
    euler = Pendulum(integrator="euler")
    assert kernel.pendulum_step(*x, 1.0, 1.0, 1.0, 10.0, 0.05, 8.0, 2.0, 1) == euler.step(*x, 1.0)
    assert euler.step(1.0, 2.0, 0.0)[0] == 1.0 + 2.0 * 0.05  # forward Euler uses the old velocity



def test_kernel_wrap_is_pythons_modulo_bit_for_bit():
    """The kernel's wrap takes short cuts near the range; Python's ((theta + pi) % 2pi) - pi is the truth, also at
    every multiple of pi, its float neighbours, signed zeros, far and non-finite angles."""
    def python_wrap(theta):
        return ((theta + math.pi) % (2 * math.pi)) - math.pi

    turns = [k * math.pi for k in range(-12, 13)] + [k * 2 * math.pi - math.pi for k in range(-6, 7)]
    xs = (list(np.random.default_rng(0).uniform(-40, 40, 20000)) + turns
          + [float(np.nextafter(t, d)) for t in turns for d in (-np.inf, np.inf)]
          + [0.0, -0.0, 5e-324, -5e-324, 1e300, -1e300, math.inf, -math.inf, math.nan])
    for x in xs:
        fast, truth = kernel.wrap(float(x)), python_wrap(float(x))
        assert (math.isnan(fast) and math.isnan(truth)) or (fast == truth and math.copysign(1, fast)
                                                              == math.copysign(1, truth)), x

# ---- grid --------------------------------------------------------------------------------------
def test_grid_sizes_and_values():
    g = Grid.paper()
    assert g.shape == (38, 37, 25)
    assert len(g.angles) == 39 and g.angles[0] == -math.pi and g.angles[-1] == math.pi
    np.testing.assert_allclose(g.angles[:8], np.linspace(-math.pi, -math.pi / 9, 8))
    np.testing.assert_allclose(g.angles[8:15], np.linspace(-math.pi / 9, -math.pi / 36, 8)[1:])
    np.testing.assert_allclose(g.angles[15:20], np.linspace(-math.pi / 36, 0, 6)[1:])
    np.testing.assert_allclose(g.angles, -g.angles[::-1])
    np.testing.assert_allclose(g.velocities[:10], np.linspace(-8, -1, 10))
    assert g.velocities[18] == 0 and np.allclose(g.velocities[10:19], np.linspace(-1, 0, 10)[1:])
    expected_u = [-2, -1.775, -1.55, -1.325, -1.1, -0.875, -0.65, -0.425, -0.2, -0.15, -0.1, -0.05, 0]
    np.testing.assert_allclose(g.actions, expected_u + [-u for u in expected_u[-2::-1]])


def test_nearest_cell_at_borders_and_wraparound():
    g = Grid.paper()
    a = g.angles
    mid = (a[3] + a[4]) / 2
    def angle_cell(theta):
        return g.cell((theta, 0.0)) // 37

    def velocity_cell(v):
        return g.cell((0.0, v)) - angle_cell(0.0) * 37

    assert angle_cell(mid) == 3  # exact midpoint: the lower value
    assert angle_cell(np.nextafter(mid, 1)) == 4
    assert angle_cell(-math.pi) == 0 and angle_cell(math.pi) == 0
    assert angle_cell(math.pi - 1e-9) == 0 and angle_cell(-math.pi + 1e-9) == 0
    assert angle_cell(a[-2] - 1e-9) == 37
    assert velocity_cell(-100) == 0 and velocity_cell(100) == 36
    assert g.action_index(0.024) == 12 and g.action_index(0.026) == 13 and g.action_index(9) == 24
    # the compiled mapping agrees with the Python one everywhere
    dims, luts = g.kernel_arrays()
    scales = kernel.grid_scales(*(a for pair in zip(dims, luts) for a in pair))
    for theta in np.linspace(-math.pi, math.pi, 2001)[:-1]:
        for v in (-8.0, -0.55, 0.0, 3.3):
            fast = kernel.cell2(dims[0], luts[0], dims[1], luts[1], scales, 0, theta, v)
            assert fast == angle_cell(theta) * 37 + velocity_cell(v)


@pytest.mark.parametrize("bad", [[0, 1, 1, 2], [0, 2, 1], [1.0]])
def test_grid_must_increase(bad):
    with pytest.raises(ConfigError, match="grid.velocities"):
        Grid({"angles": Grid.paper().angles, "velocities": np.array(bad, dtype=float)}, Grid.paper().actions, True)


# ---- policies and tutor ------------------------------------------------------------------------
@pytest.mark.parametrize("omega,beta", [(0.001, 0.9990), (0.005, 0.9948), (0.01, 0.9897),
                                        (0.05, 0.9485), (0.1, 0.8969)])
def test_beta_omega_table(omega, beta):
    assert round(beta_from_omega(omega, 0.03), 4) == beta
    b = beta_from_omega(omega, 0.03)
    assert math.isclose((1 - b) * (1 - 0.03), omega)


def test_pole_placement_gives_paper_gain():
    k = place(Pendulum(), [0.975, 0.75])
    np.testing.assert_allclose(np.round(k, 2), [5.83, 1.83])
    # the closed loop has the requested poles
    a, b = Pendulum().linearised()
    np.testing.assert_allclose(sorted(np.linalg.eigvals(a - b @ k[None, :]).real), [0.75, 0.975])


def test_lqr_gain_stabilises_and_matches_riccati():
    import scipy.linalg

    k = lqr(Pendulum(), np.eye(2), [[1.0]])
    a, b = Pendulum().linearised()
    assert np.all(np.abs(np.linalg.eigvals(a - b @ k[None, :])) < 1)
    p = scipy.linalg.solve_discrete_are(a, b, np.eye(2), np.eye(1))
    # optimality: K satisfies the stationarity condition of the Riccati equation
    np.testing.assert_allclose((1 + b.T @ p @ b) @ k[None, :], b.T @ p @ a)


def test_pole_placement_is_the_exact_gain_rounded_once():
    """By hand for the pendulum: A - B K = [[1, T], [a - b k1, 1 - b k2]] has the characteristic polynomial
    l^2 - (2 - b k2) l + (1 - b k2) - T (a - b k1), whose roots are p1, p2 for k2 = (2 - p1 - p2) / b and
    k1 = (p1 p2 - 1 + b k2 + T a) / (T b): in exact rationals of the float A, B and poles, rounded once."""
    from fractions import Fraction as F

    import scipy.signal

    from ctrl_exp.plants.cartpole import CartPole

    a, b = Pendulum().linearised()
    t, a21, b2 = F(a[0, 1]), F(a[1, 0]), F(b[1, 0])
    for p1, p2 in ([0.975, 0.75], [0.7, 0.8], [-0.5, 0.3], [0.9, 0.9], [0.0, 0.0]):
        k2 = (2 - F(p1) - F(p2)) / b2
        k1 = (F(p1) * F(p2) - 1 + b2 * k2 + t * a21) / (t * b2)
        assert place(Pendulum(), [p1, p2]).tolist() == [float(k1), float(k2)]
        if p1 != p2:  # scipy places a repeated pole only as often as B has columns; Ackermann any
            np.testing.assert_allclose(place(Pendulum(), [p1, p2]),
                                       scipy.signal.place_poles(a, b, [p1, p2]).gain_matrix.ravel(), rtol=1e-12)
    # deadbeat: the closed loop is nilpotent, (A - B K)^2 = 0 to rounding
    closed = a - b @ place(Pendulum(), [0.0, 0.0])[None, :]
    np.testing.assert_allclose(closed @ closed, 0, atol=1e-12)
    a, b = CartPole().linearised()
    for poles in ([0.9, 0.92, 0.95, 0.97], [0.5, 0.6, 0.7, 0.8], [-0.2, 0.1, 0.4, 0.99]):
        np.testing.assert_allclose(place(CartPole(), poles),
                                   scipy.signal.place_poles(a, b, poles).gain_matrix.ravel(), rtol=1e-9)


def test_lqr_gain_is_scipys_refined():
    """Hewer's steps from scipy's solution land on the gain of scipy's Riccati solution (to its precision), for
    the pendulum and the cart-pole, and satisfy the Riccati equation better than scipy's own."""
    import scipy.linalg

    from ctrl_exp.plants.cartpole import CartPole

    for plant, q, r in ((Pendulum(), np.eye(2), 1.0), (Pendulum(), np.diag([10.0, 0.0]), 0.01),
                        (CartPole(), np.diag([1.0, 1.0, 10.0, 1.0]), 0.1), (CartPole(), np.eye(4), 5.0)):
        a, b = plant.linearised()
        p = scipy.linalg.solve_discrete_are(a, b, q, np.array([[r]]))
        scipys = np.linalg.solve(r + b.T @ p @ b, b.T @ p @ a).ravel()
        k = lqr(plant, q, r)
        np.testing.assert_allclose(k, scipys, rtol=1e-9)
        assert np.all(np.abs(np.linalg.eigvals(a - b @ k[None, :])) < 1)


def _openblas_coretypes() -> list[str]:
    """OpenBLAS kernels this CPU can run (OPENBLAS_CORETYPE; numpy's and scipy's OpenBLAS pick one by CPU)."""
    import platform

    if platform.system() != "Linux" or platform.machine() != "x86_64":
        return []
    flags = open("/proc/cpuinfo").read()
    return ["Prescott"] + ["Sandybridge"] * (" avx " in flags) + ["Haswell"] * (" avx2 " in flags)


@pytest.mark.skipif(not _openblas_coretypes(), reason="OpenBLAS kernels are chosen here only on Linux x86-64")
def test_synthesised_gains_are_the_same_bits_whatever_blas_kernel_the_cpu_picks():
    """scipy's LQR gain of the cart-pole was three different floats under this machine's own kernel, Haswell's
    and Sandybridge's (~1e-13 apart), and the gain is in the set-up's store key: one configuration, three keys.
    The synthesis gives one float per entry under every kernel."""
    import os
    import subprocess
    import sys

    code = ("from ctrl_exp import tutor; from ctrl_exp.plants.cartpole import CartPole; "
            "from ctrl_exp.plants.pendulum import Pendulum; import numpy as np; "
            "print([tutor.lqr(CartPole(), np.diag([1.0, 1.0, 10.0, 1.0]), 0.1).tolist(), "
            "tutor.lqr(Pendulum(), np.eye(2), 1.0).tolist(), "
            "tutor.place(CartPole(), [0.9, 0.92, 0.95, 0.97]).tolist(), "
            "tutor.positive_semidefinite([[1.0, 1.0], [1.0, 1.0]])])")
    gains = set()
    for coretype in [None, *_openblas_coretypes()]:
        env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_CORETYPE"}
        env |= {"OPENBLAS_CORETYPE": coretype} if coretype else {}
        gains.add(subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                                 check=True).stdout)
    assert len(gains) == 1, gains


def test_a_semidefinite_q_is_decided_exactly():
    """A singular positive semi-definite Q (eigenvalue 0, which an eigenvalue solver gives as +-1e-17 by CPU) is
    accepted, an indefinite one refused; random integer matrices agree with numpy's eigenvalues where those are
    clear of 0."""
    from ctrl_exp.tutor import positive_semidefinite

    assert positive_semidefinite([[1, 1], [1, 1]]) and positive_semidefinite(np.zeros((4, 4)))
    assert positive_semidefinite([[4, 2, 0], [2, 1, 0], [0, 0, 0]])
    assert not positive_semidefinite([[1, 2], [2, 1]]) and not positive_semidefinite([[0, 1], [1, 0]])
    assert not positive_semidefinite([[1, 0, 0], [0, 0, 0], [0, 0, -1e-300]])
    rng, checked = np.random.default_rng(0), 0
    for _ in range(300):
        m = rng.integers(-3, 4, (4, 4)).astype(float)
        m = m @ m.T if rng.random() < 0.5 else m
        low = np.linalg.eigvalsh((m + m.T) / 2).min()
        if abs(low) > 1e-9:
            assert positive_semidefinite(m) == (low > 0)
            checked += 1
    assert checked > 200
    with pytest.raises(ConfigError, match=r"^tutor.q=\[\[1.0, 2.0\], \[2.0, 1.0\]\] is not allowed: expected a 2x2 "
                                          r"positive semi-definite matrix"):
        lqr(Pendulum(), [[1, 2], [2, 1]], 1.0)
    assert np.all(np.isfinite(lqr(Pendulum(), [[1, 1], [1, 1]], 1.0)))


def _tutor_rollout(plant, x0, steps=400):
    g, k = Grid.paper(), gain(plant)
    theta, theta_dot = x0
    norms = []
    for _ in range(steps):
        th = ((theta + math.pi) % (2 * math.pi)) - math.pi
        u = g.actions[g.action_index(-(k[0] * th + k[1] * theta_dot))]
        theta, theta_dot = plant.step(theta, theta_dot, u)
        th = ((theta + math.pi) % (2 * math.pi)) - math.pi
        norms.append(math.hypot(th, theta_dot))
    return np.array(norms)


def test_paper_tutor_cannot_swing_up_but_holds_near_top():
    eta = 0.05 * math.hypot(math.pi, 8)
    down = _tutor_rollout(Pendulum(), (math.pi, 0.0))
    assert down[-100:].min() > eta  # never near the top at the end
    near = _tutor_rollout(Pendulum(), (0.2, 0.0))
    assert near[-100:].max() <= eta and near[-1] < 0.05
    # forward Euler adds energy every step: there the tutor does swing up (docs/deviations.md#integrator)
    euler = _tutor_rollout(Pendulum(integrator="euler"), (math.pi, 0.0))
    assert euler[-50:].max() <= eta


# ---- sessions: compiled kernel == pure-Python reference ---------------------------------------
SMALL = dict(episodes=12, steps=60, n_minus=40)


@pytest.mark.parametrize("agent", list(kernel.AGENTS))
@pytest.mark.parametrize("reward", list(kernel.REWARDS))
@pytest.mark.parametrize("learner", list(kernel.LEARNERS))
@pytest.mark.parametrize("tutor", list(kernel.TUTORS))
def test_kernel_equals_reference(agent, reward, learner, tutor):
    """Every scheme x reward x learner x tutor of the registries: a new component is covered here."""
    if agent == "ql" and tutor != "linear":
        pytest.skip("QL never asks the tutor")
    setup = Setup(agent=agent, omega=0.2, reward=Reward(reward), learner=learner, tutor=tutor,
                  model=(1.0, 1.3, 10.0) if tutor == "energy" else None, **SMALL)
    _, q_ref = assert_kernel_equals_reference(setup, seed=7, session=3)
    assert np.count_nonzero(q_ref) > 0


def test_kernel_equals_reference_with_goal_episodes():
    """Start next to the top so that goal flags and settling steps are exercised, forward Euler too."""
    for integrator in ("semi_implicit", "euler"):
        setup = Setup(agent="pctql", omega=0.5, plant=Pendulum(theta0=0.1, integrator=integrator), **SMALL)
        fast, _ = assert_kernel_equals_reference(setup, seed=1, session=0)
        assert fast.goal.any()


def test_chunked_session_equals_one_call():
    setup = Setup(**SMALL)
    whole = train(setup, 0, 0)
    rng, q = session_rng(0, 0), None
    parts = []
    for first in range(0, 12, 5):
        part = train(setup, 0, 0, episodes=min(5, 12 - first), first_episode=first, q=q, rng=rng)
        q = part.q.reshape(-1, 25)
        parts.append(part.j)
    assert np.array_equal(np.concatenate(parts), whole.j) and np.array_equal(part.q, whole.q)


def test_seeds_determinism_and_streams():
    setup = Setup(**SMALL)
    a, b = train(setup, 5, 0), train(setup, 5, 0)
    assert np.array_equal(a.j, b.j) and np.array_equal(a.q, b.q)
    c = train(setup, 5, 1)
    assert not np.array_equal(a.j, c.j)
    assert not np.array_equal(session_rng(5, 0).random(4), session_rng(5, 1).random(4))


# ---- tutor use rates ---------------------------------------------------------------------------
def test_tutor_use_by_agent():
    kw = dict(episodes=30, steps=200, n_minus=100)
    assert np.all(train(Setup(agent="ctql", reward=Reward("gym"), **kw), 0, 0).tutor_fraction == 1.0)
    assert np.all(train(Setup(agent="ql", **kw), 0, 0).tutor_fraction == 0.0)
    s = Setup(agent="pctql", omega=0.1, **kw)
    rate = train(s, 0, 0).tutor_fraction.mean()
    n = 30 * 200
    assert abs(rate - (1 - s.beta)) < 4 * math.sqrt((1 - s.beta) * s.beta / n)
    # CTQL with the distance reward leaves the tutor as Q grows positive
    ctql = train(Setup(agent="ctql", **kw), 0, 0).tutor_fraction
    assert ctql[0] > ctql[-1]


# ---- greedy evaluation -------------------------------------------------------------------------
def test_greedy_rollout_matches_python_and_metrics():
    from ctrl_exp.metrics import settling_step, steady_state_error
    setup = Setup(episodes=40, steps=100, n_minus=80, plant=Pendulum(theta0=0.15))
    g = setup.grid
    # a Q-table whose greedy policy is the tutor's law at the cell centres: it holds the top
    q = np.zeros(g.shape)
    for i, th in enumerate(g.angles[:-1]):
        for j, v in enumerate(g.velocities):
            q[i, j, g.action_index(-(5.83 * th + 1.83 * v))] = 1.0
    design = np.vstack([nominal_setup(setup), robustness_design(5, 0, setup.plant)])
    k_g, e_g, goal, traj = rollouts(setup, q, design, trajectory=True)
    p = setup.plant
    for i, (m, l, th, td) in enumerate(design):
        plant = Pendulum(m=m, l=l)
        norms = []
        for k in range(setup.steps + 1):
            w = ((th + math.pi) % (2 * math.pi)) - math.pi
            norms.append(math.hypot(w, td))
            if k == setup.steps:
                break
            a = int(np.argmax(q.reshape(-1, 25)[g.cell((w, td))]))
            if i == 0:
                assert (traj[k, 0], traj[k, 1], traj[k, 2]) == (w, td, g.actions[a])
            th, td = plant.step(th, td, g.actions[a])
        kg = settling_step(np.array(norms), setup.eta, setup.n_minus)
        assert k_g[i] == (-1 if kg is None else kg) and goal[i] == (kg is not None)
        np.testing.assert_allclose(e_g[i] * p.x_max, steady_state_error(np.array(norms), kg), equal_nan=True)
    assert goal[0] and not goal.all()  # both branches exercised


def test_robustness_design_bounds_and_reproducible():
    p = Pendulum()
    d = robustness_design(1000, 3, p)
    assert d.shape == (1000, 4)
    assert np.all((d[:, 0] >= 0.95) & (d[:, 0] <= 1.05) & (d[:, 1] >= 0.95) & (d[:, 1] <= 1.05))
    assert np.all(np.abs(d[:, 2]) <= math.pi) and np.all(np.abs(d[:, 3]) <= 8)
    # Latin hypercube: one point in each of the 1000 strata of every dimension
    strata = np.floor((d[:, 3] + 8) / 16 * 1000).astype(int)
    assert len(set(strata)) == 1000
    assert np.array_equal(d, robustness_design(1000, 3, p))


def _library_lhs(factors, samples, seed):
    """The design straight from the library, as independent truth for the cache."""
    import sys
    import warnings

    warnings.simplefilter("ignore", DeprecationWarning)
    if sys.version_info < (3, 12):
        import pyDOE2
        return pyDOE2.lhs(factors, samples=samples, random_state=seed)
    from pyDOE3 import lhs
    return lhs(factors, samples=samples, random_state=seed)


def test_the_design_cache_gives_the_librarys_bits_and_never_uses_a_damaged_file(tmp_path, monkeypatch):
    """evaluation.design_cache: the library's design, bit for bit, computed once per key and then read; a damaged
    file (garbage, truncated, a zip header's bits changed, one value's bit changed, another shape or key, a .npy in
    its place) is computed anew and replaced; a folder that cannot be written only leaves the design uncached."""
    import sys

    from ctrl_exp import evaluation

    library = "pyDOE2" if sys.version_info < (3, 12) else "pyDOE3"
    monkeypatch.setenv("CTRL_EXP_CACHE_DIR", str(tmp_path / "cache"))
    calls = []

    def counted(lib, factors, samples, seed):
        calls.append(seed)
        return evaluation._lhs_computed(lib, factors, samples, seed)

    want = _library_lhs(4, 50, 7)
    for _ in range(2):
        got = evaluation.design_cache(counted, library, 4, 50, 7)
        assert got.tobytes() == want.tobytes()
    assert calls == [7]
    (kept,) = (tmp_path / "cache" / "designs").iterdir()
    assert evaluation.design_cache(counted, library, 4, 50, 8).tobytes() == _library_lhs(4, 50, 8).tobytes()
    assert calls == [7, 8] and len(list((tmp_path / "cache" / "designs").iterdir())) == 2  # a key per seed

    with np.load(kept) as f:
        fields = {k: f[k] for k in f.files}
    changed = fields["unit"].copy()
    changed[3, 1] = np.nextafter(changed[3, 1], 1)  # one bit of one value
    good = kept.read_bytes()
    encrypted, compressed = bytearray(good), bytearray(good)
    central = good.index(b"PK\x01\x02")  # the zip's central directory, which zipfile reads first
    encrypted[central + 8] |= 1  # its first entry's flags: "encrypted" (np.load raises RuntimeError)
    compressed[central + 10] = 99  # its compression method: one zipfile does not know (NotImplementedError)
    damages = [b"not a design", good[:100], bytes(encrypted), bytes(compressed), dict(fields, unit=changed),
               dict(fields, unit=fields["unit"][:10]), dict(fields, key=np.array("another key")), fields["unit"]]
    for i, damage in enumerate(damages):
        if isinstance(damage, bytes):
            kept.write_bytes(damage)
        elif isinstance(damage, np.ndarray):  # a .npy file where the .npz was
            with open(kept, "wb") as f:
                np.save(f, damage)
        else:
            with open(kept, "wb") as f:
                np.savez(f, **damage)
        assert evaluation.design_cache(counted, library, 4, 50, 7).tobytes() == want.tobytes()
        assert calls == [7, 8] + [7] * (i + 1)  # computed anew each time, and the file replaced:
        assert evaluation.design_cache(counted, library, 4, 50, 7).tobytes() == want.tobytes()
        assert calls == [7, 8] + [7] * (i + 1)

    (tmp_path / "file").write_text("")
    monkeypatch.setenv("CTRL_EXP_CACHE_DIR", str(tmp_path / "file" / "cache"))  # below a file: cannot be made
    for _ in range(2):
        assert evaluation.design_cache(counted, library, 4, 50, 7).tobytes() == want.tobytes()
    assert calls[-2:] == [7, 7]


def test_a_kept_design_spares_the_library_import(tmp_path):
    """Once a design is kept, another process gets the same bits without importing pyDOE2/pyDOE3 (0.5-1.4 s)."""
    import os
    import subprocess
    import sys

    script = ("import sys\nfrom ctrl_exp.evaluation import robustness_design\nfrom ctrl_exp.plants import Pendulum\n"
              "d = robustness_design(300, 5, Pendulum())\n"
              "print(d.tobytes().hex()[:64], any(m.startswith('pyDOE') for m in sys.modules))")
    env = dict(os.environ, CTRL_EXP_CACHE_DIR=str(tmp_path))
    first, second = (subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True,
                                    timeout=120, check=True).stdout.split() for _ in range(2))
    assert first[1] == "True" and second == [first[0], "False"]
    assert first[0] == robustness_design(300, 5, Pendulum()).tobytes().hex()[:64]


# ---- bad input ---------------------------------------------------------------------------------
@pytest.mark.parametrize("kwargs,name", [
    (dict(agent="sarsa"), "agent"), (dict(omega=0.98), "omega"), (dict(omega=-0.1), "omega"),
    (dict(eps_c=1.0), "tutor.eps_c"), (dict(eps_rl=-0.1), "agent.eps_rl"), (dict(episodes=0), "episodes"),
    (dict(steps=-3), "steps"), (dict(steps=100, n_minus=100), "metrics.n_minus"),
])
def test_bad_input_names_parameter(kwargs, name):
    with pytest.raises(ConfigError) as err:
        Setup(**kwargs)
    assert str(err.value).startswith(f"{name}=") and "expected" in str(err.value)


def test_bad_reward_and_plant():
    with pytest.raises(ConfigError, match="^reward='sparse'"):
        Reward("sparse")
    with pytest.raises(ConfigError, match="^env.m=0"):
        Pendulum(m=0)
    with pytest.raises(ConfigError, match="^env.integrator="):
        Pendulum(integrator="rk4")
    with pytest.raises(ConfigError, match="^tutor.method="):
        gain(Pendulum(), method="mpc")


def test_gym_env_wraps_plant():
    from ctrl_exp.gym_env import CtrlPendulumEnv
    env = CtrlPendulumEnv(reward="gym", steps=5, discrete=True)
    obs, _ = env.reset(seed=0)
    assert obs[0] == -math.pi and env.action_space.n == 25
    for _ in range(5):
        obs, r, term, trunc, _ = env.step(24)
        assert r == -(obs[0] ** 2 + 0.1 * obs[1] ** 2 + 0.001 * 4)
    assert trunc and not term
    from gymnasium.utils.env_checker import check_env
    check_env(CtrlPendulumEnv(), skip_render_check=True)


@pytest.mark.parametrize("seed", range(5))
def test_bucket_search_equals_plain_nearest_on_random_grids(seed):
    """The kernel's bucket-table search against a plain scan, on grids of uneven gaps, at values,
    midpoints (ties: the lower), their float neighbours and outside the range."""
    r = np.random.default_rng(seed)
    values = np.cumsum(r.uniform(0.001, 1.0, r.integers(2, 40)) * r.choice([1, 100], 1))
    values -= values.mean()
    g = Grid({"angles": np.linspace(-math.pi, math.pi, 9), "velocities": values}, Grid.paper().actions, True)
    mids = (values[:-1] + values[1:]) / 2
    xs = np.concatenate([values, mids, np.nextafter(mids, np.inf), np.nextafter(mids, -np.inf),
                         r.uniform(values[0] - 5, values[-1] + 5, 2000)])
    for x in xs:
        scale = kernel.bucket_scale(values, g.velocities_lut)
        assert kernel.nearest(values, g.velocities_lut, scale, x) == reference.nearest(list(values), x)


def test_kernel_equals_reference_on_a_custom_grid():
    grid = Grid({"angles": np.linspace(-math.pi, math.pi, 13), "velocities": np.linspace(-8, 8, 9)},
                np.array([-2.0, -0.5, 0.0, 0.7, 2.0]), True)
    for agent in ("ql", "ctql", "pctql"):
        setup = Setup(agent=agent, omega=0.3, grid=grid, **SMALL)
        assert_kernel_equals_reference(setup, 2, 1)


def test_energy_tutor_swings_up_on_gymnasium_and_holds():
    """The energy tutor alone, on gymnasium's own Pendulum-v1 (Gym's integrator), from [pi, 0]: it swings the
    pendulum up and holds it; the linear tutor alone does not."""
    gym = pytest.importorskip("gymnasium")
    grid = Grid.paper()
    scale = kernel.bucket_scale(grid.actions, grid.actions_lut)
    for kind, expect in (("energy", True), ("linear", False)):
        setup = Setup(agent="ctql", tutor=kind)
        fp, _ = kernel_parameters(setup)
        env = gym.make("Pendulum-v1").unwrapped
        env.reset(seed=0)
        env.state = np.array([np.pi, 0.0])
        norms = []
        for _ in range(400):
            th, thd = env.state
            w = ((th + np.pi) % (2 * np.pi)) - np.pi
            norms.append(np.hypot(w, thd))
            u = grid.actions[kernel.nearest(grid.actions, grid.actions_lut, scale,
                                            kernel.tutor_action(fp, 2, kernel.TUTORS[kind], w, thd, 0.0, 0.0))]
            env.step(np.array([u], dtype=np.float32))
        th, thd = env.state
        norms.append(np.hypot(((th + np.pi) % (2 * np.pi)) - np.pi, thd))
        k_g = metrics.settling_step(np.array(norms), setup.eta, 300)
        assert (k_g is not None) == expect, kind
        if expect:
            assert max(norms[-100:]) <= setup.eta  # holds the top


def test_energy_pumping_by_hand():
    """From rest at the bottom the energy is short and theta_dot = 0: full positive torque. One step by hand
    (Gym's integrator): theta_dot = (15 sin(pi) + 3 * 2) * 0.05 = 0.3, theta = pi + 0.015; the energy
    E = (1/6) theta_dot^2 + 5 cos(theta) rises from -5 to 0.015 - 5 cos(0.015); and it keeps rising while pumping."""
    setup = Setup(agent="ctql", tutor="energy")
    fp, _ = kernel_parameters(setup)
    p = setup.plant
    assert kernel.tutor_action(fp, 2, 1, np.pi - 2 * np.pi, 0.0, 0.0, 0.0) == 2.0
    th, thd = p.step(np.pi, 0.0, 2.0)
    assert np.isclose(thd, 0.3, atol=1e-12) and np.isclose(th, np.pi + 0.015, atol=1e-12)

    def energy(th, thd):
        return thd * thd / 6 + 5 * np.cos(th)

    assert np.isclose(energy(th, thd), 0.015 - 5 * np.cos(0.015), atol=1e-12)
    th, thd, e = np.pi, 0.0, [energy(np.pi, 0.0)]
    for _ in range(15):  # the first swings, far from the top
        w = ((th + np.pi) % (2 * np.pi)) - np.pi
        th, thd = p.step(th, thd, kernel.tutor_action(fp, 2, 1, w, thd, 0.0, 0.0))
        e.append(energy(th, thd))
    assert all(b > a for a, b in zip(e, e[1:]))


@pytest.mark.parametrize("kwargs,name", [
    ({"switch_angle": 0.0}, "tutor.switch_angle"), ({"switch_angle": 4.0}, "tutor.switch_angle"),
    ({"pump_gain": -1.0}, "tutor.pump_gain"), ({"model": (1.0, 0.0, 10.0)}, "tutor.model.l"),
    ({"model": (1.0, 1.0, float("inf"))}, "tutor.model.g"),
])
def test_energy_tutor_bad_input(kwargs, name):
    with pytest.raises(ConfigError, match=f"^{name}="):
        Setup(agent="ctql", tutor="energy", **kwargs)


@pytest.mark.parametrize("tutor", list(kernel.TUTORS))
def test_tutor_rollouts_equal_a_plain_python_rollout(tutor):
    """The compiled tutor-alone rollout against reference.tutor_torque and the Python plant, on design rows
    with perturbed m and l (the tutor keeps its own model)."""
    from ctrl_exp.evaluation import tutor_competence
    setup = Setup(agent="ctql", tutor=tutor, steps=120, n_minus=100,
                  model=(1.0, 1.3, 10.0) if tutor == "energy" else None)
    rows = np.vstack([nominal_setup(setup), robustness_design(6, 3, setup.plant)])
    k_g, e_g, goal = tutor_competence(setup, rows)
    grid = setup.grid
    for i, (m, l, th, thd) in enumerate(rows):
        plant = Pendulum(m=m, l=l)
        norms = [np.hypot(reference.wrap(th), thd)]
        for _ in range(setup.steps):
            a = reference.nearest(list(grid.actions), reference.tutor_torque(setup, th, thd))
            th, thd = plant.step(th, thd, grid.actions[a])
            norms.append(np.hypot(reference.wrap(th), thd))
        k = metrics.settling_step(np.array(norms), setup.eta, setup.n_minus)
        assert goal[i] == (k is not None)
        if k is not None:
            assert k_g[i] == k  # the mean's summation order may differ in the last bit
            assert np.isclose(e_g[i], metrics.steady_state_error(np.array(norms), k) / setup.plant.x_max, rtol=1e-12)


@pytest.mark.parametrize("switch", [{"tutor_action": "continuous"}, {"state_threshold": 0.5},
                                    {"q_init": 1.0}, {"q_init": -0.5, "tutor_action": "continuous"}])
@pytest.mark.parametrize("agent", ["ctql", "pctql"])
@pytest.mark.parametrize("reward", list(kernel.REWARDS))
def test_ablation_switches_equal_the_reference(switch, agent, reward):
    setup = Setup(agent=agent, omega=0.3, reward=Reward(reward), **switch, **SMALL)
    assert_kernel_equals_reference(setup, seed=5, session=2)


def test_continuous_tutor_applies_its_own_torque():
    """With the continuous tutor action the plant gets v(x) saturated, not the nearest grid torque: the
    sessions differ, while the credited index is the same nearest one."""
    near_top = Pendulum(theta0=0.3)  # where -K x lies inside the torque bounds, between grid torques
    a = train(Setup(agent="ctql", plant=near_top, **SMALL), seed=0, session=0)
    b = train(Setup(agent="ctql", plant=near_top, tutor_action="continuous", **SMALL), seed=0, session=0)
    assert not np.array_equal(a.j, b.j)
