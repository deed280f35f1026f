"""Steady-state statistics of a per-revolution series: truncation and confidence intervals.

A run that settles on no periodic orbit (a torus or a chaotic attractor) yields one
value per crank revolution for each averaged quantity: the mean square of the weighted
handle acceleration over that revolution [m²/s⁴], the blow energy summed over it [J],
the number of blows in it [-]. This module turns such a series into a steady-state
estimate with an honest error bar:

* :func:`mser_truncation` / :func:`is_stationary` — how many leading revolutions are
  transient, by MSER-5 (White 1997; Franklin & White 2008), and whether what remains
  may be treated as stationary;
* :func:`batch_means` — the mean and its confidence-interval half width by
  non-overlapping batch means (Schmeiser 1982), optionally widened for correlated
  batches (:func:`lag1_autocorrelation`; Marriott & Pope 1954);
* :func:`ratio_batch_means` — a ratio of means (e.g. blow energy per blow [J]) with
  the delta-method batch-means interval (Muñoz & Glynn 1997);
* :func:`root_mean_square` — the r.m.s. ``sqrt(mean of mean squares)`` with its
  delta-method interval.

Every function takes one-dimensional arrays of finite floats (one value per
revolution, in whatever unit the quantity has) and returns values in that unit. Pure
numpy/scipy.

Batching convention: the series is cut into ``b`` batches of ``m = floor(n / b)``
consecutive values; the ``n - b·m`` leftover values are dropped at the **start**, so
the newest data are always used (the start is the part nearest the transient).

References
----------
White, K. P. (1997). An effective truncation heuristic for bias reduction in
simulation output. *Simulation* 69(6), 323-334.
Franklin, W. W., White, K. P. (2008). Stationarity tests and MSER-5: exploring the
intuition behind mean-squared-error-reduction in warm-up period determination.
*Proc. 2008 Winter Simulation Conference*, 541-546.
Schmeiser, B. (1982). Batch size effects in the analysis of simulation output.
*Operations Research* 30(3), 556-568.
Muñoz, D. F., Glynn, P. W. (1997). A batch means methodology for estimation of a
nonlinear function of a steady-state mean. *Management Science* 43(8), 1121-1135.
Cochran, W. G. (1977). *Sampling Techniques*, 3rd ed., Wiley, §6.3-6.4 (the variance
of the ratio estimator).
Marriott, F. H. C., Pope, J. A. (1954). Bias in the estimation of autocorrelations.
*Biometrika* 41(3/4), 390-402.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
import scipy.stats

__all__ = [
    "MIN_BATCHES",
    "MAX_BATCHES",
    "MeanEstimate",
    "mser_statistic",
    "mser_truncation",
    "is_stationary",
    "default_batch_count",
    "batch_means",
    "lag1_autocorrelation",
    "MAX_LAG1_CORRELATION",
    "ratio_batch_means",
    "root_mean_square",
]

MIN_BATCHES = 10
"""Fewest batches for a confidence interval, and fewest MSER batches that must remain
after truncation (Schmeiser 1982 argues for 10 to 30 batches)."""
MAX_BATCHES = 30
"""Most batches the default rule of :func:`default_batch_count` uses (Schmeiser 1982)."""
MAX_LAG1_CORRELATION = 0.8
"""The largest lag-1 correlation of batch means :func:`lag1_autocorrelation` credits
(an interval at most three times as wide): beyond it ten batches cannot tell a slow
drift from correlation."""


@dataclass(frozen=True)
class MeanEstimate:
    """A steady-state estimate and its confidence interval ``mean ± half_width``.

    ``mean`` and ``half_width`` are in the unit of the series (for a ratio, the unit of
    numerator over denominator); ``half_width`` is ``inf`` where the series is too short
    for an interval and ``nan`` where the estimate itself is undefined. ``n_batches``
    batches of ``batch_size`` values were used (``n_batches = 1, batch_size = n`` when
    the series was too short to batch).
    """

    mean: float
    half_width: float
    n_batches: int
    batch_size: int


# --------------------------------------------------------------------------- validation
def _require_series(values, name: str) -> np.ndarray:
    """``values`` as a finite, non-empty 1-D float64 array, or a ValueError naming it."""
    array = np.asarray(values, dtype=np.float64)
    if array.ndim != 1:
        raise ValueError(f"{name} has shape {array.shape}: must be a one-dimensional array")
    if array.size == 0:
        raise ValueError(f"{name} is empty: must hold at least one value")
    if not np.isfinite(array).all():
        raise ValueError(f"{name} contains NaN or infinite values: every value must be finite")
    return array


def _require_count(value, name: str, minimum: int) -> int:
    """``value`` as an int >= ``minimum``, or a ValueError naming it."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValueError(f"{name} = {value!r} is out of range: must be an integer >= {minimum}")
    return int(value)


def _require_confidence(value) -> float:
    """``value`` as a float in (0, 1), or a ValueError."""
    number = float(value)
    if not 0.0 < number < 1.0:
        raise ValueError(f"confidence = {value!r} is out of range: must be in (0, 1)")
    return number


# --------------------------------------------------------------------------- truncation
def _batch_rows(values: np.ndarray, batch_size: int) -> np.ndarray:
    """The complete batches of ``batch_size`` consecutive values from the start, as rows
    (an incomplete last batch is left out, so truncation points stay multiples of
    ``batch_size``)."""
    count = values.size // batch_size
    return values[: count * batch_size].reshape(count, batch_size)


def mser_statistic(values, batch_size: int = 5) -> np.ndarray:
    """The MSER statistic of every truncation of the batch means (White 1997).

    With ``Z_1 … Z_k`` the means of consecutive batches of ``batch_size`` values
    (MSER-5 for ``batch_size = 5``; Franklin & White 2008), dropping the first ``d``
    batches gives

        ``MSER(d) = Σ_{j>d} (Z_j - Z̄_d)² / (k - d)²``,

    the squared marginal standard error of the mean of the remaining batches. It is
    evaluated for ``d = 0 … k - MIN_BATCHES`` (at least :data:`MIN_BATCHES` batches
    remain); empty if the series has fewer than ``MIN_BATCHES`` complete batches.

    Parameters
    ----------
    values : array_like
        One value per revolution, finite, 1-D (any unit ``u``).
    batch_size : int
        Values per batch, >= 1.

    Returns
    -------
    numpy.ndarray
        ``MSER(d)`` [u²] for each ``d`` (element ``d``).
    """
    series = _require_series(values, "values")
    size = _require_count(batch_size, "batch_size", 1)
    means = _batch_rows(series, size).mean(axis=1)
    k = means.size
    if k < MIN_BATCHES:
        return np.empty(0)
    # suffix sums: remaining count, sum and sum of squares for every d
    tail_sum = np.cumsum(means[::-1])[::-1]
    tail_sq = np.cumsum((means * means)[::-1])[::-1]
    remaining = np.arange(k, 0, -1, dtype=np.float64)
    last = k - MIN_BATCHES + 1
    centred = tail_sq[:last] - tail_sum[:last] ** 2 / remaining[:last]
    return np.maximum(centred, 0.0) / remaining[:last] ** 2


def _mser_point(values, batch_size: int) -> tuple[int, bool]:
    """The MSER truncation ``(drop, stationary)`` shared by the two public functions."""
    statistic = mser_statistic(values, batch_size)
    if statistic.size == 0:
        return 0, False
    batches = statistic.size + MIN_BATCHES - 1
    best = int(np.argmin(statistic))
    stationary = batches >= 2 * MIN_BATCHES and best <= batches // 2
    return best * int(batch_size), stationary


def mser_truncation(values, batch_size: int = 5) -> int:
    """The number of leading values to drop as transient, by MSER-5.

    The truncation ``d`` (in batches) minimising :func:`mser_statistic` — the marginal
    standard error of the remaining batch means (White 1997; Franklin & White 2008) —
    times ``batch_size``. The search covers every ``d`` leaving at least
    :data:`MIN_BATCHES` batches; a minimum beyond the first half of the series is
    still returned, but means the run is too short to have reached its steady state
    (White 1997): check :func:`is_stationary`. A series of fewer than
    ``MIN_BATCHES`` complete batches returns 0.

    Parameters
    ----------
    values : array_like
        One value per revolution, finite, 1-D.
    batch_size : int
        Values per batch, >= 1 (5 for MSER-5).

    Returns
    -------
    int
        Values to drop from the start [-], a multiple of ``batch_size``.
    """
    return _mser_point(values, batch_size)[0]


def is_stationary(values, batch_size: int = 5) -> bool:
    """Whether the series, after its MSER-5 truncation, may be taken as stationary.

    True when the MSER minimum (:func:`mser_truncation`) lies in the first half of the
    batches and the series holds at least ``2 · MIN_BATCHES`` complete batches (so at
    least :data:`MIN_BATCHES` remain). A minimum in the second half means the
    transient, or a drift, spans most of the run (White 1997).

    Parameters
    ----------
    values : array_like
        One value per revolution, finite, 1-D.
    batch_size : int
        Values per batch, >= 1.

    Returns
    -------
    bool
    """
    return _mser_point(values, batch_size)[1]


# --------------------------------------------------------------------------- batch means
def default_batch_count(n: int) -> int:
    """The default number of batches for ``n`` values: ``min(30, max(10, floor(sqrt n)))``.

    Between the 10 and 30 batches Schmeiser (1982) recommends, growing as ``sqrt(n)``
    so that the batch size grows too.
    """
    count = _require_count(n, "n", 0)
    return min(MAX_BATCHES, max(MIN_BATCHES, math.isqrt(count)))


def _batching(n: int, n_batches: int | None) -> tuple[int, int]:
    """``(b, m)``: batches and batch size for ``n`` values, or ``(1, n)`` if too short.

    Too short: fewer than ``2 · b`` values (``b = MIN_BATCHES`` by default).
    """
    if n_batches is None:
        wanted = default_batch_count(n)
    else:
        wanted = _require_count(n_batches, "n_batches", 2)
    if n < 2 * wanted:
        return 1, n
    return wanted, n // wanted


@functools.lru_cache(maxsize=64)
def _t_quantile(confidence: float, degrees_of_freedom: int) -> float:
    """The two-sided Student-t quantile (a long run asks for the same few many times;
    scipy's ppf costs 0.2 ms a call)."""
    return float(scipy.stats.t.ppf(0.5 + 0.5 * confidence, degrees_of_freedom))


def lag1_autocorrelation(batch_statistics: np.ndarray) -> float:
    """The lag-1 autocorrelation of ``b`` batch statistics, corrected for the bias of
    its estimate, and limited to ``[0, MAX_LAG1_CORRELATION]``.

    ``r = Σ d_j d_{j+1} / Σ d_j²`` with ``d`` the deviations from their mean
    underestimates an AR(1) coefficient ``ρ`` by about ``(1 + 4ρ) / b`` (Marriott &
    Pope 1954), a lot for ten batches: ``ρ ≈ (r b + 1) / (b - 4)`` undoes it."""
    b = batch_statistics.size
    d = batch_statistics - batch_statistics.mean()
    total = float(np.sum(d * d))
    if b < 5 or total == 0.0:
        return 0.0
    r = float(np.sum(d[1:] * d[:-1])) / total
    return min(max((r * b + 1.0) / (b - 4.0), 0.0), MAX_LAG1_CORRELATION)


def _half_width(batch_statistics: np.ndarray, confidence: float,
                lag1_correction: bool = False) -> float:
    """Student-t half width ``t_{b-1} · s / sqrt(b)`` of ``b`` batch statistics; with
    ``lag1_correction`` times ``sqrt((1 + ρ) / (1 - ρ))``, ``ρ`` their
    :func:`lag1_autocorrelation` (adjacent batches correlated as an AR(1))."""
    b = batch_statistics.size
    spread = float(np.std(batch_statistics, ddof=1))
    half = _t_quantile(confidence, b - 1) * spread / math.sqrt(b)
    if lag1_correction:
        rho = lag1_autocorrelation(batch_statistics)
        half *= math.sqrt((1.0 + rho) / (1.0 - rho))
    return half


def batch_means(
    values, *, n_batches: int | None = None, confidence: float = 0.95,
    lag1_correction: bool = False,
) -> MeanEstimate:
    """Steady-state mean with its confidence interval by non-overlapping batch means.

    The last ``b · m`` values are cut into ``b`` batches of ``m`` (leftovers dropped at
    the start, keeping the newest data); the batch means ``Z_j`` are treated as
    independent and normal, so the interval is ``Z̄ ± t_{b-1, (1+c)/2} · s_Z / sqrt(b)``
    (Schmeiser 1982). The series should already be truncated (:func:`mser_truncation`).

    Batches shorter than the series' correlation time are correlated themselves, and
    the interval is then too narrow: ``lag1_correction`` widens it by
    ``sqrt((1 + ρ) / (1 - ρ))``, the variance of the mean of an AR(1) sequence of batch
    means, with ``ρ`` their bias-corrected :func:`lag1_autocorrelation` (1 when it is
    not positive).

    Parameters
    ----------
    values : array_like
        One value per revolution, finite, 1-D (any unit ``u``).
    n_batches : int, optional
        Batches ``b`` >= 2; default :func:`default_batch_count` (10 to 30).
    confidence : float
        Confidence level in (0, 1), default 0.95.
    lag1_correction : bool
        Widen the interval for correlated batches (above).

    Returns
    -------
    MeanEstimate
        ``mean`` [u] of the values used; ``half_width`` [u], ``inf`` with fewer than
        ``2 · b`` values (then all values are one batch), 0 if every value used is equal.
    """
    series = _require_series(values, "values")
    level = _require_confidence(confidence)
    b, m = _batching(series.size, n_batches)
    used = series[series.size - b * m :]
    mean = float(np.mean(used))
    if b == 1:
        return MeanEstimate(mean, math.inf, 1, m)
    if np.all(used == used[0]):
        return MeanEstimate(mean, 0.0, b, m)
    return MeanEstimate(mean, _half_width(used.reshape(b, m).mean(axis=1), level,
                                          lag1_correction), b, m)


def ratio_batch_means(
    numerators, denominators, *, n_batches: int | None = None, confidence: float = 0.95,
    lag1_correction: bool = False,
) -> MeanEstimate:
    """Ratio of means ``R = Σ num / Σ den`` with its delta-method batch-means interval.

    E.g. blow energy per blow [J] = (energy per revolution) / (blows per revolution).
    Both series are batched alike (:func:`batch_means`); with batch means ``Y_j`` (of
    the numerators) and ``X_j`` (of the denominators), the linearised residuals
    ``Y_j - R X_j`` give the ratio-estimator variance (Cochran 1977, §6.3), so

        ``R ± t_{b-1, (1+c)/2} · s_{Y-RX} / (|X̄| sqrt(b))``

    — the delta method applied to batch means (Muñoz & Glynn 1997). Denominators may
    be 0 in single revolutions; only their sum must not be.

    Parameters
    ----------
    numerators, denominators : array_like
        One value each per revolution, finite, 1-D, of equal length.
    n_batches : int, optional
        Batches ``b`` >= 2; default :func:`default_batch_count`.
    confidence : float
        Confidence level in (0, 1), default 0.95.

    Returns
    -------
    MeanEstimate
        ``mean`` = ``R`` [num unit / den unit] over the values used, ``half_width`` in
        the same unit (``inf`` if too short, as in :func:`batch_means`); both ``nan``
        when the denominators used sum to 0.
    """
    top = _require_series(numerators, "numerators")
    bottom = _require_series(denominators, "denominators")
    if top.size != bottom.size:
        raise ValueError(
            f"numerators has {top.size} values but denominators has {bottom.size}: "
            "must be one of each per revolution"
        )
    level = _require_confidence(confidence)
    b, m = _batching(top.size, n_batches)
    start = top.size - b * m
    top, bottom = top[start:], bottom[start:]
    total = float(np.sum(bottom))
    if total == 0.0:
        return MeanEstimate(math.nan, math.nan, b, m)
    ratio = float(np.sum(top)) / total
    if b == 1:
        return MeanEstimate(ratio, math.inf, 1, m)
    y = top.reshape(b, m).mean(axis=1)
    x = bottom.reshape(b, m).mean(axis=1)
    residuals = y - ratio * x
    half = _half_width(residuals, level, lag1_correction) / abs(total / (b * m))
    return MeanEstimate(ratio, half, b, m)


def root_mean_square(
    mean_squares, *, n_batches: int | None = None, confidence: float = 0.95,
    lag1_correction: bool = False,
) -> MeanEstimate:
    """R.m.s. ``sqrt(mean of per-revolution mean squares)`` with its delta-method interval.

    E.g. the weighted handle acceleration ``a_hw`` [m/s²] from its mean square over each
    revolution [m²/s⁴]. The mean square and its half width ``h_ms`` come from
    :func:`batch_means`; the delta method (first-order Taylor expansion of ``sqrt``,
    as in Muñoz & Glynn 1997) gives ``h_rms = h_ms / (2 rms)``, valid while
    ``h_ms`` is small against the mean square.

    Parameters
    ----------
    mean_squares : array_like
        One mean square per revolution, finite, >= 0, 1-D (unit ``u²``).
    n_batches : int, optional
        Batches ``b`` >= 2; default :func:`default_batch_count`.
    confidence : float
        Confidence level in (0, 1), default 0.95.

    Returns
    -------
    MeanEstimate
        ``mean`` = the r.m.s. [u] and ``half_width`` [u] (0 when every value used is
        equal, ``inf`` when the series is too short).
    """
    squares = _require_series(mean_squares, "mean_squares")
    if (squares < 0.0).any():
        raise ValueError("mean_squares contains negative values: a mean square is >= 0")
    estimate = batch_means(squares, n_batches=n_batches, confidence=confidence,
                           lag1_correction=lag1_correction)
    value = math.sqrt(estimate.mean)
    if estimate.half_width == 0.0 or math.isinf(estimate.half_width):
        half = estimate.half_width
    else:
        half = estimate.half_width / (2.0 * value)
    return MeanEstimate(value, half, estimate.n_batches, estimate.batch_size)
