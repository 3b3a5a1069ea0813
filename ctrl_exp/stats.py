"""Statistics as small pure functions over per-session arrays (NaN = no value for that session).

Each returns numbers or a reason why there is none: the report says "n/a" and why, never invents.
"""

from __future__ import annotations

import math
import warnings
from typing import NamedTuple

import numpy as np
import scipy.stats

ALPHA = 0.05


def p_text(p, alpha: float = ALPHA) -> str:
    """A p-value as the rule reads it: four decimals, and as many more as it takes for the printed number to fall on
    the same side of alpha as p itself (0.049964 is "0.04996", never "0.0500" printed bold); "< 1e-4" below that,
    "n/a" where there is none."""
    if p is None or not math.isfinite(p):
        return "n/a"
    if p < 1e-4:
        return "< 1e-4"
    for digits in range(4, 18):
        text = f"{p:.{digits}f}"
        if (float(text) < alpha) == (p < alpha):
            return text
    return repr(p)


def clean(x) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    return x[~np.isnan(x)]


def mean_sd(x) -> tuple[float, float]:
    """Mean and sample standard deviation (ddof = 1); sd is NaN for fewer than 2 values."""
    x = clean(x)
    if len(x) == 0:
        return math.nan, math.nan
    return float(x.mean()), float(x.std(ddof=1)) if len(x) > 1 else math.nan


def welch(a, b) -> tuple[float, str | None]:
    """Two-sided Welch's t-test p-value (scipy, unequal variances), or (NaN, reason)."""
    a, b = clean(a), clean(b)
    if len(a) < 2 or len(b) < 2:
        return math.nan, "fewer than 2 sessions with a value"
    if np.ptp(a) == 0 and np.ptp(b) == 0:
        return math.nan, "no variance in either group"
    with warnings.catch_warnings():
        # scipy warns of precision loss when one group is constant; Welch's denominator then comes from the
        # other group's variance alone, which is well defined
        warnings.simplefilter("ignore", RuntimeWarning)
        p = float(scipy.stats.ttest_ind(a, b, equal_var=False).pvalue)
    if math.isnan(p):
        return math.nan, "scipy gives no p-value for these values"
    return p, None


def holm(p) -> np.ndarray:
    """Holm-Bonferroni adjusted p-values over one family; NaN entries are left out of the family."""
    p = np.asarray(p, dtype=float)
    out = np.full_like(p, np.nan)
    idx = np.flatnonzero(~np.isnan(p))
    m = len(idx)
    if m == 0:
        return out
    order = idx[np.argsort(p[idx], kind="stable")]
    adjusted = np.maximum.accumulate((m - np.arange(m)) * p[order])
    out[order] = np.minimum(adjusted, 1.0)
    return out


def hedges_g(a, b) -> float:
    """Standardised mean difference (a - b) / pooled sd, with Hedges' small-sample correction."""
    a, b = clean(a), clean(b)
    n1, n2 = len(a), len(b)
    if n1 < 2 or n2 < 2:
        return math.nan
    if np.ptp(a) == 0 and np.ptp(b) == 0:  # no spread: numpy's variance of 3 equal values can be 1e-32, not 0,
        return math.nan  # and g of two equal constants came out 0.73
    pooled = math.sqrt(((n1 - 1) * a.var(ddof=1) + (n2 - 1) * b.var(ddof=1)) / (n1 + n2 - 2))
    if pooled == 0:
        return math.nan
    return float((a.mean() - b.mean()) / pooled * (1 - 3 / (4 * (n1 + n2) - 9)))


def bootstrap_ci(x, confidence: float = 0.95, n_resamples: int = 9999, seed: int = 0) -> tuple[float, float]:
    """Bootstrap (BCa, scipy) confidence interval of the mean; NaN for fewer than 2 values, a point when
    every value is the same."""
    x = clean(x)
    if len(x) < 2:
        return math.nan, math.nan
    if np.ptp(x) == 0:
        return float(x[0]), float(x[0])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # BCa warns on near-degenerate samples; the interval is still given
        res = scipy.stats.bootstrap((x,), np.mean, confidence_level=confidence, n_resamples=n_resamples,
                                    method="BCa", rng=np.random.default_rng(seed))
    lo, hi = res.confidence_interval
    if not (math.isfinite(lo) and math.isfinite(hi)):
        res = scipy.stats.bootstrap((x,), np.mean, confidence_level=confidence, n_resamples=n_resamples,
                                    method="percentile", rng=np.random.default_rng(seed))
        lo, hi = res.confidence_interval
    return float(lo), float(hi)


# ---- beside the paper's rule: power, robust summaries, paired tests ------------------------------
MAX_POWER_N = 1_000_000  # sessions per group beyond which welch_power_n gives up


def welch_power(n: int, mean_diff: float, var_a: float, var_b: float, alpha: float = ALPHA) -> float:
    """Power of a two-sided Welch t-test with n sessions in each group, when the true means differ by
    mean_diff and the true variances are var_a and var_b.

    With equal n the statistic is T = (mean_a - mean_b) / sqrt((var_a + var_b) / n), noncentral t with
    noncentrality mean_diff / sqrt((var_a + var_b) / n) and the Welch-Satterthwaite degrees of freedom
    (n - 1) (var_a + var_b)^2 / (var_a^2 + var_b^2); power = P(|T| > t_{1 - alpha/2, df}).
    """
    se = math.sqrt((var_a + var_b) / n)
    df = (n - 1) * (var_a + var_b) ** 2 / (var_a**2 + var_b**2)
    nc = abs(mean_diff) / se
    crit = scipy.stats.t.ppf(1 - alpha / 2, df)
    # the lower tail P(T < -crit) as P(T' > crit), T' of noncentrality -nc (T' = -T): scipy's nct.cdf(-crit, df, nc)
    # is NaN for a large noncentrality (n = 6, a difference of 5 sd: nc = 8.7), which made the power NaN
    return float(scipy.stats.nct.sf(crit, df, nc) + scipy.stats.nct.sf(crit, df, -nc))


def welch_power_n(a, b, power: float = 0.8, alpha: float = ALPHA) -> tuple[float, str | None]:
    """Sessions per group a two-sided Welch test at level alpha needs for the given power, if the true
    difference of means and the true variances were the observed ones (sample variances, ddof = 1),
    with the same number of sessions in both groups (see welch_power). The smallest n >= 2 that
    reaches the power, or (NaN, reason).

    It says whether "not significant" means "about equal" (n far beyond what was run) or "too few
    sessions to tell" (n a little beyond it). The observed effect is itself uncertain with few
    sessions: the figure is a guide, not a guarantee.
    """
    a, b = clean(a), clean(b)
    if len(a) < 2 or len(b) < 2:
        return math.nan, "fewer than 2 sessions with a value"
    diff, va, vb = float(a.mean() - b.mean()), float(a.var(ddof=1)), float(b.var(ddof=1))
    if va == 0 and vb == 0:
        return math.nan, "no variance in either group"
    if diff == 0 or abs(diff) <= 1e-12 * max(abs(a.mean()), abs(b.mean())):
        return math.nan, "no observed difference: no number of sessions detects it"
    if welch_power(2, diff, va, vb, alpha) >= power:
        return 2, None
    hi = 4
    while welch_power(hi, diff, va, vb, alpha) < power:
        if hi >= MAX_POWER_N:
            return math.nan, f"more than {MAX_POWER_N:,} sessions per group"
        hi = min(2 * hi, MAX_POWER_N)
    lo = hi // 2  # power(lo) < power <= power(hi); power grows with n
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if welch_power(mid, diff, va, vb, alpha) >= power:
            hi = mid
        else:
            lo = mid
    return hi, None


def iqm(x, axis=None):
    """Interquartile mean: the mean of the values left after cutting int(n / 4) from each end
    (``scipy.stats.trim_mean(x, 0.25)``; rliable weights a fractional quartile in, this does not).
    1-D input: NaN values are left out, NaN when none is left. With axis (as scipy.stats.bootstrap
    calls it): no NaN handling, an array out."""
    if axis is not None:
        return scipy.stats.trim_mean(np.asarray(x, dtype=float), 0.25, axis=axis)
    x = clean(x)
    return float(scipy.stats.trim_mean(x, 0.25)) if len(x) else math.nan


def probability_of_improvement(a, b, axis=None):
    """P(X_a > X_b) + 0.5 P(X_a = X_b) over all pairs of a session of a and a session of b: the
    Mann-Whitney U of a divided by n_a n_b. "Improvement" means larger: for a metric where lower is
    better, pass (b, a). 1-D input: NaN values are left out, NaN when a group has none. With axis
    (as scipy.stats.bootstrap calls it, axis = -1): no NaN handling, an array out."""
    if axis is not None:
        a, b = np.moveaxis(np.asarray(a, float), axis, -1), np.moveaxis(np.asarray(b, float), axis, -1)
        d = a[..., :, None] - b[..., None, :]
        return ((d > 0) + 0.5 * (d == 0)).mean(axis=(-2, -1))
    a, b = clean(a), clean(b)
    if len(a) == 0 or len(b) == 0:
        return math.nan
    d = a[:, None] - b[None, :]
    return float(((d > 0) + 0.5 * (d == 0)).mean())


def bootstrap_interval(stat, *samples, confidence: float = 0.95, n_resamples: int = 9999, seed: int = 0,
                       method: str = "percentile", vectorized: bool = False) -> tuple[float, float, str | None]:
    """Bootstrap confidence interval (scipy.stats.bootstrap) of stat(*samples), stratified: each
    sample is resampled on its own, with its own size (what scipy does with several samples, and
    what rliable calls the stratified bootstrap). NaN values are dropped from each sample first.
    Seeded: rng = numpy.random.default_rng(seed). method: "percentile" (rliable's), "basic" or "BCa".
    vectorized=True when stat takes an axis argument (iqm, probability_of_improvement do): much faster.

    Returns (low, high, None), or (NaN, NaN, reason); a point when every resample gives the same value.
    """
    data = [clean(s) for s in samples]
    if not data:
        return math.nan, math.nan, "no sample"
    for i, s in enumerate(data):
        if len(s) < 2:
            return math.nan, math.nan, f"fewer than 2 values in sample {i + 1}"
    if all(np.ptp(s) == 0 for s in data):
        value = float(stat(*data))
        return value, value, None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # degenerate bootstrap distributions warn; checked below
        res = scipy.stats.bootstrap(tuple(data), stat, n_resamples=n_resamples, confidence_level=confidence,
                                    method=method, vectorized=vectorized, paired=False,
                                    rng=np.random.default_rng(seed))
    lo, hi = (float(v) for v in res.confidence_interval)
    if not (math.isfinite(lo) and math.isfinite(hi)):
        dist = res.bootstrap_distribution
        if np.all(np.isfinite(dist)) and np.ptp(dist) == 0:  # every resample gives the same value
            return float(dist.flat[0]), float(dist.flat[0]), None
        return math.nan, math.nan, f"the {method} interval is not finite (degenerate bootstrap distribution)"
    return lo, hi, None


class Paired(NamedTuple):
    """A paired comparison: p-value (NaN when there is none), mean and median of a - b over the pairs
    used, the number of pairs, and why there is no p-value (None when there is one)."""

    p: float
    mean_diff: float
    median_diff: float
    n: int
    reason: str | None


def paired(a, b, test: str = "t") -> Paired:
    """Two-sided paired test of a against b, element i of a paired with element i of b (e.g. the same
    session, or the same robustness design row); pairs with a NaN on either side are dropped.
    test: "t" (scipy.stats.ttest_rel) or "wilcoxon" (scipy.stats.wilcoxon, signed-rank; zero
    differences dropped, exact p for small samples)."""
    a, b = np.asarray(a, dtype=float).ravel(), np.asarray(b, dtype=float).ravel()
    if len(a) != len(b):
        return Paired(math.nan, math.nan, math.nan, 0, f"a and b differ in length ({len(a)} vs {len(b)})")
    keep = ~(np.isnan(a) | np.isnan(b))
    d = a[keep] - b[keep]
    n = len(d)
    mean_diff = float(d.mean()) if n else math.nan
    median_diff = float(np.median(d)) if n else math.nan
    if n < 2:
        return Paired(math.nan, mean_diff, median_diff, n, "fewer than 2 pairs with a value on both sides")
    if np.all(d == 0):
        return Paired(math.nan, mean_diff, median_diff, n, "no difference in any pair")
    if test == "t" and np.ptp(d) == 0:
        return Paired(math.nan, mean_diff, median_diff, n, "every pair differs by the same amount (no variance)")
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        try:
            if test == "t":
                p = scipy.stats.ttest_rel(a[keep], b[keep]).pvalue
            elif test == "wilcoxon":
                p = scipy.stats.wilcoxon(d).pvalue
            else:
                raise ValueError(f"test must be 't' or 'wilcoxon', not {test!r}")
        except RuntimeWarning:
            return Paired(math.nan, mean_diff, median_diff, n, "differences nearly identical (scipy warns of "
                          "precision loss)")
    return Paired(float(p), mean_diff, median_diff, n, None)
