"""Steady-state statistics of per-revolution series (hammerstudy.metrics.stationarity).

Every reference is a closed form of a synthetic series: an AR(1) process
``x_t = mu + phi (x_{t-1} - mu) + e_t`` with ``phi = 0.7`` and unit marginal variance,
started in its stationary distribution, whose mean ``mu``, batch-mean variance and
transformations are known exactly. Coverage rates are counted over 1000 seeded
series; a correct 95 % interval covers in 1000 trials with standard deviation
``sqrt(0.95 · 0.05 / 1000) = 0.0069``, so the acceptance band [0.92, 0.975] lies about
3σ either side of 0.95 (batch means with 30 batches of a correlated series cover
slightly below nominal, hence the lower bound's extra room).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.signal
import scipy.special
import scipy.stats

from hammerstudy.metrics.stationarity import (
    MAX_LAG1_CORRELATION,
    MIN_BATCHES,
    MeanEstimate,
    batch_means,
    default_batch_count,
    is_stationary,
    lag1_autocorrelation,
    mser_statistic,
    mser_truncation,
    ratio_batch_means,
    root_mean_square,
)

PHI = 0.7
COVERAGE_BAND = (0.92, 0.975)
SEEDS = 1000


def _ar1(rng: np.random.Generator, shape: tuple[int, ...], sd: float = 1.0) -> np.ndarray:
    """Zero-mean AR(1) series of coefficient PHI and marginal s.d. ``sd`` along the last
    axis, each started from its stationary distribution."""
    innovations = rng.standard_normal(shape) * sd * math.sqrt(1.0 - PHI**2)
    previous = rng.standard_normal(shape[:-1] + (1,)) * sd
    return scipy.signal.lfilter([1.0], [1.0, -PHI], innovations, axis=-1, zi=PHI * previous)[0]


def _batch_mean_variance(m: int, sd: float = 1.0) -> float:
    """Exact variance of the mean of ``m`` consecutive AR(1) values (marginal s.d. ``sd``):
    ``sd²/m · [(1+phi)/(1-phi) - 2 phi (1 - phi^m) / (m (1-phi)²)]``."""
    return sd**2 / m * ((1 + PHI) / (1 - PHI) - 2 * PHI * (1 - PHI**m) / (m * (1 - PHI) ** 2))


def _c4(b: int) -> float:
    """``E[s] / sigma`` for ``b`` independent normal values (s with ddof = 1)."""
    return math.sqrt(2.0 / (b - 1)) * math.exp(
        scipy.special.gammaln(b / 2) - scipy.special.gammaln((b - 1) / 2)
    )


def _coverage(estimates: list[MeanEstimate], truth: float) -> float:
    return float(np.mean([abs(e.mean - truth) <= e.half_width for e in estimates]))


# --------------------------------------------------------------------------- batch means
def test_batch_means_covers_the_ar1_mean_at_the_nominal_rate():
    """The 95 % interval of 1000 AR(1) series (n = 2000, mu = 5) covers mu at a rate
    inside [0.92, 0.975]."""
    rng = np.random.default_rng(20240601)
    series = 5.0 + _ar1(rng, (SEEDS, 2000))
    estimates = [batch_means(x) for x in series]
    assert all(e.n_batches == 30 and e.batch_size == 66 for e in estimates)
    rate = _coverage(estimates, 5.0)
    assert COVERAGE_BAND[0] <= rate <= COVERAGE_BAND[1], rate


@pytest.mark.parametrize("n", [500, 2000, 8000])
def test_batch_means_half_width_matches_the_ar1_closed_form(n):
    """The mean half width over 1000 series equals ``t_{b-1} c4(b) sqrt(Var Z_m / b)``
    (the exact variance of an AR(1) mean over a batch of m, ``c4`` the bias of s) within
    2.5 % (the mean's own sampling error is 0.4 %)."""
    rng = np.random.default_rng(n)
    widths = np.array([batch_means(x).half_width for x in _ar1(rng, (SEEDS, n))])
    b = default_batch_count(n)
    m = n // b
    expected = scipy.stats.t.ppf(0.975, b - 1) * _c4(b) * math.sqrt(_batch_mean_variance(m) / b)
    assert np.mean(widths) == pytest.approx(expected, rel=0.025)


def test_batch_means_half_width_shrinks_as_one_over_sqrt_n():
    """Four times the values (2000 → 8000, both 30 batches) halve the mean half width
    within 2.5 %, and at n = 8000 it is the asymptotic ``t_29 c4(30) sqrt(tau / n)``,
    ``tau = (1 + phi) / (1 - phi)`` the integrated autocorrelation time, within 2.5 %."""
    rng = np.random.default_rng(4)
    widths = {
        n: np.mean([batch_means(x).half_width for x in _ar1(rng, (SEEDS, n))])
        for n in (2000, 8000)
    }
    assert widths[2000] / widths[8000] == pytest.approx(2.0, rel=0.025)
    tau = (1 + PHI) / (1 - PHI)
    asymptotic = scipy.stats.t.ppf(0.975, 29) * _c4(30) * math.sqrt(tau / 8000)
    assert widths[8000] == pytest.approx(asymptotic, rel=0.025)


def test_batch_means_drops_leftovers_at_the_start_and_is_inf_when_too_short():
    """Leftovers (n mod b values) are dropped from the start; fewer than 2 · 10 values
    give one batch and an infinite half width; equal values give half width 0."""
    values = np.concatenate([np.full(7, 1e6), np.arange(400.0)])  # b = 20, m = 20
    estimate = batch_means(values)
    assert (estimate.n_batches, estimate.batch_size) == (20, 20)
    assert estimate.mean == pytest.approx(199.5, rel=1e-12)  # mean of 0 … 399
    short = batch_means(np.arange(19.0))
    assert math.isinf(short.half_width) and short.mean == pytest.approx(9.0, rel=1e-12)
    assert (short.n_batches, short.batch_size) == (1, 19)
    assert batch_means(np.full(500, 0.1)).half_width == 0.0


def test_batch_means_half_width_of_alternating_batches():
    """Batch means alternating ±1 (b = 10): s = sqrt(10/9), so the half width is
    ``t_{9, 0.975} · sqrt(10/9) / sqrt(10) = t_{9, 0.975} / 3``, with the tabulated
    t_{9, 0.975} = 2.262157 (and t_{9, 0.95} = 1.833113 for 90 %)."""
    values = np.repeat(np.tile([1.0, -1.0], 5), 4)  # 10 batches of 4
    estimate = batch_means(values, n_batches=10)
    assert estimate.mean == 0.0
    assert estimate.half_width == pytest.approx(2.262157 / 3.0, rel=1e-6)
    at_90 = batch_means(values, n_batches=10, confidence=0.90).half_width
    assert at_90 == pytest.approx(1.833113 / 3.0, rel=1e-6)


# ------------------------------------------------------------- correlated batches
def _ar1_with(phi: float, rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    """Zero-mean, unit-variance AR(1) series of coefficient ``phi`` (stationary start)."""
    innovations = rng.standard_normal(shape) * math.sqrt(1.0 - phi**2)
    previous = rng.standard_normal(shape[:-1] + (1,))
    return scipy.signal.lfilter([1.0], [1.0, -phi], innovations, axis=-1, zi=phi * previous)[0]


def test_short_batches_of_a_slow_series_undercover_and_the_lag1_correction_restores_it():
    """A long run's case: 40 revolutions of an AR(1) series with coefficient 0.7 (a
    correlation time of 5.7 revolutions) in 10 batches of 4. Plain batch means cover the
    true mean 0 in about 83 % of 4000 series; with the lag-1 correction at least 91 %,
    and at most 99 % (not an interval that covers everything). With a correlation time
    of 19 revolutions (0.9) the correction recovers part of the loss (57 % -> 87 %)."""
    rng = np.random.default_rng(23)
    for phi, plain_at_most, corrected_at_least in ((0.7, 0.87, 0.91), (0.9, 0.65, 0.83)):
        series = _ar1_with(phi, rng, (4000, 40))
        plain = _coverage([batch_means(x, n_batches=10) for x in series], 0.0)
        corrected = _coverage([batch_means(x, n_batches=10, lag1_correction=True)
                               for x in series], 0.0)
        assert plain < plain_at_most, (phi, plain)
        assert corrected_at_least <= corrected <= 0.99, (phi, corrected)


def test_the_lag1_correction_leaves_independent_batches_near_the_nominal_rate():
    """Independent values (white noise, 40 in 10 batches): the corrected interval covers
    in at most 98.5 % of 4000 series (the plain one at 95 %): the bias correction credits
    no correlation on average."""
    rng = np.random.default_rng(24)
    series = rng.standard_normal((4000, 40))
    plain = _coverage([batch_means(x, n_batches=10) for x in series], 0.0)
    corrected = _coverage([batch_means(x, n_batches=10, lag1_correction=True)
                           for x in series], 0.0)
    assert 0.94 <= plain <= 0.96, plain
    assert plain < corrected <= 0.985, corrected


def test_lag1_autocorrelation_undoes_its_estimate_s_bias():
    """Ten AR(1) batch means of coefficient 0.5: the raw lag-1 estimate averages about
    0.5 - (1 + 4 0.5)/10 = 0.2 (Marriott & Pope 1954); the corrected one is within 0.08
    of 0.5 over 4000 sequences (its limits at 0 and 0.8 aside)."""
    rng = np.random.default_rng(25)
    z = _ar1_with(0.5, rng, (4000, 10))
    d = z - z.mean(axis=1, keepdims=True)
    raw = np.sum(d[:, 1:] * d[:, :-1], axis=1) / np.sum(d * d, axis=1)
    assert np.mean(raw) == pytest.approx(0.2, abs=0.05)
    unlimited = (raw * 10 + 1) / 6
    assert np.mean(unlimited) == pytest.approx(0.5, abs=0.08)
    corrected = np.array([lag1_autocorrelation(row) for row in z])
    assert np.all((corrected >= 0.0) & (corrected <= MAX_LAG1_CORRELATION))
    inside = (unlimited > 0.0) & (unlimited < MAX_LAG1_CORRELATION)
    assert np.allclose(corrected[inside], unlimited[inside], rtol=1e-12)


def test_lag1_autocorrelation_at_its_limits():
    """No spread: 0; alternating batch means (r = -0.9): 0, no narrowing; a ramp
    (r = 0.7, corrected 1.33): the limit 0.8, an interval three times as wide."""
    assert lag1_autocorrelation(np.full(10, 3.0)) == 0.0
    assert lag1_autocorrelation(np.tile([1.0, -1.0], 5)) == 0.0
    assert lag1_autocorrelation(np.arange(10.0)) == MAX_LAG1_CORRELATION
    values = np.repeat(np.arange(10.0), 4)  # batch means 0 ... 9
    widened = batch_means(values, n_batches=10, lag1_correction=True).half_width
    assert widened == pytest.approx(3.0 * batch_means(values, n_batches=10).half_width,
                                    rel=1e-12)


# --------------------------------------------------------------------------- r.m.s. and ratio
def test_root_mean_square_covers_the_true_rms():
    """Mean squares ``(a + y_t)²`` of an AR(1) ``y`` (s.d. s = 0.5, a = 1) have mean
    ``a² + s²``, so the true r.m.s. is sqrt(1.25); the 95 % delta-method interval over
    1000 series (n = 2000) covers it at a rate inside [0.92, 0.975]."""
    rng = np.random.default_rng(7)
    squares = (1.0 + _ar1(rng, (SEEDS, 2000), sd=0.5)) ** 2
    estimates = [root_mean_square(x) for x in squares]
    rate = _coverage(estimates, math.sqrt(1.25))
    assert COVERAGE_BAND[0] <= rate <= COVERAGE_BAND[1], rate


def test_root_mean_square_equal_values_and_closed_form_width():
    """Equal mean squares: r.m.s. exact, half width 0; otherwise ``h_ms / (2 rms)``."""
    flat = root_mean_square(np.full(300, 4.0))
    assert (flat.mean, flat.half_width) == (2.0, 0.0)
    values = np.repeat(np.tile([5.0, 3.0], 5), 4)  # mean square 4, batch means 4 ± 1
    estimate = root_mean_square(values, n_batches=10)
    assert estimate.mean == 2.0
    assert estimate.half_width == pytest.approx(2.262157 / 3.0 / (2 * 2.0), rel=1e-6)


def test_ratio_batch_means_covers_the_true_ratio():
    """Blows per revolution ``N_t = max(0, round(3 + y_t))`` (y an AR(1), some
    revolutions without a blow) and energy ``E_t = a N_t + sqrt(N_t) · 0.8 · u_t`` (u an
    independent zero-mean AR(1)) have ``E[E]/E[N] = a = 2.5`` J exactly; the 95 %
    interval over 1000 series (n = 2000) covers it at a rate inside [0.92, 0.975]."""
    rng = np.random.default_rng(11)
    blows = np.maximum(0.0, np.round(3.0 + _ar1(rng, (SEEDS, 2000))))
    energy = 2.5 * blows + np.sqrt(blows) * 0.8 * _ar1(rng, (SEEDS, 2000))
    assert (blows == 0).any()
    estimates = [ratio_batch_means(e, n) for e, n in zip(energy, blows, strict=True)]
    rate = _coverage(estimates, 2.5)
    assert COVERAGE_BAND[0] <= rate <= COVERAGE_BAND[1], rate


def test_ratio_batch_means_exact_ratio_and_zero_denominator():
    """``num = a · den`` exactly: ratio a, half width 0; denominators summing to 0: nan."""
    den = np.tile([0.0, 1.0, 2.0, 3.0], 100)
    exact = ratio_batch_means(1.5 * den, den)
    assert exact.mean == pytest.approx(1.5, rel=1e-14)
    assert exact.half_width == pytest.approx(0.0, abs=1e-12)
    undefined = ratio_batch_means(np.ones(400), np.zeros(400))
    assert math.isnan(undefined.mean) and math.isnan(undefined.half_width)


# --------------------------------------------------------------------------- MSER-5
def test_mser_statistic_of_a_ramp_is_the_closed_form():
    """Batch means ``Z_j = j`` of a ramp: ``MSER(d) = (L² - 1) / (12 L)``, ``L = k - d``,
    minimal at the last allowed ``d`` (10 batches left): not stationary."""
    ramp = np.repeat(np.arange(60.0), 5)  # k = 60 batches of 5 equal values
    remaining = 60.0 - np.arange(60 - MIN_BATCHES + 1)
    np.testing.assert_allclose(
        mser_statistic(ramp), (remaining**2 - 1) / (12 * remaining), rtol=1e-12
    )
    assert mser_truncation(ramp) == (60 - MIN_BATCHES) * 5
    assert not is_stationary(ramp)


def test_mser_truncates_a_decayed_transient():
    """300 values of an offset ``10 sd · exp(-t / 40)`` on an AR(1), then the AR(1) alone
    (n = 2000, 1000 seeds). The offset falls below 1 sd at t = 40 ln 10 = 92: the median
    truncation is >= 80, none is before t = 50 (offset 2.9 sd), every one lies in the first
    half (stationary); the truncation cuts the mean squared error of the mean at least
    fourfold (the untruncated mean is biased by 10 · 40 / 2000 = 0.2 sd), and the
    interval of what remains covers mu at a rate inside [0.92, 0.975]."""
    rng = np.random.default_rng(3)
    t = np.arange(2000)
    offset = np.where(t < 300, 10.0 * np.exp(-t / 40.0), 0.0)
    series = _ar1(rng, (SEEDS, 2000)) + offset
    drops = np.array([mser_truncation(x) for x in series])
    assert np.median(drops) >= 80, np.median(drops)
    assert drops.min() >= 50 and drops.max() <= 1000, (drops.min(), drops.max())
    assert all(is_stationary(x) for x in series)
    kept = [batch_means(x[d:]) for x, d in zip(series, drops, strict=True)]
    whole = [batch_means(x) for x in series]
    mse_kept = np.mean([e.mean**2 for e in kept])
    assert mse_kept < 0.25 * np.mean([e.mean**2 for e in whole])
    rate = _coverage(kept, 0.0)
    assert COVERAGE_BAND[0] <= rate <= COVERAGE_BAND[1], rate


def test_mser_keeps_a_stationary_series():
    """A stationary AR(1) (n = 2000, 200 seeds): stationary, and every truncation is at
    most 10 % of the series."""
    rng = np.random.default_rng(5)
    series = _ar1(rng, (200, 2000))
    drops = np.array([mser_truncation(x) for x in series])
    assert drops.max() <= 200, drops.max()
    assert all(is_stationary(x) for x in series)


def test_mser_flags_a_linear_trend():
    """An AR(1) plus a linear rise of 20 sd over the whole series (n = 1000, 200 seeds).
    For a slope ``c`` per batch, ``MSER(L) ≈ (s_Z² + c² L² / 12) / L`` over the last L
    batches is least at ``L = sqrt(12) s_Z / c`` ≈ 27 of the 200 batches (s_Z = 0.78 sd
    for batches of 5): the minimum lies in the second half, so no seed is stationary."""
    rng = np.random.default_rng(9)
    series = _ar1(rng, (200, 1000)) + 20.0 * np.arange(1000) / 1000
    assert not any(is_stationary(x) for x in series)
    assert all(mser_truncation(x) > 500 for x in series)


def test_mser_too_short_is_not_stationary():
    """Fewer than 2 · 10 batches cannot be judged: drop 0, not stationary."""
    values = np.random.default_rng(0).standard_normal(99)  # 19 batches of 5
    assert not is_stationary(values)
    assert mser_truncation(np.zeros(40)) == 0  # 8 batches: no statistic at all
    assert mser_statistic(np.zeros(40)).size == 0
    assert not is_stationary(np.zeros(40))


# --------------------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    ("call", "name"),
    [
        (lambda bad: batch_means(bad), "values"),
        (lambda bad: mser_truncation(bad), "values"),
        (lambda bad: is_stationary(bad), "values"),
        (lambda bad: mser_statistic(bad), "values"),
        (lambda bad: root_mean_square(bad), "mean_squares"),
        (lambda bad: ratio_batch_means(bad, np.ones(3)), "numerators"),
        (lambda bad: ratio_batch_means(np.ones(3), bad), "denominators"),
    ],
)
@pytest.mark.parametrize("bad", [[], [1.0, math.nan, 2.0], [1.0, math.inf, 2.0]])
def test_bad_series_raise_naming_the_argument(call, name, bad):
    """Empty, NaN or infinite series raise a ValueError naming the argument."""
    with pytest.raises(ValueError, match=name):
        call(bad)


def test_bad_options_raise_naming_the_argument():
    """2-D series, too few batches, confidence 1, batch size 0, negative mean squares and
    unequal lengths raise a ValueError naming the argument."""
    values = np.arange(100.0)
    with pytest.raises(ValueError, match="values"):
        batch_means(np.ones((10, 10)))
    with pytest.raises(ValueError, match="n_batches"):
        batch_means(values, n_batches=1)
    with pytest.raises(ValueError, match="confidence"):
        batch_means(values, confidence=1.0)
    with pytest.raises(ValueError, match="batch_size"):
        mser_truncation(values, batch_size=0)
    with pytest.raises(ValueError, match="mean_squares"):
        root_mean_square(-values)
    with pytest.raises(ValueError, match="denominators"):
        ratio_batch_means(values, values[:-1])


def test_batch_settings_are_keywords():
    """``n_batches`` and ``confidence`` are keyword-only: a positional 20 is refused, not
    taken as a batch count."""
    values = np.random.default_rng(3).standard_normal(400)
    with pytest.raises(TypeError):
        batch_means(values, 20)
    assert batch_means(values, n_batches=20) == batch_means(values=values, n_batches=20)
