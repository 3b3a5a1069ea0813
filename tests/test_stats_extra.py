"""The statistics beside the paper's rule (ctrl_exp.stats): power of Welch's test, interquartile mean,
probability of improvement, the stratified bootstrap and paired tests, against hand calculations and
scipy computed independently."""

import math

import numpy as np
import pytest
import scipy.stats

from ctrl_exp import stats


# ---- power --------------------------------------------------------------------------------------
def _power_by_hand(n, a, b, alpha=0.05):
    """Two-sided Welch power with n per group at the observed means and variances, noncentral t."""
    va, vb = np.var(a, ddof=1), np.var(b, ddof=1)
    se = math.sqrt(va / n + vb / n)
    df = (va / n + vb / n) ** 2 / ((va / n) ** 2 / (n - 1) + (vb / n) ** 2 / (n - 1))  # Welch-Satterthwaite
    nc = abs(np.mean(a) - np.mean(b)) / se
    t = scipy.stats.t.ppf(1 - alpha / 2, df)
    return scipy.stats.nct.sf(t, df, nc) + scipy.stats.nct.cdf(-t, df, nc)


def test_power_textbook_value():
    """Cohen's d = 1, two-sided alpha = 0.05, 80% power: 17 per group (Cohen 1988, Table 2.4.1)."""
    a, b = [0.0, 1.0, 2.0], [1.0, 2.0, 3.0]  # sd 1 each, means 1 apart
    assert stats.welch_power_n(a, b) == (17, None)
    # d = 0.5 needs 64 per group
    assert stats.welch_power_n([0.0, 1.0, 2.0], [0.5, 1.5, 2.5]) == (64, None)


def test_power_n_is_the_smallest_that_reaches_80_percent():
    a = np.array([1137, 900, 1400, 1250, 1010, 980, 1320, 1190, 1060, 1120.0])
    b = np.array([1021, 760, 1300, 1500, 880, 700, 1150, 990, 1240, 670.0])
    assert scipy.stats.ttest_ind(a, b, equal_var=False).pvalue > 0.05  # the case the figure is for
    n, why = stats.welch_power_n(a, b)
    assert why is None and n > len(a)
    assert _power_by_hand(n, a, b) >= 0.8 > _power_by_hand(n - 1, a, b)
    # a Monte Carlo of the test itself at that n: normal data with the observed means and sds
    rng = np.random.default_rng(1)
    sims = 20000
    x = rng.normal(a.mean(), a.std(ddof=1), (sims, n))
    y = rng.normal(b.mean(), b.std(ddof=1), (sims, n))
    rejected = (scipy.stats.ttest_ind(x, y, axis=1, equal_var=False).pvalue < 0.05).mean()
    assert rejected == pytest.approx(0.8, abs=0.02)
    # other levels follow the same rule
    n90, _ = stats.welch_power_n(a, b, power=0.9, alpha=0.01)
    assert _power_by_hand(n90, a, b, 0.01) >= 0.9 > _power_by_hand(n90 - 1, a, b, 0.01) and n90 > n


def test_power_degenerate_cases_give_a_reason():
    assert stats.welch_power_n([1.0], [1.0, 2.0])[1] == "fewer than 2 sessions with a value"
    assert stats.welch_power_n([1.0, 1.0], [2.0, 2.0])[1] == "no variance in either group"
    n, why = stats.welch_power_n([0.0, 1.0, 2.0], [2.0, 1.0, 0.0])
    assert math.isnan(n) and "no observed difference" in why
    n, why = stats.welch_power_n([0.0, 1.0, 2.0], [0.0, 1.0, 2.000001])
    assert math.isnan(n) and "more than" in why
    # a huge effect: the smallest n the test allows
    assert stats.welch_power_n([0.0, 0.1, 0.2], [100.0, 100.1, 100.2]) == (2, None)
    # NaN sessions are left out
    assert stats.welch_power_n([0.0, 1.0, 2.0, math.nan], [1.0, 2.0, 3.0]) == (17, None)


# ---- IQM and probability of improvement ----------------------------------------------------------
def test_iqm_by_hand():
    # 8 values: a quarter (2) cut from each end, the mean of the middle four
    assert stats.iqm([400, 1, 300, 2, 3, 200, 4, 100]) == pytest.approx((3 + 4 + 100 + 200) / 4)
    # 10 values: int(10 / 4) = 2 cut from each end
    assert stats.iqm([10, 1, 2, 3, 4, 5, 6, 7, 8, -50, math.nan]) == pytest.approx((2 + 3 + 4 + 5 + 6 + 7) / 6)
    assert math.isnan(stats.iqm([math.nan]))
    rows = np.array([[1, 2, 3, 100.0], [5, 5, 6, -9]])
    np.testing.assert_allclose(stats.iqm(rows, axis=-1), [2.5, 5.0])


def test_probability_of_improvement_by_hand():
    a, b = [1.0, 2.0, 3.0], [2.0, 2.0, 0.0]
    # pairs (a_i, b_j): 1 beats only 0 (1); 2 ties twice and beats 0 (0.5 + 0.5 + 1); 3 beats all three (3)
    assert stats.probability_of_improvement(a, b) == pytest.approx(6 / 9)
    assert stats.probability_of_improvement(b, a) == pytest.approx(3 / 9)
    assert math.isnan(stats.probability_of_improvement(a, [math.nan]))
    rng = np.random.default_rng(0)
    x, y = rng.integers(0, 5, 12).astype(float), rng.integers(0, 5, 9).astype(float)  # with ties
    u = scipy.stats.mannwhitneyu(x, y).statistic
    assert stats.probability_of_improvement(x, y) == pytest.approx(u / (12 * 9))
    batch_x, batch_y = rng.normal(size=(4, 6)), rng.normal(size=(4, 5))
    np.testing.assert_allclose(stats.probability_of_improvement(batch_x, batch_y, axis=-1),
                               [stats.probability_of_improvement(p, q) for p, q in zip(batch_x, batch_y)])


# ---- the stratified bootstrap ---------------------------------------------------------------------
def _diff(a, b, axis=-1):
    return np.mean(a, axis=axis) - np.mean(b, axis=axis)


def test_bootstrap_resamples_each_group_on_its_own():
    """a = {0, 1}, b always 10: resampled alone, mean(a) - mean(b) takes only -10, -9.5, -9 (1/4, 1/2, 1/4),
    so the 95% percentile interval is [-10, -9]; pooled resampling would mix the groups' values."""
    lo, hi, why = stats.bootstrap_interval(_diff, [0.0, 1.0], [10.0, 10.0, 10.0], vectorized=True)
    assert (lo, hi, why) == (-10.0, -9.0, None)


def test_bootstrap_seeded_and_vectorised_alike():
    rng = np.random.default_rng(3)
    a, b = rng.normal(1, 1, 10), rng.normal(0, 1, 10)
    one = stats.bootstrap_interval(stats.probability_of_improvement, a, b, n_resamples=999, seed=7)
    fast = stats.bootstrap_interval(stats.probability_of_improvement, a, b, n_resamples=999, seed=7, vectorized=True)
    assert one == stats.bootstrap_interval(stats.probability_of_improvement, a, b, n_resamples=999, seed=7)
    assert one[:2] == pytest.approx(fast[:2]) and one[2] is None
    lo, hi, _ = one
    assert 0 <= lo < stats.probability_of_improvement(a, b) < hi <= 1
    lo, hi, _ = stats.bootstrap_interval(stats.iqm, a, n_resamples=999, vectorized=True)
    assert lo < stats.iqm(a) < hi
    assert stats.bootstrap_interval(stats.iqm, a, n_resamples=999, seed=8, vectorized=True) != (lo, hi, None)


def test_bootstrap_degenerate_cases():
    assert stats.bootstrap_interval(stats.iqm, [1.0, math.nan])[2] == "fewer than 2 values in sample 1"
    assert stats.bootstrap_interval(stats.iqm, [3.0, 3.0, 3.0]) == (3.0, 3.0, None)
    # complete separation: every resample gives P = 1
    assert stats.bootstrap_interval(stats.probability_of_improvement, [5.0, 6.0], [1.0, 2.0], method="BCa",
                                    vectorized=True) == (1.0, 1.0, None)


# ---- paired tests -----------------------------------------------------------------------------------
def test_paired_t_by_hand():
    # the NaN pair is dropped: d = (1, 0.5, 1), mean 5/6, sd 1/sqrt(12), t = (5/6) / (sd / sqrt(3)) = 5
    r = stats.paired([1.0, 2.0, 3.0, math.nan], [0.0, 1.5, 2.0, 1.0])
    assert r.n == 3 and r.mean_diff == pytest.approx(5 / 6) and r.median_diff == 1.0 and r.reason is None
    assert r.p == pytest.approx(2 * scipy.stats.t.sf(5.0, 2))


def test_paired_wilcoxon_exact():
    # ten positive differences: the exact two-sided signed-rank p is 2 / 2^10
    r = stats.paired(np.arange(10.0) + 1.5, np.arange(10.0) * 0.9, test="wilcoxon")
    assert r.p == pytest.approx(2 / 1024) and r.n == 10
    r = stats.paired([1.0, 2, 3, 4, 5], [0.0, 1, 2, 3, 4], test="wilcoxon")  # equal differences are fine here
    assert r.p == pytest.approx(2 / 32)


def test_paired_degenerate_cases():
    assert stats.paired([1.0, math.nan], [2.0, 3.0]).reason == "fewer than 2 pairs with a value on both sides"
    assert stats.paired([1.0, 2.0], [1.0, 2.0]).reason == "no difference in any pair"
    r = stats.paired([1.0, 2.0, 3.0], [0.0, 1.0, 2.0])
    assert math.isnan(r.p) and r.mean_diff == 1.0 and "same amount" in r.reason
    assert "differ in length" in stats.paired([1.0], [1.0, 2.0]).reason
