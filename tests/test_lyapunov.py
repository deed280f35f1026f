"""The largest Lyapunov exponent (hammerstudy.sim.lyapunov) against published values and
closed forms.

* Lorenz system (sigma 10, rho 28, beta 8/3): largest exponent 0.9056 1/s (Sprott,
  *Chaos and Time-Series Analysis*, Oxford 2003, App. A; Viswanath 1998, PhD thesis,
  Cornell, gives 0.905630…), integrated by SciPy's DOP853 at rtol 1e-10, atol 1e-12.
* A damped, harmonically forced linear oscillator ``x'' + 2 zeta w x' + w² x = F cos(W t)``
  sampled once per forcing period: the separation of two solutions obeys the free,
  underdamped equation and decays as ``exp(-zeta w t)``, so the exponent is ``-zeta w``.
* Maps with closed forms: the logistic map ``4 x (1 - x)`` (exponent ln 2 per
  iteration, Ulam & von Neumann 1947), a linear map (the log of its spectral radius), a
  rotation (0).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.integrate

from hammerstudy.sim.lyapunov import (
    LyapunovEstimate,
    classify,
    largest_lyapunov_exponent,
    log_growths,
)

LORENZ_EXPONENT_1_S = 0.9056  # Sprott (2003); Viswanath (1998): 0.905630
LORENZ_INTERVAL_S = 0.5
ODE_TOLERANCES = {"method": "DOP853", "rtol": 1e-10, "atol": 1e-12}


def _lorenz(t, s):
    x, y, z = s
    return [10.0 * (y - x), x * (28.0 - z) - y, x * y - 8.0 / 3.0 * z]


def _lorenz_advance(state, k):
    """One interval of LORENZ_INTERVAL_S (autonomous: k is not needed)."""
    solution = scipy.integrate.solve_ivp(
        _lorenz, (0.0, LORENZ_INTERVAL_S), state, **ODE_TOLERANCES
    )
    return solution.y[:, -1]


def _lorenz_estimate(duration_s: float) -> LyapunovEstimate:
    """The exponent over ``duration_s`` on the attractor (a 20 s transient first), the
    first 2 s discarded; perturbation 1e-6, 500 times the ~2e-9 error of one interval
    at rtol 1e-10 on a state of size ~20, and small enough (the separation grows at
    most ~100-fold in 0.5 s) to stay linear on the attractor of size ~20."""
    on_attractor = scipy.integrate.solve_ivp(
        _lorenz, (0.0, 20.0), [1.0, 1.0, 20.0], **ODE_TOLERANCES
    ).y[:, -1]
    return largest_lyapunov_exponent(
        _lorenz_advance,
        on_attractor,
        interval_s=LORENZ_INTERVAL_S,
        n_intervals=round(duration_s / LORENZ_INTERVAL_S),
        perturbation=1e-6,
        discard=4,
    )


@pytest.fixture(scope="module")
def lorenz_300_s() -> LyapunovEstimate:
    return _lorenz_estimate(300.0)


def test_lorenz_exponent_is_the_published_value(lorenz_300_s):
    """300 s (600 intervals of 0.5 s, ~3.5 s of run time): within 10 % of 0.9056 1/s (the
    statistical error of 300 s is ~3 %), and the published value lies inside the
    estimate's 95 % interval widened by half (a margin for the error of the error bar)."""
    estimate = lorenz_300_s
    assert estimate.n_intervals == 600 - 4
    assert estimate.exponent_1_s == pytest.approx(LORENZ_EXPONENT_1_S, rel=0.10)
    assert 0.0 < estimate.half_width_1_s < 0.15 * LORENZ_EXPONENT_1_S
    assert abs(estimate.exponent_1_s - LORENZ_EXPONENT_1_S) <= 1.5 * estimate.half_width_1_s


@pytest.mark.slow
def test_lorenz_exponent_converges_over_a_long_run():
    """2000 s (4000 intervals, ~22 s): within 3 % of 0.9056 1/s (the statistical error of
    2000 s is ~0.6 %), and the published value within 1.5 half widths."""
    estimate = _lorenz_estimate(2000.0)
    assert estimate.exponent_1_s == pytest.approx(LORENZ_EXPONENT_1_S, rel=0.03)
    assert abs(estimate.exponent_1_s - LORENZ_EXPONENT_1_S) <= 1.5 * estimate.half_width_1_s


def test_lorenz_is_chaotic(lorenz_300_s):
    """Exponent minus half width > the 0.05 1/s tolerance: "chaotic"."""
    assert classify(lorenz_300_s, tolerance_1_s=0.05) == "chaotic"


def test_forced_damped_oscillator_exponent_is_minus_zeta_omega():
    """zeta = 0.05, w = 2 pi rad/s, W = 1.3 w, F = 1, sampled at the forcing period
    T = 2 pi / W (k-th interval from k T, so the forcing phase is right), state scaled
    as (x, x' / w), 100 periods with 5 discarded: ``-zeta w = -0.31416`` 1/s within 1 %
    (the direction's rotation in the scaled norm adds at most ~2 zeta / (zeta w T n)
    = 0.4 %), and "periodic"."""
    zeta, omega = 0.05, 2.0 * math.pi
    forcing = 1.3 * omega
    period_s = 2.0 * math.pi / forcing

    def rhs(t, s):
        return [s[1], math.cos(forcing * t) - 2.0 * zeta * omega * s[1] - omega**2 * s[0]]

    def advance(state, k):
        span = (k * period_s, (k + 1) * period_s)
        return scipy.integrate.solve_ivp(rhs, span, state, **ODE_TOLERANCES).y[:, -1]

    estimate = largest_lyapunov_exponent(
        advance,
        [0.0, 0.0],
        interval_s=period_s,
        n_intervals=100,
        perturbation=1e-6,
        scale=[1.0, omega],
        discard=5,
    )
    assert estimate.n_intervals == 95
    assert estimate.exponent_1_s == pytest.approx(-zeta * omega, rel=0.01)
    assert classify(estimate, tolerance_1_s=0.05) == "periodic"


def test_logistic_map_exponent_is_ln_2():
    """``x -> 4 x (1 - x)``, 20 000 iterations as a map (interval 1): ln 2 within 1 %
    (Ulam & von Neumann 1947), and "chaotic"."""
    estimate = largest_lyapunov_exponent(
        lambda s, k: 4.0 * s * (1.0 - s),
        [0.3],
        interval_s=1.0,
        n_intervals=20_000,
        perturbation=1e-9,
        discard=10,
    )
    assert estimate.exponent_1_s == pytest.approx(math.log(2.0), rel=0.01)
    assert classify(estimate, tolerance_1_s=0.01) == "chaotic"


def test_discarded_intervals_remove_the_alignment_transient():
    """The linear map ``[[2, 100], [0, 0.5]]`` started along its contracting axis: the first
    interval grows the separation 100-fold while it turns into the expanding direction;
    with 5 intervals discarded the exponent is ln 2 (the spectral radius) within 1e-3."""
    matrix = np.array([[2.0, 100.0], [0.0, 0.5]])
    estimate = largest_lyapunov_exponent(
        lambda s, k: matrix @ s,
        [0.0, 0.0],
        interval_s=1.0,
        n_intervals=30,
        perturbation=1.0,
        discard=5,
        direction=[0.0, 1.0],
    )
    assert estimate.n_intervals == 25
    assert estimate.exponent_1_s == pytest.approx(math.log(2.0), rel=1e-3)
    growths = log_growths(
        lambda s, k: matrix @ s, [0.0, 0.0], n_intervals=3, perturbation=1.0,
        direction=[0.0, 1.0],
    )  # |A e2| / |e2| in the r.m.s. norm: sqrt(100² + 0.5²)
    assert growths[0] == pytest.approx(math.log(math.hypot(100.0, 0.5)), rel=1e-12)
    scaled = log_growths(
        lambda s, k: matrix @ s, [0.0, 0.0], n_intervals=1, perturbation=1.0,
        scale=[100.0, 1.0], direction=[0.0, 1.0],
    )  # in units of the scale, A e2 = (100 / 100, 0.5 / 1)
    assert scaled[0] == pytest.approx(math.log(math.hypot(1.0, 0.5)), rel=1e-12)


def test_half_width_covers_the_exponent_of_random_multipliers():
    """``x -> exp(g_k) x`` with ``g_k`` independent N(mu, sigma²) (mu = 0.1, sigma = 0.5)
    and interval 0.25 s: the log growths are exactly the ``g_k``, so the exponent is
    ``mu / 0.25 = 0.4`` 1/s, and the 95 % interval of 200 seeded runs of 100 intervals
    (10 independent normal batch means: an exact t interval) covers it at a rate in
    [0.90, 0.985], ±3 binomial standard deviations (0.0154) around 0.95."""
    covered = 0
    for seed in range(200):
        multipliers = np.exp(np.random.default_rng(seed).normal(0.1, 0.5, 100))
        estimate = largest_lyapunov_exponent(
            lambda s, k, a=multipliers: a[k] * s,
            [1.0],
            interval_s=0.25,
            n_intervals=100,
            perturbation=1e-3,
        )
        covered += abs(estimate.exponent_1_s - 0.4) <= estimate.half_width_1_s
    assert 0.90 <= covered / 200 <= 0.985, covered / 200


def test_rotation_is_a_torus():
    """A rotation by 2 pi (golden ratio) per interval is an isometry: every log growth is
    0, so the exponent and its half width are 0 and the label is "torus"."""
    angle = math.pi * (math.sqrt(5.0) - 1.0)
    rotation = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
    estimate = largest_lyapunov_exponent(
        lambda s, k: rotation @ s, [1.0, 0.0], interval_s=0.1, n_intervals=100,
        perturbation=1e-3,
    )
    assert estimate.exponent_1_s == pytest.approx(0.0, abs=1e-12)
    assert estimate.half_width_1_s == pytest.approx(0.0, abs=1e-12)
    assert classify(estimate, tolerance_1_s=0.01) == "torus"


def test_classify_thresholds():
    """The three labels at their boundaries (exponent ± half width against ±tolerance)."""
    assert classify(LyapunovEstimate(0.31, 0.2, 100), tolerance_1_s=0.1) == "chaotic"
    assert classify(LyapunovEstimate(0.29, 0.2, 100), tolerance_1_s=0.1) == "torus"
    assert classify(LyapunovEstimate(-0.29, 0.2, 100), tolerance_1_s=0.1) == "torus"
    assert classify(LyapunovEstimate(-0.31, 0.2, 100), tolerance_1_s=0.1) == "periodic"


def test_the_estimate_stops_where_decided_says_and_agrees_with_the_full_one():
    """The logistic map (exponent ln 2 per step): asked from discard + 21 intervals on,
    every 4, a ``decided`` that is always true stops it at the first question, one that
    is never true runs all ``n_intervals``; the early estimate uses the first intervals of
    the full one, so their means agree within the early half-width."""
    def logistic(state, k):
        return 4.0 * state * (1.0 - state)

    asked = []

    def never(estimate):
        asked.append(estimate.n_intervals)
        return False

    kwargs = dict(interval_s=1.0, n_intervals=60, perturbation=1e-9, discard=8)
    full = largest_lyapunov_exponent(logistic, [0.3], decided=never, **kwargs)
    early = largest_lyapunov_exponent(logistic, [0.3], decided=lambda e: True, **kwargs)
    assert full.n_intervals == 52 and early.n_intervals == 21
    assert asked == [21, 25, 29, 33, 37, 41, 45, 49]  # 60 itself is the end, not a question
    assert abs(early.exponent_1_s - full.exponent_1_s) <= early.half_width_1_s
    plain = largest_lyapunov_exponent(logistic, [0.3], **kwargs)
    assert plain == full  # without the question, the same numbers


def test_a_long_run_s_estimate_is_decided_two_half_widths_from_each_boundary():
    """``lyapunov_decided``: the boundaries are ± (threshold + half-width); an exponent
    2 half-widths beyond the upper one (chaotic) or inside both by 2 (a torus) is decided,
    one just short of it is not, nor is an exponent without an interval."""
    from hammerstudy.sim.long_run import LYAPUNOV_DECIDED_HALF_WIDTHS as k
    from hammerstudy.sim.long_run import lyapunov_decided

    threshold, half = 0.3, 1.0
    upper = threshold + half
    assert k == 2.0
    assert lyapunov_decided(LyapunovEstimate(upper + k * half + 1e-3, half, 21), threshold)
    assert not lyapunov_decided(LyapunovEstimate(upper + k * half - 1e-3, half, 21),
                                threshold)
    assert not lyapunov_decided(LyapunovEstimate(0.0, half, 21), threshold)  # 1.3 from each
    assert lyapunov_decided(LyapunovEstimate(0.0, 0.1, 21), threshold)  # 0.4 > 0.2 from each
    assert not lyapunov_decided(LyapunovEstimate(5.0, math.inf, 21), threshold)


# --------------------------------------------------------------------------- bad input
def _identity(state, k):
    return state


@pytest.mark.parametrize(
    ("options", "name"),
    [
        ({"perturbation": 0.0}, "perturbation"),
        ({"perturbation": -1e-6}, "perturbation"),
        ({"perturbation": math.nan}, "perturbation"),
        ({"n_intervals": 25, "discard": 5}, "n_intervals"),
        ({"n_intervals": 20}, "n_intervals"),
        ({"discard": -1}, "discard"),
        ({"interval_s": 0.0}, "interval_s"),
        ({"scale": [1.0, 0.0]}, "scale"),
        ({"scale": [1.0]}, "scale"),
        ({"direction": [0.0, 0.0]}, "direction"),
    ],
)
def test_bad_options_raise_naming_the_argument(options, name):
    arguments = {"interval_s": 1.0, "n_intervals": 50, "perturbation": 1e-6} | options
    with pytest.raises(ValueError, match=name):
        largest_lyapunov_exponent(_identity, [1.0, 2.0], **arguments)


def test_bad_state_and_advance_raise_naming_them():
    """A NaN or empty state, an advance returning NaN, a collapsing separation, and a
    negative tolerance raise ValueErrors naming the culprit."""
    options = {"interval_s": 1.0, "n_intervals": 50, "perturbation": 1e-6}
    with pytest.raises(ValueError, match="state"):
        largest_lyapunov_exponent(_identity, [1.0, math.nan], **options)
    with pytest.raises(ValueError, match="state"):
        largest_lyapunov_exponent(_identity, [], **options)
    with pytest.raises(ValueError, match="advance"):
        largest_lyapunov_exponent(lambda s, k: s * math.nan, [1.0, 2.0], **options)
    with pytest.raises(ValueError, match="perturbation"):
        largest_lyapunov_exponent(lambda s, k: np.zeros(2), [1.0, 2.0], **options)
    with pytest.raises(ValueError, match="tolerance_1_s"):
        classify(LyapunovEstimate(0.0, 0.0, 30), tolerance_1_s=-1.0)
