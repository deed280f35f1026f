"""The statistics of comparing two options: differences of means and of probabilities,
paired (the same samples under both, as a comparison study runs them) and unpaired
(two separate studies), and the share of samples where one option gives less.

A comparison study runs every sample of the factors' distributions under every
variant (common random numbers), so what the samples share (the tool's tolerances, the
hours a day) cancels in the per-sample difference. The paired intervals here use that;
the unpaired ones are what two separate studies of the same size would give, and stand
beside them in the report to show what the pairing bought.

* Means: the paired difference by Student's t on the per-sample differences; the
  unpaired one by Welch's t with the Welch-Satterthwaite degrees of freedom.
* Probabilities: Newcombe's hybrid score intervals built from the two Wilson
  intervals — for paired data with the estimated correlation of the two proportions
  (Newcombe 1998b, method 10, as Fagerland, Lydersen & Laake 2017 give it, the
  correlation corrected by n/2), for independent samples without (Newcombe 1998a,
  method 10).

Every function takes one value per sample (NaN for a sample that did not run) and
leaves out what did not run: a paired statistic the samples missing under either
option, an unpaired one each option's own missing samples. A scrambled Sobol' sample
varies less than independent rows (Owen 1997), so these intervals, those of
independent samples, are if anything conservative on one.

References
----------
* Newcombe, R. G. (1998a). Interval estimation for the difference between
  independent proportions: comparison of eleven methods. Stat. Med. 17, 873-890.
* Newcombe, R. G. (1998b). Improved confidence intervals for the difference between
  binomial proportions based on paired data. Stat. Med. 17, 2635-2650.
* Fagerland, M. W., Lydersen, S., Laake, P. (2017). Statistical Analysis of
  Contingency Tables. CRC Press, Section 8.5.
* Welch, B. L. (1947). The generalization of "Student's" problem when several
  different population variances are involved. Biometrika 34, 28-35.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import stats

from .uncertainty_analysis import wilson_interval

__all__ = [
    "Difference",
    "Share",
    "paired_mean_difference",
    "unpaired_mean_difference",
    "paired_proportion_difference",
    "independent_proportion_difference",
    "mean_interval",
    "share_less",
]


@dataclass(frozen=True)
class Difference:
    """``estimate`` = the other option's statistic minus the reference's, with its
    interval ``[low, high]`` at ``conf_level``; ``rows`` the samples it used (pairs for
    a paired difference, the two options' counts summed for an unpaired one);
    ``reference`` and ``other`` the two statistics themselves."""

    estimate: float
    low: float
    high: float
    rows: int
    reference: float
    other: float
    conf_level: float
    paired: bool

    @property
    def half_width(self) -> float:
        return (self.high - self.low) / 2

    @property
    def sign(self) -> int:
        """+1 when the interval lies above 0, -1 below, 0 when it holds 0 (or is
        undefined)."""
        if self.low > 0:
            return 1
        if self.high < 0:
            return -1
        return 0


def _nan_difference(rows: int, conf_level: float, paired: bool, reference: float = math.nan,
                    other: float = math.nan) -> Difference:
    return Difference(math.nan, math.nan, math.nan, rows, reference, other, conf_level, paired)


def _finite(values) -> np.ndarray:
    return np.asarray(values, dtype=float).ravel()


def _t(conf_level: float, df: float) -> float:
    return float(stats.t.ppf(0.5 + conf_level / 2, df))


def mean_interval(values, conf_level: float = 0.95) -> tuple[float, float, float, int]:
    """``(mean, low, high, rows)`` of the finite ``values``: Student's t interval."""
    x = _finite(values)
    x = x[np.isfinite(x)]
    if x.size < 2:
        return (float(x.mean()) if x.size else math.nan, math.nan, math.nan, int(x.size))
    half = _t(conf_level, x.size - 1) * float(x.std(ddof=1)) / math.sqrt(x.size)
    m = float(x.mean())
    return (m, m - half, m + half, int(x.size))


def paired_mean_difference(reference, other, conf_level: float = 0.95) -> Difference:
    """The mean of ``other - reference`` over the samples where both ran, with
    Student's t interval of the per-sample differences (n - 1 degrees of freedom)."""
    a, b = _finite(reference), _finite(other)
    if a.shape != b.shape:
        raise ValueError(f"paired values need one per sample each: {a.size} and {b.size}")
    ok = np.isfinite(a) & np.isfinite(b)
    d = b[ok] - a[ok]
    n = int(d.size)
    if n < 2:
        return _nan_difference(n, conf_level, True)
    half = _t(conf_level, n - 1) * float(d.std(ddof=1)) / math.sqrt(n)
    m = float(d.mean())
    return Difference(m, m - half, m + half, n, float(a[ok].mean()), float(b[ok].mean()),
                      conf_level, True)


def unpaired_mean_difference(reference, other, conf_level: float = 0.95) -> Difference:
    """The difference of the two means as two independent samples would give it, each
    over its own finite values: Welch's t interval (Welch-Satterthwaite degrees of
    freedom; the pooled n1 + n2 - 2 when both variances are 0)."""
    a, b = _finite(reference), _finite(other)
    a, b = a[np.isfinite(a)], b[np.isfinite(b)]
    n1, n2 = int(a.size), int(b.size)
    if n1 < 2 or n2 < 2:
        return _nan_difference(n1 + n2, conf_level, False)
    v1, v2 = float(a.var(ddof=1)) / n1, float(b.var(ddof=1)) / n2
    se = math.sqrt(v1 + v2)
    df = (v1 + v2) ** 2 / (v1 * v1 / (n1 - 1) + v2 * v2 / (n2 - 1)) if se > 0 else n1 + n2 - 2
    m = float(b.mean() - a.mean())
    half = _t(conf_level, df) * se
    return Difference(m, m - half, m + half, n1 + n2, float(a.mean()), float(b.mean()),
                      conf_level, False)


def _events(values, threshold: float) -> tuple[np.ndarray, np.ndarray]:
    x = _finite(values)
    ran = np.isfinite(x)
    return ran, ran & (np.where(ran, x, -np.inf) > threshold)


def paired_proportion_difference(reference, other, threshold: float,
                                 conf_level: float = 0.95) -> Difference:
    """P(other > threshold) - P(reference > threshold) over the samples where both ran:
    Newcombe's square-and-add interval for paired proportions (1998b, method 10).

    With the pairs' 2x2 table (a: both exceed, b: only ``other``, c: only
    ``reference``, d: neither) the two proportions are p1 = (a + b)/n and
    p2 = (a + c)/n, each with its Wilson interval [l1, u1], [l2, u2]; their correlation
    psi = (ad - bc - n/2) / sqrt((a+b)(c+d)(a+c)(b+d)) when ad - bc > n/2, 0 when
    0 <= ad - bc <= n/2, (ad - bc) / sqrt(...) when negative, and 0 when a margin is
    empty; then L = D - sqrt((p1-l1)² - 2 psi (p1-l1)(u2-p2) + (u2-p2)²) and
    U = D + sqrt((p2-l2)² - 2 psi (p2-l2)(u1-p1) + (u1-p1)²)."""
    ran_a, ea = _events(reference, threshold)
    ran_b, eb = _events(other, threshold)
    if ran_a.shape != ran_b.shape:
        raise ValueError(f"paired values need one per sample each: {ran_a.size} and "
                         f"{ran_b.size}")
    both = ran_a & ran_b
    x, y = eb[both], ea[both]
    n = int(both.sum())
    if n == 0:
        return _nan_difference(0, conf_level, True)
    a = int(np.sum(x & y))
    b = int(np.sum(x & ~y))
    c = int(np.sum(~x & y))
    d = n - a - b - c
    p1, p2 = (a + b) / n, (a + c) / n
    l1, u1 = wilson_interval(a + b, n, conf_level)
    l2, u2 = wilson_interval(a + c, n, conf_level)
    margins = (a + b) * (c + d) * (a + c) * (b + d)
    psi = 0.0
    if margins > 0:
        cross = a * d - b * c
        if cross > n / 2:
            psi = (cross - n / 2) / math.sqrt(margins)
        elif cross < 0:
            psi = cross / math.sqrt(margins)
    diff = p1 - p2
    low = diff - math.sqrt(max(0.0, (p1 - l1) ** 2 - 2 * psi * (p1 - l1) * (u2 - p2)
                                + (u2 - p2) ** 2))
    high = diff + math.sqrt(max(0.0, (p2 - l2) ** 2 - 2 * psi * (p2 - l2) * (u1 - p1)
                                 + (u1 - p1) ** 2))
    return Difference(diff, max(-1.0, low), min(1.0, high), n, p2, p1, conf_level, True)


def independent_proportion_difference(reference, other, threshold: float,
                                      conf_level: float = 0.95) -> Difference:
    """P(other > threshold) - P(reference > threshold) as two independent samples
    give it, each over its own rows that ran: Newcombe's hybrid score interval
    (1998a, method 10), L = D - sqrt((p1-l1)² + (u2-p2)²), U = D + sqrt((u1-p1)² +
    (p2-l2)²) from the Wilson intervals of the two proportions."""
    ran_a, ea = _events(reference, threshold)
    ran_b, eb = _events(other, threshold)
    n2, n1 = int(ran_a.sum()), int(ran_b.sum())
    if n1 == 0 or n2 == 0:
        return _nan_difference(n1 + n2, conf_level, False)
    k1, k2 = int(eb.sum()), int(ea.sum())
    return _independent(k1, n1, k2, n2, conf_level)


def _independent(k1: int, n1: int, k2: int, n2: int, conf_level: float) -> Difference:
    p1, p2 = k1 / n1, k2 / n2
    l1, u1 = wilson_interval(k1, n1, conf_level)
    l2, u2 = wilson_interval(k2, n2, conf_level)
    diff = p1 - p2
    low = diff - math.sqrt((p1 - l1) ** 2 + (u2 - p2) ** 2)
    high = diff + math.sqrt((u1 - p1) ** 2 + (p2 - l2) ** 2)
    return Difference(diff, max(-1.0, low), min(1.0, high), n1 + n2, p2, p1, conf_level,
                      False)


@dataclass(frozen=True)
class Share:
    """The share of the samples (where both ran) in which ``other`` gives less than
    ``reference``: ``less`` of ``pairs``, ``ties`` equal, with its Wilson interval."""

    less: int
    ties: int
    pairs: int
    p: float
    low: float
    high: float


def share_less(reference, other, conf_level: float = 0.95) -> Share:
    """P(other < reference) per sample: the share of the pairs where ``other``'s value
    is strictly below ``reference``'s (a tie counts as not below), with its Wilson
    interval."""
    a, b = _finite(reference), _finite(other)
    if a.shape != b.shape:
        raise ValueError(f"paired values need one per sample each: {a.size} and {b.size}")
    ok = np.isfinite(a) & np.isfinite(b)
    n = int(ok.sum())
    less = int(np.sum(b[ok] < a[ok]))
    ties = int(np.sum(b[ok] == a[ok]))
    lo, hi = wilson_interval(less, n, conf_level)
    return Share(less, ties, n, less / n if n else math.nan, lo, hi)
