"""Group-sequential comparisons: sessions are added in batches, and a comparison is tested after each batch (a look)
with the type I error controlled over all looks. Pure functions over arrays, as ``stats``.

The design (docs/sequential.md): K looks at the planned information fractions t_k = n_k / n_max (n_k the sessions
per group at look k). Efficacy bounds by Lan and DeMets' alpha spending with an O'Brien-Fleming-type function,
alpha(t) = 4 (1 - Phi(z_{1-alpha/4} / sqrt(t))) (two-sided), found look by look so that the probability under the
null of first crossing at look k is alpha(t_k) - alpha(t_{k-1}); the looks' statistics are those of a Brownian
motion, corr(Z_i, Z_j) = sqrt(t_i / t_j) (i < j), and the rectangle probabilities are scipy's multivariate normal
CDF (Genz's algorithm, its quasi-random points seeded: the same bounds on every run). A non-binding futility bound
by beta spending with the same function for a stated effect size: stopping for futility can only lower the type I
error, so the efficacy bounds keep it whether or not a futility stop is taken.

At a look the statistic is Welch's t of the sessions so far (scipy), as a z: the normal quantile of its two-sided p,
signed; censored sessions (NaN) are left out.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from scipy import optimize
from scipy import stats as st

SEED = 0  # the multivariate normal CDF's quasi-random points


def spending(t, alpha: float):
    """Lan and DeMets' O'Brien-Fleming-type two-sided alpha spent by information fraction t in (0, 1]:
    4 (1 - Phi(z_{1 - alpha/4} / sqrt(t)))."""
    t = np.asarray(t, dtype=float)
    return 4.0 * st.norm.sf(st.norm.isf(alpha / 4.0) / np.sqrt(t))


def one_sided_spending(t, beta: float):
    """The one-sided O'Brien-Fleming-type function, 2 (1 - Phi(z_{1 - beta/2} / sqrt(t))) (beta spending)."""
    t = np.asarray(t, dtype=float)
    return 2.0 * st.norm.sf(st.norm.isf(beta / 2.0) / np.sqrt(t))


def _cov(fractions) -> np.ndarray:
    t = np.asarray(fractions, dtype=float)
    return np.sqrt(np.minimum.outer(t, t) / np.maximum.outer(t, t))


def _inside(lo, hi, fractions, mean=None) -> float:
    """P(lo_j < Z_j < hi_j for every look j) of the looks' statistics (mean: their drift, 0 under the null)."""
    k = len(fractions)
    mean = np.zeros(k) if mean is None else np.asarray(mean, dtype=float)
    if k == 1:
        return float(st.norm.cdf(hi[0] - mean[0]) - st.norm.cdf(lo[0] - mean[0]))
    return float(st.multivariate_normal.cdf(np.asarray(hi, dtype=float), mean=mean, cov=_cov(fractions),
                                            allow_singular=True, maxpts=20_000 * k, abseps=1e-5, releps=0.0,
                                            lower_limit=np.asarray(lo, dtype=float),
                                            rng=np.random.default_rng(SEED)))


def efficacy_bounds(fractions, alpha: float = 0.05) -> np.ndarray:
    """Two-sided z bounds c_k: reject at the first look with |Z_k| >= c_k."""
    fractions = list(map(float, fractions))
    spent = spending(fractions, alpha)
    bounds: list[float] = []
    for k in range(len(fractions)):
        target = spent[k] - (spent[k - 1] if k else 0.0)  # first crossing at look k, under the null
        before = _inside([-b for b in bounds], bounds, fractions[:k]) if k else 1.0

        def excess(c, k=k, before=before, target=target):
            return before - _inside([-b for b in bounds] + [-c], bounds + [c], fractions[:k + 1]) - target

        bounds.append(float(optimize.brentq(excess, 0.1, 20.0, xtol=1e-4)) if target > 1e-12 else math.inf)
    return np.array(bounds)


def futility_bounds(fractions, efficacy: np.ndarray, drift: float, beta: float = 0.2) -> np.ndarray:
    """Non-binding futility bounds a_k on |Z_k| (stop for futility when |Z_k| < a_k) for the alternative whose
    statistic at the last look has mean ``drift``: the probability of first stopping for futility at look k under it
    is beta(t_k) - beta(t_{k-1}), one-sided in the alternative's direction. a_k is at most c_k; the last look has
    none (it ends at the maximum)."""
    fractions = list(map(float, fractions))
    mean = drift * np.sqrt(fractions)
    spent = one_sided_spending(fractions, beta)
    out: list[float] = []
    for k in range(len(fractions) - 1):
        target = spent[k] - (spent[k - 1] if k else 0.0)
        lo, hi = out, list(efficacy[:k])  # continuing: a_j <= Z_j < c_j (the alternative's side)

        def cross(a, k=k, lo=lo, hi=hi, target=target):
            return _inside(lo + [-math.inf], hi + [a], fractions[:k + 1], mean[:k + 1]) - target

        if cross(-10.0) >= 0:
            a = -10.0
        else:
            a = float(optimize.brentq(cross, -10.0, float(efficacy[k]), xtol=1e-4)) if cross(float(efficacy[k])) > 0 \
                else float(efficacy[k])
        out.append(min(max(a, 0.0), float(efficacy[k])))
    return np.array(out + [0.0])


def z_of(x: np.ndarray, y: np.ndarray) -> float:
    """Welch's t of x against y (NaN left out) as a signed z: NaN with fewer than 2 values in a group or no spread."""
    x, y = x[~np.isnan(x)], y[~np.isnan(y)]
    if len(x) < 2 or len(y) < 2 or (np.ptp(x) == 0 and np.ptp(y) == 0):
        return math.nan
    p = st.ttest_ind(x, y, equal_var=False).pvalue
    return float(math.copysign(st.norm.isf(p / 2), x.mean() - y.mean()))


@dataclass(frozen=True)
class Design:
    """The looks of a sequential comparison: ``batch`` sessions per group per look, up to ``maximum``."""

    batch: int
    maximum: int
    alpha: float = 0.05
    beta: float = 0.2  # 1 - the power the futility bound plans for
    effect: float = 1.0  # the standardised difference (Hedges' g) the futility bound plans for

    @property
    def looks(self) -> list[int]:
        n = list(range(self.batch, self.maximum + 1, self.batch))
        return n if n[-1] == self.maximum else n + [self.maximum]

    @property
    def fractions(self) -> list[float]:
        return [n / self.maximum for n in self.looks]

    @functools.cache  # noqa: B019 (a frozen design: its bounds are a pure function of it; seconds to compute)
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(efficacy, futility) z bounds per look."""
        c = efficacy_bounds(self.fractions, self.alpha)
        drift = self.effect * math.sqrt(self.maximum / 2)  # two groups of n_max: E[Z_K] under the effect
        return c, futility_bounds(self.fractions, c, drift, self.beta)

    def power(self, effect: float, futility: bool = True) -> float:
        """The design's probability of rejecting (normal theory) when the true standardised difference is effect:
        with the futility stops taken (on the effect's side: a_k <= Z_k < c_k continues), or, futility=False,
        never taken (the two-sided efficacy bounds alone; effect 0 gives alpha)."""
        c, a = self.bounds()
        t = self.fractions
        mean = effect * math.sqrt(self.maximum / 2) * np.sqrt(t)
        if not futility:
            return 1.0 - _inside(-c, c, t, mean)
        total = 0.0
        for k in range(len(t)):  # first crossing of c at look k, having continued before
            lo, hi = list(a[:k]), list(c[:k])
            go_on = _inside(lo, hi, t[:k], mean[:k]) if k else 1.0
            total += go_on - _inside(lo + [-math.inf], hi + [c[k]], t[:k + 1], mean[:k + 1])
        return total


# what each decision says (the runner's look lines, the report's table, the claims' statistic)
DECISIONS = {"rejected": "different (efficacy bound)", "futile": "futile (futility bound)",
             "maximum": "not rejected at the maximum",
             "undecided": "undecided at the maximum (nothing to test: a group without 2 values)"}


def decide(design: Design, bounds: tuple[np.ndarray, np.ndarray], look: int, z: float,
           futility: bool = True) -> str | None:
    """At look ``look`` (0-based) with statistic z: "rejected", "futile", "maximum" (the last look, not rejected),
    "undecided" (the last look with no z: nothing was tested, so nothing is "not rejected") or None (go on). A NaN z
    (too few values) goes on. futility=False never stops for futility (the bound is non-binding: the type I error
    holds either way)."""
    c, a = bounds
    last = look == len(design.looks) - 1
    if not math.isnan(z) and abs(z) >= c[look]:
        return "rejected"
    if last:
        return "undecided" if math.isnan(z) else "maximum"
    if futility and not math.isnan(z) and abs(z) < a[look]:
        return "futile"
    return None


def run(design: Design, x: np.ndarray, y: np.ndarray, bounds=None) -> tuple[str, int, float]:
    """The sequential procedure on sessions x and y (in their order, at least design.maximum each): the decision,
    the sessions per group it stopped at, and the last z."""
    bounds = design.bounds() if bounds is None else bounds
    for k, n in enumerate(design.looks):
        z = z_of(x[:n], y[:n])
        d = decide(design, bounds, k, z)
        if d is not None:
            return d, n, z
    raise AssertionError("the last look always decides")
