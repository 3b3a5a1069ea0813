"""Properties that are the truth, over generated inputs (Hypothesis): the statistics against their plain definitions,
the grid's vectorised lookup against the scalar one, the metrics against a plain reading of their definitions, and
a set-up's identity unchanged by rewrites that keep its values.

The number of examples is Hypothesis's profile: ``ci`` (the default here, small) or ``thorough``
(``HYPOTHESIS_PROFILE=thorough``, for the mutation script)."""

import math
import os
import statistics

import numpy as np
import pytest
import scipy.integrate
import scipy.stats
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from ctrl_exp import identity, metrics, stats
from ctrl_exp.agents import Reward, Setup
from ctrl_exp.grid import Grid, nearest_index, nearest_indices
from ctrl_exp.plants import CartPole, Pendulum

# ci: the same examples on every run (derandomized), so that the suite passes or fails the same way twice
settings.register_profile("ci", max_examples=60, deadline=None, derandomize=True,
                          suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("thorough", max_examples=1000, deadline=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))

# six decimals: no subnormal variances, whose underflow makes "constant" a matter of rounding
finite = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False).map(lambda v: round(v, 6))
with_nan = st.one_of(finite, st.just(math.nan))  # NaN: a censored session
samples = st.lists(with_nan, min_size=0, max_size=12)
small_ints = st.integers(-50, 50).map(float)  # ties and constant groups are likely


def _values(x):
    return [v for v in x if not math.isnan(v)]


@given(st.one_of(samples, st.lists(small_ints, max_size=8)), st.one_of(samples, st.lists(small_ints, max_size=8)))
def test_welch_is_the_textbook_test_or_says_why_not(a, b):
    p, why = stats.welch(a, b)
    va, vb = _values(a), _values(b)
    if len(va) < 2 or len(vb) < 2:
        assert math.isnan(p) and why == "fewer than 2 sessions with a value"
        return
    sa, sb = statistics.variance(va) / len(va), statistics.variance(vb) / len(vb)
    if sa + sb == 0:
        assert math.isnan(p) and why is not None
        return
    t = (statistics.fmean(va) - statistics.fmean(vb)) / math.sqrt(sa + sb)
    df = (sa + sb) ** 2 / ((sa**2 / (len(va) - 1) if sa else 0.0) + (sb**2 / (len(vb) - 1) if sb else 0.0))
    expected = 2 * scipy.stats.t.sf(abs(t), df)
    assert why is None and p == pytest.approx(expected, rel=1e-6, abs=1e-12)


@given(st.lists(st.one_of(st.floats(0, 1), st.just(math.nan)), max_size=10))
def test_holm_is_the_step_down_rule(p):
    adjusted = stats.holm(p)
    idx = [i for i, v in enumerate(p) if not math.isnan(v)]
    m = len(idx)
    order = sorted(idx, key=lambda i: (p[i], i))
    expected, running = {}, 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (m - rank) * p[i]))
        expected[i] = running
    for i, v in enumerate(p):
        if math.isnan(v):
            assert math.isnan(adjusted[i])
        else:
            assert adjusted[i] == pytest.approx(expected[i], rel=1e-12, abs=1e-15)
            assert p[i] <= adjusted[i] <= 1.0


@given(samples, samples)
def test_hedges_g_is_the_corrected_pooled_difference(a, b):
    g = stats.hedges_g(a, b)
    va, vb = _values(a), _values(b)
    if len(va) < 2 or len(vb) < 2:
        assert math.isnan(g)
        return
    n1, n2 = len(va), len(vb)
    pooled = math.sqrt(((n1 - 1) * statistics.variance(va) + (n2 - 1) * statistics.variance(vb)) / (n1 + n2 - 2))
    if pooled == 0:
        assert math.isnan(g)
        return
    assume(pooled > 1e-9 * max(map(abs, va + vb), default=1.0))  # not a cancellation of two huge equal values
    expected = (statistics.fmean(va) - statistics.fmean(vb)) / pooled * (1 - 3 / (4 * (n1 + n2) - 9))
    assert g == pytest.approx(expected, rel=1e-6, abs=1e-9)


@given(st.lists(st.one_of(st.sampled_from([0.0, 1.0]), finite, st.just(math.nan)), max_size=12))
@settings(max_examples=25)
def test_the_bootstrap_interval_holds_the_mean_and_is_a_point_for_constants(x):
    lo, hi = stats.bootstrap_ci(x, n_resamples=999)
    v = _values(x)
    if len(v) < 2:
        assert math.isnan(lo) and math.isnan(hi)
    elif max(v) == min(v):
        assert lo == hi == v[0]
    else:
        mean = statistics.fmean(v)
        ulp = 1e-12 * max(map(abs, v))  # the interval's ends are computed, not picked: a last-bit slack
        assert min(v) - ulp <= lo <= hi <= max(v) + ulp
        assert lo <= mean + 1e-9 * max(1.0, abs(mean)) and mean - 1e-9 * max(1.0, abs(mean)) <= hi


@given(st.lists(st.floats(-100, 100), min_size=1, max_size=20, unique=True),
       st.lists(st.floats(-200, 200), min_size=1, max_size=30), st.booleans())
def test_the_vectorised_nearest_lookup_is_the_scalar_one(grid, xs, midpoints):
    values = np.sort(np.asarray(grid))
    x = np.asarray(xs)
    if midpoints and len(values) > 1:  # exact midpoints: ties go to the lower index
        x = np.concatenate([x, (values[:-1] + values[1:]) / 2, values])
    assert nearest_indices(values, x).tolist() == [nearest_index(values, float(v)) for v in x]
    for v, i in zip(x, nearest_indices(values, x)):  # and it is the nearest
        assert abs(values[i] - v) == min(abs(values - v))


@given(st.lists(st.booleans(), max_size=120), st.lists(finite, min_size=120, max_size=120))
def test_learning_metrics_are_their_definitions(goal, j):
    j = np.asarray(j[:max(1, len(goal))])
    goal = np.asarray((goal + [False])[:len(j)])
    m = metrics.learning_metrics(j, goal)
    e_t = next((e for e in range(metrics.GOAL_WINDOW, len(goal) + 1)
                if all(goal[e - metrics.GOAL_WINDOW:e])), None)  # the first episode closing 31 goal episodes
    assert m["censored"] == (e_t is None)
    assert m["J_avg"] == pytest.approx(sum(j.tolist()) / len(j), rel=1e-9, abs=1e-6)  # the mean, not the median
    if e_t is None:
        assert math.isnan(m["E_t"]) and math.isnan(m["J_avg_t"])
    else:
        tail = j.tolist()[e_t - 1:]
        assert m["E_t"] == e_t and m["J_avg_t"] == pytest.approx(sum(tail) / len(tail), rel=1e-9, abs=1e-6)


@given(st.integers(1, 1000), st.integers(1, 20), st.sampled_from(["distance", "gym"]),
       st.sampled_from(["ql", "ctql", "pctql"]))
def test_an_identity_is_unchanged_by_rewrites_that_keep_its_values(prize, mass, reward, agent):
    """1 and 1.0 (and -0.0 and 0.0) are one value: one store key."""
    def ident(as_float):
        cast = float if as_float else int
        setup = Setup(agent=agent, reward=Reward(reward, prize=cast(prize)), plant=Pendulum(m=cast(mass)),
                      q_init=-0.0 if as_float else 0, state_threshold=cast(0), k=(cast(6), cast(2)))
        return identity.of(setup, 0, {"setups": 10, "seed": 2022, "perturbation": 0.05})

    a, b = ident(True), ident(False)
    assert a == b and identity.key(Setup(agent=agent), a) == identity.key(Setup(agent=agent), b)
    cart = identity.of(Setup(agent="ql", plant=CartPole(x0=0), reward=Reward(reward), k=(0.0,) * 4,
                                grid=Grid.of(CartPole())),
                          0, {"setups": 1, "seed": 0, "perturbation": 0})
    assert cart["plant"]["x0"] == 0.0 and isinstance(cart["plant"]["x0"], float)
    assert isinstance(cart["robustness"]["perturbation"], float)


@given(st.floats(0.01, 100).filter(lambda v: v != 1.0))
def test_every_number_changing_value_changes_the_identity(m):
    base = identity.of(Setup(), 0, {"setups": 10, "seed": 0, "perturbation": 0.05})
    assert identity.of(Setup(plant=Pendulum(m=m)), 0, {"setups": 10, "seed": 0, "perturbation": 0.05}) != base


def test_boundaries_a_property_run_may_miss():
    """Hand-computed cases at the edges: integer p-values, constant groups, a pooled sd of exactly 1, one value."""
    assert stats.holm([0, 1]).tolist() == [0.0, 1.0] and stats.holm([1, 0, 0]).tolist() == [1.0, 0.0, 0.0]
    assert math.isnan(stats.hedges_g([1.0, 1.0], [2.0, 2.0]))  # constant groups: no pooled sd
    assert math.isnan(stats.hedges_g([1.710938] * 2, [1.710938] * 3))  # numpy's variance of these is 1e-32, not 0
    assert stats.hedges_g([0.0, 1.0, 2.0], [5.0, 6.0, 7.0]) == pytest.approx(-5 * (1 - 3 / 15))  # pooled sd 1
    assert math.isnan(stats.hedges_g([1.0], [2.0, 3.0])) and math.isnan(stats.hedges_g([1.0, 2.0], [3.0]))
    assert stats.mean_sd([3.0])[0] == 3.0 and math.isnan(stats.mean_sd([3.0])[1])
    assert stats.bootstrap_ci([0.0, 1.0, 1.0, 1.0], n_resamples=999)[1] <= 1.0


@given(st.lists(st.one_of(finite, st.just(math.nan)), max_size=16))
def test_iqm_is_the_mean_between_the_quartile_cuts(x):
    v = sorted(_values(x))
    got = stats.iqm(x)
    if not v:
        assert math.isnan(got)
        return
    cut = len(v) // 4  # int(n / 4) from each end
    middle = v[cut:len(v) - cut]
    assert got == pytest.approx(sum(middle) / len(middle), rel=1e-9, abs=1e-6)
    arr = np.asarray([v, v[::-1]])
    assert stats.iqm(arr, axis=-1) == pytest.approx([got, got], rel=1e-9, abs=1e-6)  # the vectorised form


@given(st.lists(st.one_of(small_ints, st.just(math.nan)), max_size=10),
       st.lists(st.one_of(small_ints, st.just(math.nan)), max_size=10))
def test_probability_of_improvement_counts_the_pairs(a, b):
    va, vb = _values(a), _values(b)
    got = stats.probability_of_improvement(a, b)
    if not va or not vb:
        assert math.isnan(got)
        return
    wins = sum(1.0 if x > y else 0.5 if x == y else 0.0 for x in va for y in vb)
    assert got == pytest.approx(wins / (len(va) * len(vb)), abs=1e-12)
    both = stats.probability_of_improvement(np.asarray([va, va]), np.asarray([vb, vb]), axis=-1)
    assert both.tolist() == pytest.approx([got, got], abs=1e-12)
    assert stats.probability_of_improvement(b, a) == pytest.approx(1 - got, abs=1e-12) if va and vb else True


@given(st.lists(st.one_of(small_ints, st.just(math.nan)), max_size=9),
       st.lists(st.one_of(small_ints, st.just(math.nan)), max_size=9),
       st.sampled_from(["percentile", "basic"]))
@settings(max_examples=25)
def test_the_stratified_bootstrap_is_scipys_on_each_sample_alone(a, b, method):
    """Against scipy.stats.bootstrap called on the NaN-free samples with the same seed; its reasons otherwise."""
    def diff(x, y, axis=-1):
        return np.mean(x, axis=axis) - np.mean(y, axis=axis)

    lo, hi, why = stats.bootstrap_interval(diff, a, b, n_resamples=199, seed=3, method=method, vectorized=True)
    va, vb = _values(a), _values(b)
    if len(va) < 2 or len(vb) < 2:
        assert math.isnan(lo) and math.isnan(hi) and why.startswith("fewer than 2 values in sample")
        assert why.endswith("1" if len(va) < 2 else "2")
        return
    if max(va) == min(va) and max(vb) == min(vb):
        assert lo == hi == va[0] - vb[0] and why is None
        return
    res = scipy.stats.bootstrap((np.asarray(va), np.asarray(vb)), diff, n_resamples=199, method=method,
                                vectorized=True, paired=False, rng=np.random.default_rng(3))
    assert why is None and (lo, hi) == pytest.approx(tuple(res.confidence_interval), abs=1e-9)
    assert stats.bootstrap_interval(diff, a, b, n_resamples=199, seed=3, method=method, vectorized=True,
                                    confidence=0.5)[1] <= hi + 1e-9  # a narrower interval for less confidence


@given(st.integers(2, 60), st.floats(0.1, 5), st.floats(0.1, 4), st.floats(0.1, 4))
@settings(max_examples=30)
def test_welch_power_is_the_noncentral_t_tail_and_grows_with_n(n, diff, var_a, var_b):
    se = math.sqrt((var_a + var_b) / n)
    df = (n - 1) * (var_a + var_b) ** 2 / (var_a**2 + var_b**2)
    crit = scipy.stats.t.ppf(0.975, df)
    # both tails by their definition: P(T > crit) + P(T < -crit), the lower one integrated where scipy's cdf is NaN
    lower = scipy.stats.nct.cdf(-crit, df, diff / se)
    if math.isnan(lower):
        lower = scipy.integrate.quad(lambda t: scipy.stats.nct.pdf(t, df, diff / se), -np.inf, -crit)[0]
    expected = scipy.stats.nct.sf(crit, df, diff / se) + lower
    assert stats.welch_power(n, diff, var_a, var_b) == pytest.approx(expected, rel=1e-9, abs=1e-12)
    assert stats.welch_power(n, -diff, var_a, var_b) == pytest.approx(expected, rel=1e-9)  # two-sided
    assert stats.welch_power(n + 5, diff, var_a, var_b) >= stats.welch_power(n, diff, var_a, var_b) - 1e-12


@given(st.floats(1e-4, 1.0))
def test_a_printed_p_falls_on_the_side_of_005_that_p_does(p):
    text = stats.p_text(p)
    assert (float(text) < 0.05) == (p < 0.05) and len(text) >= 6  # four decimals at least
    assert stats.p_text(0.049964) == "0.04996" and stats.p_text(0.05) == "0.0500"
    assert stats.p_text(0.04999999) == "0.04999999" and stats.p_text(3e-5) == "< 1e-4"
    assert stats.p_text(math.nan) == "n/a" and stats.p_text(None) == "n/a"


pairs = st.lists(st.tuples(st.one_of(small_ints, st.just(math.nan)), st.one_of(small_ints, st.just(math.nan))),
                 max_size=10)


@given(pairs, st.sampled_from(["t", "wilcoxon"]))
def test_a_paired_test_drops_pairs_with_a_nan_and_is_the_textbook_one(rows, test):
    a, b = [r[0] for r in rows], [r[1] for r in rows]
    r = stats.paired(a, b, test)
    d = [x - y for x, y in rows if not (math.isnan(x) or math.isnan(y))]
    assert r.n == len(d)
    if not d:
        assert math.isnan(r.mean_diff) and math.isnan(r.median_diff) and math.isnan(r.p)
    else:
        assert r.mean_diff == pytest.approx(statistics.fmean(d)) and r.median_diff == statistics.median(d)
    if len(d) < 2:
        assert math.isnan(r.p) and r.reason == "fewer than 2 pairs with a value on both sides"
    elif all(v == 0 for v in d):
        assert math.isnan(r.p) and r.reason == "no difference in any pair"
    elif test == "t" and max(d) == min(d):
        assert math.isnan(r.p) and r.reason.startswith("every pair differs by the same amount")
    elif test == "t":
        t = statistics.fmean(d) / (statistics.stdev(d) / math.sqrt(len(d)))
        assert r.reason is None and r.p == pytest.approx(2 * scipy.stats.t.sf(abs(t), len(d) - 1), rel=1e-9)
    else:
        assert r.reason is None and r.p == pytest.approx(scipy.stats.wilcoxon(d).pvalue, rel=1e-12)
    assert 0 <= r.p <= 1 if r.reason is None else True


def test_a_paired_test_says_why_not_for_unequal_lengths_and_refuses_an_unknown_test():
    r = stats.paired([1.0, 2.0, 3.0], [1.0, 2.0])
    assert math.isnan(r.p) and math.isnan(r.mean_diff) and r.n == 0
    assert r.reason == "a and b differ in length (3 vs 2)"
    with pytest.raises(ValueError, match="test must be 't' or 'wilcoxon', not 'z'"):
        stats.paired([1.0, 2.0, 4.0], [0.0, 0.5, 1.0], "z")


@given(st.lists(st.floats(-5, 5).map(lambda v: round(v, 3)), min_size=2, max_size=8),
       st.lists(st.floats(-5, 5).map(lambda v: round(v, 3)), min_size=2, max_size=8), st.floats(0.5, 0.95))
@settings(max_examples=30)
def test_the_sessions_for_a_power_are_the_smallest_n_that_reach_it(a, b, power):
    n, why = stats.welch_power_n(a, b, power)
    va, vb = statistics.variance(a), statistics.variance(b)
    diff = statistics.fmean(a) - statistics.fmean(b)
    if va == 0 and vb == 0:
        assert math.isnan(n) and why == "no variance in either group"
        return
    if abs(diff) <= 1e-12 * max(abs(statistics.fmean(a)), abs(statistics.fmean(b)), 1e-300):
        assert math.isnan(n) and why.startswith("no observed difference")
        return
    if why is not None:  # beyond MAX_POWER_N: the brute force below would not end
        assert why.startswith("more than") and math.isnan(n)
        return
    assert n >= 2 and stats.welch_power(n, diff, va, vb) >= power
    assert n == 2 or stats.welch_power(n - 1, diff, va, vb) < power  # the smallest
    assert stats.welch_power_n([1.0], b)[1] == "fewer than 2 sessions with a value"


def test_the_paired_tests_reasons_at_their_boundaries():
    """Each branch once, by hand: the cases a derandomized run may not draw."""
    same = stats.paired([1.0, 2.0, math.nan], [1.0, 2.0, 5.0])
    assert math.isnan(same.p) and same.mean_diff == 0.0 and same.median_diff == 0.0 and same.n == 2
    assert same.reason == "no difference in any pair"
    shift = stats.paired([2.0, 3.0, 4.0], [1.0, 2.0, 3.0])
    assert math.isnan(shift.p) and shift.mean_diff == 1.0 and shift.median_diff == 1.0 and shift.n == 3
    assert shift.reason == "every pair differs by the same amount (no variance)"
    w = stats.paired([2, 3, 5, 9, 4, 8], [1, 1, 1, 1, 1, 1], "wilcoxon")  # ints welcome; exact p: 2 / 2^6
    assert w.p == pytest.approx(2 / 64) and w.n == 6 and w.mean_diff == pytest.approx(25 / 6) and w.reason is None
    one = stats.paired([math.nan, 2.0], [1.0, 1.0])
    assert one.n == 1 and one.mean_diff == 1.0 and one.reason.startswith("fewer than 2 pairs")
    loss = stats.paired([1.0, 1.0 + 1e-15, 1.0 + 2e-15], [0.0, 0.0, 0.0])  # scipy warns of precision loss
    assert math.isnan(loss.p) and loss.n == 3 and loss.mean_diff == pytest.approx(1.0) and loss.median_diff > 1
    assert loss.reason == "differences nearly identical (scipy warns of precision loss)"
    flags = stats.paired([True, True, False], [False, False, False], "wilcoxon")  # booleans as 1 and 0
    assert flags.p == pytest.approx(0.5) and flags.mean_diff == pytest.approx(2 / 3) and flags.median_diff == 1.0
    unequal = stats.paired([1.0, 2.0], [1.0])
    assert math.isnan(unequal.median_diff) and math.isnan(unequal.mean_diff) and math.isnan(unequal.p)
    t = stats.paired([1, 2, 4], [0, 0, 1])  # d = 1, 2, 3: t = 2 / (1 / sqrt 3)
    assert t.p == pytest.approx(2 * scipy.stats.t.sf(2 * math.sqrt(3), 2)) and t.median_diff == 2.0


@given(st.lists(st.one_of(small_ints, st.just(math.nan)), min_size=2, max_size=12), st.integers(0, 5))
@settings(max_examples=25)
def test_the_bca_interval_is_scipys_seeded_one(x, seed):
    v = np.asarray(_values(x))
    assume(len(v) >= 2 and np.ptp(v) > 0)
    lo, hi = stats.bootstrap_ci(x, n_resamples=499, seed=seed)
    res = scipy.stats.bootstrap((v,), np.mean, confidence_level=0.95, n_resamples=499, method="BCa",
                                rng=np.random.default_rng(seed))
    expected = tuple(res.confidence_interval)
    if all(math.isfinite(e) for e in expected):
        assert (lo, hi) == pytest.approx(expected, rel=1e-12, abs=1e-12)
    narrow = stats.bootstrap_ci(x, confidence=0.5, n_resamples=499, seed=seed)
    assert lo - 1e-9 <= narrow[0] <= narrow[1] <= hi + 1e-9
