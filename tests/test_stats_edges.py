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
