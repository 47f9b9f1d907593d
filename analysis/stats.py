"""Small-sample statistics for the verdicts (docs/claims.md, "Intervals"): t-intervals over
per-seed values, stratified across tasks; the Welch test from summary statistics; Holm's
step-down correction; seeds for a given power; and the coverage of an interval method on a
known distribution (benchmarks/coverage.py measures every method the verdicts use).

Values come as one array of per-seed values per task (`[task0_seeds, task1_seeds, ...]`;
seed counts may differ between tasks and between the compared variants: nothing is dropped).
A statistic that pools tasks is the mean over tasks of a per-task quantity; its variance is
the sum of the per-task variances / T^2 (tasks are independent strata), and its degrees of
freedom are Welch-Satterthwaite's over every per-task, per-variant variance component, so
one task with two variants is exactly Welch's interval and one task with one variant exactly
Student's.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np


@functools.cache
def _st():
    """scipy.stats, imported on first use: it costs about a second per process, and most of the
    workflow's table scripts import this module (through analysis.tables) without calling it."""
    from scipy import stats

    return stats

CONFIDENCE = 0.95


@dataclass
class Interval:
    """estimate with its two-sided interval, standard error, degrees of freedom, the smallest
    seed count behind it, and the method's name (tables print it beside the interval)."""
    estimate: float
    low: float
    high: float
    se: float
    df: float
    n: int
    method: str

    def p_value(self, threshold=0.0) -> float:
        """Two-sided p of H0: the statistic equals threshold (t with self.df)."""
        if not np.isfinite(self.se) or self.se == 0:
            return 0.0 if self.estimate != threshold else 1.0
        return float(2 * _st().t.sf(abs(self.estimate - threshold) / self.se, self.df))


def _components_interval(estimate, components, n, method, confidence=CONFIDENCE):
    """A t-interval from variance components [(variance of the estimate's part, df)]:
    se^2 = sum of the parts, df by Welch-Satterthwaite."""
    var = np.array([c[0] for c in components], dtype=float)
    dfs = np.array([c[1] for c in components], dtype=float)
    total = var.sum()
    if not np.isfinite(total) or np.any(dfs < 1):
        return Interval(estimate, np.nan, np.nan, np.nan, np.nan, n, method)
    if total == 0:   # every seed equal: no spread to estimate
        return Interval(estimate, estimate, estimate, 0.0, np.inf, n, method)
    df = total ** 2 / np.sum(var ** 2 / dfs)
    half = _st().t.ppf(0.5 + confidence / 2, df) * np.sqrt(total)
    return Interval(estimate, estimate - half, estimate + half, float(np.sqrt(total)),
                    float(df), n, method)


def _tasks(values):
    return [np.asarray(v, dtype=float) for v in values]


def mean_interval(values, confidence=CONFIDENCE) -> Interval:
    """Mean over tasks of the per-task mean over seeds; stratified t-interval."""
    xs = _tasks(values)
    t = len(xs)
    comps = [(np.var(x, ddof=1) / len(x) / t ** 2, len(x) - 1) if len(x) > 1 else (np.nan, 0)
             for x in xs]
    return _components_interval(float(np.mean([x.mean() for x in xs])), comps,
                                min(len(x) for x in xs), "t (stratified)", confidence)


def difference_interval(values_x, values_y, confidence=CONFIDENCE) -> Interval:
    """Mean over tasks of mean(x) - mean(y) per task, the variants' seeds independent
    (Welch; nothing is paired); stratified."""
    xs, ys = _tasks(values_x), _tasks(values_y)
    t = len(xs)
    comps = []
    for x, y in zip(xs, ys):
        for z in (x, y):
            comps.append((np.var(z, ddof=1) / len(z) / t ** 2, len(z) - 1) if len(z) > 1
                         else (np.nan, 0))
    est = float(np.mean([x.mean() - y.mean() for x, y in zip(xs, ys)]))
    return _components_interval(est, comps, min(len(z) for z in xs + ys), "Welch t (stratified)",
                                confidence)


def gain_interval(values_x, values_y, confidence=CONFIDENCE) -> Interval:
    """The paper's average gain 100 * (mean over tasks of mean(x) / mean(y) - 1), %; delta
    method per task (var r = r^2 (s_x^2 / (n_x m_x^2) + s_y^2 / (n_y m_y^2))), t by
    Welch-Satterthwaite."""
    xs, ys = _tasks(values_x), _tasks(values_y)
    t = len(xs)
    comps, ratios = [], []
    for x, y in zip(xs, ys):
        r = x.mean() / y.mean()
        ratios.append(r)
        for z in (x, y):
            comps.append(((100 * r / t) ** 2 * np.var(z, ddof=1) / (len(z) * z.mean() ** 2),
                          len(z) - 1) if len(z) > 1 else (np.nan, 0))
    est = float(100 * (np.mean(ratios) - 1))
    return _components_interval(est, comps, min(len(z) for z in xs + ys),
                                "delta-method t (stratified)", confidence)


def improvement_interval(values_x, values_y, confidence=CONFIDENCE) -> Interval:
    """P(X > Y) (ties count 1/2), the mean over tasks of the per-task Mann-Whitney estimate,
    DeLong's variance (the placements' variances over n_x and n_y), t by Welch-Satterthwaite,
    clipped to [0, 1]."""
    xs, ys = _tasks(values_x), _tasks(values_y)
    t = len(xs)
    comps, aucs = [], []
    for x, y in zip(xs, ys):
        psi = (x[:, None] > y[None, :]) + 0.5 * (x[:, None] == y[None, :])
        aucs.append(psi.mean())
        for place, k in ((psi.mean(axis=1), len(x)), (psi.mean(axis=0), len(y))):
            comps.append((np.var(place, ddof=1) / k / t ** 2, k - 1) if k > 1 else (np.nan, 0))
    out = _components_interval(float(np.mean(aucs)), comps, min(len(z) for z in xs + ys),
                               "DeLong t (stratified)", confidence)
    out.low, out.high = max(out.low, 0.0), min(out.high, 1.0)
    return out


# ------------------------------------------------------------------------------ tests
def welch_from_stats(mean1, std1, n1, mean2, std2, n2):
    """Welch's two-sided t-test from summary statistics (std with ddof 1): (t, p, df);
    equals scipy.stats.ttest_ind_from_stats(..., equal_var=False)."""
    v1, v2 = std1 ** 2 / n1, std2 ** 2 / n2
    t = (mean1 - mean2) / np.sqrt(v1 + v2)
    df = (v1 + v2) ** 2 / (v1 ** 2 / (n1 - 1) + v2 ** 2 / (n2 - 1))
    return float(t), float(2 * _st().t.sf(abs(t), df)), float(df)


def welch_against_stats(values, mean, std, n):
    """Welch's test of our per-seed values against another study's (mean, std, n)."""
    x = np.asarray(values, dtype=float)
    return welch_from_stats(x.mean(), x.std(ddof=1), len(x), mean, std, n)


def holm(pvalues):
    """Holm's step-down adjusted p-values (same order as given): the k-th smallest p times
    (m - k + 1), made non-decreasing, capped at 1. Reject where adjusted p <= alpha."""
    p = np.asarray(pvalues, dtype=float)
    m = len(p)
    order = np.argsort(p, kind="stable")
    adjusted = np.minimum(1.0, np.maximum.accumulate(p[order] * (m - np.arange(m))))
    out = np.empty(m)
    out[order] = adjusted
    return out


# ------------------------------------------------------------------------------ power
def t_power(effect, n, alpha=0.05, two_sample=True):
    """Power of the two-sided t-test at standardised effect `effect` (Cohen's d) with n per
    group (two_sample) or n in all (one sample), from the noncentral t."""
    df = 2 * n - 2 if two_sample else n - 1
    nc = abs(effect) * np.sqrt(n / 2 if two_sample else n)
    crit = _st().t.ppf(1 - alpha / 2, df)
    return float(_st().nct.sf(crit, df, nc) + _st().nct.cdf(-crit, df, nc))


def seeds_for_power(effect, power=0.8, alpha=0.05, two_sample=True, most=100_000):
    """The smallest seed count per group (two_sample) or in all reaching `power`; None when
    the effect is 0 or NaN (no seed count decides it), 2 when it is infinite (no spread)."""
    if np.isnan(effect) or effect == 0:
        return None
    if np.isinf(effect):   # no spread: the fewest seeds a t-test takes decide it
        return 2
    lo, hi = 2, 2
    while t_power(effect, hi, alpha, two_sample) < power:
        lo, hi = hi, hi * 2
        if hi > most:
            return None
    while lo < hi:   # power grows with n: bisect for the first n reaching it
        mid = (lo + hi) // 2
        if t_power(effect, mid, alpha, two_sample) >= power:
            hi = mid
        else:
            lo = mid + 1
    return int(hi)


def cohens_d(mean1, std1, mean2, std2):
    """(mean1 - mean2) / sqrt((std1^2 + std2^2) / 2): the equal-n pooled standardised effect."""
    pooled = np.sqrt((std1 ** 2 + std2 ** 2) / 2)
    if pooled > 0:
        return float((mean1 - mean2) / pooled)
    if mean1 == mean2:  # no spread and no difference: 0 / 0, no effect size
        return float("nan")
    return float(np.inf * np.sign(mean1 - mean2))


# ------------------------------------------------------------------------------ coverage
def coverage(method, sample, truth, sims=2000, seed=0):
    """Fraction of `sims` intervals from method(sample(rng)) that contain `truth` (ends
    included): the interval method's measured coverage on a known distribution. method:
    data -> Interval (or (low, high)); sample: numpy Generator -> data."""
    rng = np.random.default_rng(seed)
    hits = 0
    for _ in range(sims):
        out = method(sample(rng))
        low, high = (out.low, out.high) if isinstance(out, Interval) else out
        hits += bool(low <= truth <= high)
    return hits / sims


def percentile_bootstrap(values_x, values_y, func, reps=2000, rng=None,
                         confidence=CONFIDENCE):
    """rliable's interval (get_interval_estimates, method 'percentile', a list of arrays =
    StratifiedIndependentBootstrap): each variant's seeds resampled with replacement within
    each task, independently of the other variant's; func(xs, ys) on the resampled per-task
    arrays, vectorised: arrays of shape (reps, n). Returns (low, high). Used to measure it
    (benchmarks/coverage.py) at a fraction of rliable's run time."""
    rng = rng or np.random.default_rng(0)

    def resample(values):
        return [np.asarray(v, float)[rng.integers(0, len(v), (reps, len(v)))] for v in values]

    stat = func(resample(values_x) if values_x is not None else None,
                resample(values_y) if values_y is not None else None)
    tail = 100 * (1 - confidence) / 2
    low, high = np.percentile(stat, [tail, 100 - tail])
    return float(low), float(high)
