"""ctrl_exp.stats at its edges, each against scipy or a hand-computed value: what a wrong constant, a flipped
comparison or a dropped argument would change (the mutation run's survivors, docs/testing.md)."""

import math

import numpy as np
import pytest
import scipy.stats

from ctrl_exp import stats


def test_mean_sd_of_two_values_and_of_one():
    mean, sd = stats.mean_sd([1.0, 3.0])
    assert mean == 2.0 and sd == pytest.approx(math.sqrt(2.0))  # ddof = 1: ((1-2)^2 + (3-2)^2) / 1
    assert stats.mean_sd([5.0, np.nan])[0] == 5.0 and math.isnan(stats.mean_sd([5.0])[1])
    assert stats.mean_sd([1.0, 2.0, 4.0])[1] == pytest.approx(np.std([1.0, 2.0, 4.0], ddof=1))


def test_clean_holm_and_paired_compute_in_floats_whatever_they_are_given():
    assert stats.clean([1, 2, 3]).dtype == np.float64 and stats.clean([True, False]).dtype == np.float64
    out = stats.holm([0, 1])
    assert out.dtype == np.float64 and list(out) == [0.0, 1.0]
    p = stats.paired([True, True, False, True], [False, False, False, True])  # bools as 0/1, never as logic
    assert p.n == 4 and p.mean_diff == 0.5 and p.median_diff == 0.5
    assert stats.probability_of_improvement(np.array([[True, False]]), np.array([[False, False]]), axis=-1)[0] \
        == 0.75
    assert stats.iqm(np.array([[1, 2, 3, 4]]), axis=-1)[0] == 2.5


# scipy's own reference call warns of precision loss with a constant group (stats.welch silences it: its p is right)
@pytest.mark.filterwarnings("ignore:Precision loss occurred:RuntimeWarning")
def test_welch_with_one_constant_group_has_a_p_and_with_two_the_reason():
    a, b = [0.0, 1.0, 0.0, 1.0], [2.0, 2.0, 2.0, 2.0]  # ptp 1 and 0: Welch's denominator from a alone
    p, why = stats.welch(a, b)
    assert why is None and p == pytest.approx(scipy.stats.ttest_ind(a, b, equal_var=False).pvalue)
    p, why = stats.welch(b, a)
    assert why is None and p == pytest.approx(scipy.stats.ttest_ind(b, a, equal_var=False).pvalue)
    p, why = stats.welch([1.0, 1.0], [3.0, 3.0])
    assert math.isnan(p) and why == "no variance in either group"
    p, why = stats.welch([0.0, 1.0], [1.0, 2.0])  # both vary by exactly 1
    assert p == pytest.approx(scipy.stats.ttest_ind([0.0, 1.0], [1.0, 2.0], equal_var=False).pvalue)


def test_the_bootstrap_defaults_are_scipys_with_9999_resamples_and_seed_0():
    x = np.array([3.1, 4.7, 2.2, 5.9, 4.4, 3.8, 6.1, 2.9])
    bca = scipy.stats.bootstrap((x,), np.mean, n_resamples=9999, method="BCa", rng=np.random.default_rng(0))
    assert stats.bootstrap_ci(x) == tuple(map(float, bca.confidence_interval))
    narrow = scipy.stats.bootstrap((x,), np.mean, confidence_level=0.9, n_resamples=9999, method="BCa",
                                   rng=np.random.default_rng(0))
    assert stats.bootstrap_ci(x, confidence=0.9) == tuple(map(float, narrow.confidence_interval))
    y = np.array([1.0, 2.5, 2.0, 4.0, 3.5])
    pct = scipy.stats.bootstrap((x, y), lambda a, b: np.mean(a) - np.mean(b), n_resamples=9999,
                                method="percentile", paired=False, rng=np.random.default_rng(0))
    got = stats.bootstrap_interval(lambda a, b: np.mean(a) - np.mean(b), x, y)
    assert got == (*map(float, pct.confidence_interval), None)
    narrow = scipy.stats.bootstrap((x, y), lambda a, b: np.mean(a) - np.mean(b), n_resamples=9999,
                                   confidence_level=0.8, method="percentile", paired=False,
                                   rng=np.random.default_rng(0))
    got = stats.bootstrap_interval(lambda a, b: np.mean(a) - np.mean(b), x, y, confidence=0.8)
    assert got[:2] == tuple(map(float, narrow.confidence_interval))


def test_a_sample_spread_by_exactly_one_is_bootstrapped_not_taken_as_a_point():
    lo, hi, why = stats.bootstrap_interval(np.mean, [0.0, 1.0, 0.0, 1.0, 1.0])
    assert why is None and lo < hi
    assert stats.bootstrap_interval(np.mean)[2] == "no sample"


def test_the_sessions_needed_for_power_are_the_smallest_n_with_that_power():
    rng = np.random.default_rng(3)
    a, b = rng.normal(0.0, 1.0, 12), rng.normal(0.6, 1.5, 12)
    n, why = stats.welch_power_n(a, b, power=0.8)
    diff, va, vb = a.mean() - b.mean(), a.var(ddof=1), b.var(ddof=1)
    assert why is None and stats.welch_power(n, diff, va, vb) >= 0.8 > stats.welch_power(n - 1, diff, va, vb)
    n9, _ = stats.welch_power_n(a, b, power=0.9, alpha=0.01)  # alpha reaches the search
    assert stats.welch_power(n9, diff, va, vb, 0.01) >= 0.9 > stats.welch_power(n9 - 1, diff, va, vb, 0.01)
    big = stats.welch_power_n([0.0, 0.1, 0.2], [5.0, 5.1, 5.2])  # power already at n = 2
    assert big[0] == 2
    n3, _ = stats.welch_power_n([0.0, 1.0, 2.0], [2.0, 3.0, 4.0], power=0.5)
    assert stats.welch_power(n3, -2.0, 1.0, 1.0) >= 0.5 > stats.welch_power(n3 - 1, -2.0, 1.0, 1.0)
    same = stats.welch_power_n([1.0, 2.0, 3.0], [3.0, 1.0, 2.0])  # equal means: no n gives power
    assert math.isinf(same[0]) or math.isnan(same[0])


def test_welch_says_why_when_scipy_gives_no_p():
    p, why = stats.welch([1.7e308, 1.7e308, 1.6e308], [1.0, 2.0, 3.0])  # the variance overflows: scipy's p is NaN
    assert math.isnan(p) and why == "scipy gives no p-value for these values"


def test_a_bootstrap_whose_every_resample_gives_one_value_is_that_point():
    x = np.array([3.1, 4.7, 2.2, 5.9, 4.4])  # BCa of a constant statistic is NaN; the interval is the point
    assert stats.bootstrap_interval(lambda a: 1.0, x, method="BCa") == (1.0, 1.0, None)


_SUBNORMAL = [0.0, 0.0, 5e-324, 5e-324]  # the mean (half the smallest subnormal) rounds to 0: no resample's is below
_ULP = [1.0, 1.0, 1.0, float(np.nextafter(1.0, 2.0))]  # the mean rounds to 1.0: the same at an ordinary scale
# the same, 19 ones and one 7 ulp above: at 90% its percentile interval's upper end is 2 ulp above 1 with 999
# resamples and 1 ulp with 9999 (found by a scan), so the number of resamples is seen to reach the fallback
_BORDERLINE = [1.0] * 19 + [1.0 + 7 * float(np.spacing(1.0))]


@pytest.mark.parametrize("x, confidence, seed", [(_SUBNORMAL, 0.95, 0), (_SUBNORMAL, 0.5, 3), (_ULP, 0.95, 0),
                                                 (_ULP, 0.5, 3), (_BORDERLINE, 0.9, 0)])
def test_a_sample_whose_bca_interval_is_nan_gets_scipys_percentile_interval(x, confidence, seed):
    """BCa's bias correction is infinite when no resample's mean falls below the sample's (here by rounding): scipy
    gives NaN bounds, and bootstrap_ci falls back to the percentile interval of the same resamples."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        bca = scipy.stats.bootstrap((np.array(x),), np.mean, confidence_level=confidence, n_resamples=999,
                                    method="BCa", rng=np.random.default_rng(seed)).confidence_interval
    assert math.isnan(bca.low) and math.isnan(bca.high)
    percentile = scipy.stats.bootstrap((np.array(x),), np.mean, confidence_level=confidence, n_resamples=999,
                                       method="percentile", rng=np.random.default_rng(seed)).confidence_interval
    got = stats.bootstrap_ci(x, confidence=confidence, n_resamples=999, seed=seed)
    assert got == (percentile.low, percentile.high) and min(x) <= got[0] <= got[1] <= max(x)


def _two_pairs(d: float) -> tuple[list, list]:
    """Two groups of two, each of variance 1 (ddof = 1), their means d apart."""
    s = math.sqrt(0.5)
    return [-s, s], [d - s, d + s]


def _smallest(a, b, power=0.8, alpha=0.05) -> bool:
    """welch_power_n's n is the smallest n >= 2 with that power, by welch_power at n and n - 1."""
    n, why = stats.welch_power_n(a, b, power=power, alpha=alpha)
    a, b = np.asarray(a, float), np.asarray(b, float)
    diff, va, vb = a.mean() - b.mean(), a.var(ddof=1), b.var(ddof=1)
    return why is None and stats.welch_power(n, diff, va, vb, alpha) >= power and \
        (n == 2 or stats.welch_power(n - 1, diff, va, vb, alpha) < power)


@pytest.mark.parametrize("a, b, power, alpha, n", [
    (*_two_pairs(3.25), 0.8, 0.05, 3),  # power at 2 short of 0.8, at 3 beyond it: the first step of the search
    (*_two_pairs(6.0), 0.8, 0.01, 3),  # at alpha 0.05 two would do; at 0.01 they do not
    (*_two_pairs(0.5), 0.8, 0.01, 96),  # at alpha 0.05 the doubling would stop at 64, short of 0.01's answer
    ([0.0, 0.001], [100.0, 200.0], 0.8, 0.05, None),  # a wide second group: its variance decides
])
def test_the_sessions_needed_are_the_smallest_n_at_the_boundaries_of_the_search(a, b, power, alpha, n):
    assert _smallest(a, b, power, alpha)
    if n is not None:
        assert stats.welch_power_n(a, b, power=power, alpha=alpha)[0] == n
    else:
        assert stats.welch_power_n(a, b, power=power, alpha=alpha)[0] > 2


def test_an_observed_difference_of_exactly_one_is_a_difference_and_a_relative_1e_12_is_none():
    assert _smallest([1.0, 2.0], [0.0, 1.0])  # diff = 1.0
    big = [1e6, 1e6 + 1.0]
    n, why = stats.welch_power_n(big, [v + 1e-7 for v in big])  # 1e-13 of the means: rounding, not a difference
    assert math.isnan(n) and why == "no observed difference: no number of sessions detects it"


def test_a_bca_interval_that_is_not_finite_over_a_spread_distribution_is_refused_not_a_point():
    """The rounding sample above through bootstrap_interval with method BCa: its resamples' means take two values, so
    the interval is refused with the reason, not reported as the first resample's value."""
    lo, hi, why = stats.bootstrap_interval(np.mean, _ULP, method="BCa", n_resamples=999)
    assert math.isnan(lo) and math.isnan(hi)
    assert why == "the BCa interval is not finite (degenerate bootstrap distribution)"


def test_a_power_exactly_at_the_target_is_enough_at_each_step_of_the_search():
    """The target set to the power welch_power itself gives at n = 2, 3 (found by the bisection) and 4 (where the
    doubling stops): that n is the answer, since 'reaches the power' is >=."""
    a, b = _two_pairs(1.5)
    diff, va, vb = np.mean(a) - np.mean(b), np.var(a, ddof=1), np.var(b, ddof=1)
    for n in (2, 3, 4):
        assert stats.welch_power_n(a, b, power=stats.welch_power(n, diff, va, vb))[0] == n


def test_a_difference_of_exactly_1e_12_of_the_larger_mean_is_no_difference():
    a, b = [1e12 - 1.0, 1e12 + 1.0], [1e12 - 2.0, 1e12]  # means 1e12 and 1e12 - 1: 1e-12 * 1e12 is 1.0 exactly
    n, why = stats.welch_power_n(a, b)
    assert math.isnan(n) and why == "no observed difference: no number of sessions detects it"
