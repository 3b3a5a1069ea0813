"""Statistics as small pure functions over per-session arrays (NaN = no value for that session).

Each returns numbers or a reason why there is none: the report says "n/a" and why, never invents.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import scipy.stats

ALPHA = 0.05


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
        warnings.simplefilter("error", RuntimeWarning)
        try:
            return float(scipy.stats.ttest_ind(a, b, equal_var=False).pvalue), None
        except RuntimeWarning:  # scipy's "precision loss ... nearly identical": its p is not to be trusted
            return math.nan, "values nearly identical (scipy warns of precision loss)"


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
