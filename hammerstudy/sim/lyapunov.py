"""The largest Lyapunov exponent of a map, or of a flow sampled at a fixed interval.

:func:`largest_lyapunov_exponent` follows a reference trajectory and a perturbed one
through ``n_intervals`` applications of a one-interval map ``advance(state, k)`` (for
the hammer: one crank revolution of the model, the k-th), renormalising their
separation back to its initial size after every interval and averaging the logarithm
of its growth (Benettin et al. 1980; Wolf et al. 1985). :func:`classify` reads the
sign of the estimate against its error bar: ``"chaotic"`` (> 0), ``"periodic"`` (< 0:
a stable periodic orbit or equilibrium), or ``"torus"`` (0 within the tolerance:
quasi-periodic motion, or a marginal case).

The separation is measured in the scaled norm ``||(x - y) / scale||`` with the
r.m.s. over components, :func:`hammerstudy.sim.shooting.scaled_norm` (so that with the
kernel's error weights as ``scale`` a perturbation of 1e-6 means 1e-6 of each
component's scale). The perturbation must be well above the integration noise of
``advance`` (the error of one interval, in the same norm) and small enough for the
separation to stay in the linear regime over one interval.

References
----------
Benettin, G., Galgani, L., Giorgilli, A., Strelcyn, J.-M. (1980). Lyapunov
characteristic exponents for smooth dynamical systems and for Hamiltonian systems; a
method for computing all of them. Part 1: Theory. *Meccanica* 15, 9-20.
Wolf, A., Swift, J. B., Swinney, H. L., Vastano, J. A. (1985). Determining Lyapunov
exponents from a time series. *Physica D* 16, 285-317.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..metrics.stationarity import batch_means
from .shooting import scaled_norm

__all__ = ["LyapunovEstimate", "largest_lyapunov_exponent", "log_growths", "classify", "REGIMES"]

REGIMES = ("chaotic", "torus", "periodic")
"""The labels of :func:`classify`."""

#: Intervals that must remain after ``discard``: more than twice the ten batches of
#: :func:`hammerstudy.metrics.stationarity.batch_means`, so its error bar is finite.
MIN_KEPT_INTERVALS = 20
#: Seed of the default direction of the initial perturbation (a fixed, generic one).
DIRECTION_SEED = 19850701


@dataclass(frozen=True)
class LyapunovEstimate:
    """The largest Lyapunov exponent ``exponent_1_s`` [1/s] and the half width
    ``half_width_1_s`` [1/s] of its 95 % confidence interval (batch means of the
    per-interval log growths), averaged over ``n_intervals`` intervals (those kept after
    the discarded ones)."""

    exponent_1_s: float
    half_width_1_s: float
    n_intervals: int


def _require_positive(value, name: str) -> float:
    """``value`` as a float if finite and > 0, else a ValueError naming it."""
    number = float(value)
    if not (math.isfinite(number) and number > 0.0):
        raise ValueError(f"{name} = {value!r} is out of range: must be a finite number > 0")
    return number


def _require_integer(value, name: str, minimum: int) -> int:
    """``value`` as an int >= ``minimum``, else a ValueError naming it."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValueError(f"{name} = {value!r} is out of range: must be an integer >= {minimum}")
    return int(value)


def _require_state(value, name: str, size: int | None = None) -> np.ndarray:
    """``value`` as a finite, non-empty 1-D float64 array (of ``size``), else a ValueError."""
    array = np.asarray(value, dtype=np.float64)
    if array.ndim != 1 or array.size == 0 or (size is not None and array.size != size):
        wanted = "a non-empty one-dimensional array" if size is None else f"{size} values"
        raise ValueError(f"{name} has shape {array.shape}: must be {wanted}")
    if not np.isfinite(array).all():
        raise ValueError(f"{name} contains NaN or infinite values: must be finite")
    return array


def _initial_direction(direction, scale: np.ndarray) -> np.ndarray:
    """A separation of scaled norm 1: ``direction`` (default: a fixed pseudo-random
    vector) normalised in the scaled norm."""
    if direction is None:
        unit = np.random.default_rng(DIRECTION_SEED).standard_normal(scale.size)
    else:
        unit = _require_state(direction, "direction", scale.size)
    size = scaled_norm(unit, np.ones(scale.size))
    if size == 0.0:
        raise ValueError("direction is zero: must be a non-zero vector")
    return unit / size * scale


def log_growths(
    advance: Callable[[np.ndarray, int], np.ndarray],
    state,
    *,
    n_intervals: int,
    perturbation: float,
    scale=None,
    direction=None,
) -> np.ndarray:
    """The log growth ``ln(d_k / perturbation)`` of the separation over each interval.

    The reference ``x`` and the perturbed ``y = x + perturbation · u`` (``u`` of scaled
    norm 1) are both advanced one interval; ``d_k = ||(y - x) / scale||``; then ``y`` is
    put back at distance ``perturbation`` from ``x`` along ``y - x`` (Benettin et al.
    1980), so the separation follows the leading direction without leaving the linear
    regime.

    Parameters
    ----------
    advance : callable
        ``advance(state, k) -> state`` after interval ``k`` (0, 1, … from ``state``).
    state : array_like
        Initial state (finite, 1-D).
    n_intervals : int
        Intervals to follow, >= 1.
    perturbation : float
        Initial and renormalised separation in the scaled norm, > 0.
    scale : array_like, optional
        Per-component scale of the norm, finite and > 0 (default 1).
    direction : array_like, optional
        Initial direction of the separation (default a fixed pseudo-random one).

    Returns
    -------
    numpy.ndarray
        ``n_intervals`` log growths [-] (nepers per interval).
    """
    count = _require_integer(n_intervals, "n_intervals", 1)
    growths = np.empty(count)
    for k, growth in zip(range(count), _growths(advance, state, perturbation=perturbation,
                                                scale=scale, direction=direction),
                           strict=False):  # the growths go on: the first ``count``
        growths[k] = growth
    return growths


def _growths(advance, state, *, perturbation, scale, direction):
    """The log growths of :func:`log_growths`, one interval at a time (a generator)."""
    x = _require_state(state, "state")
    size = _require_positive(perturbation, "perturbation")
    weights = np.ones(x.size) if scale is None else _require_state(scale, "scale", x.size)
    if not (weights > 0.0).all():
        raise ValueError("scale contains values <= 0: every component's scale must be > 0")
    y = x + size * _initial_direction(direction, weights)
    k = 0
    while True:
        x = _require_state(advance(x, k), f"advance(state, {k}) of the reference")
        y = _require_state(advance(y, k), f"advance(state, {k}) of the perturbed state", x.size)
        distance = scaled_norm(y - x, weights)
        if distance == 0.0:
            raise ValueError(
                f"perturbation = {perturbation!r} collapsed to 0 over interval {k}: it is "
                "below the resolution of the state; choose a larger perturbation"
            )
        yield math.log(distance / size)
        y = x + (y - x) * (size / distance)
        k += 1


def largest_lyapunov_exponent(
    advance: Callable[[np.ndarray, int], np.ndarray],
    state,
    *,
    interval_s: float,
    n_intervals: int,
    perturbation: float,
    scale=None,
    discard: int = 0,
    direction=None,
    decided: Callable[[LyapunovEstimate], bool] | None = None,
    check_every: int = 4,
) -> LyapunovEstimate:
    """The largest Lyapunov exponent by renormalised two-trajectory separation.

    Benettin et al. (1980), Wolf et al. (1985): the mean of the per-interval log growths
    of :func:`log_growths`, after dropping the first ``discard`` (while the separation
    turns into the leading direction), divided by ``interval_s``. The half width is the
    95 % batch-means interval of those log growths
    (:func:`hammerstudy.metrics.stationarity.batch_means`) over ``interval_s``.

    Parameters
    ----------
    advance : callable
        ``advance(state, k) -> state`` one interval later; ``k`` is the interval's index
        (0 for the first), so that a forced system can start interval k at
        ``k · interval_s``.
    state : array_like
        Initial state (finite, 1-D), ideally already on the attractor.
    interval_s : float
        Duration of one interval [s], > 0 (1 for a map, to get the exponent per
        iteration).
    n_intervals : int
        Intervals to integrate, > ``discard + 20``.
    perturbation : float
        Separation [-] in the scaled norm, > 0; well above the integration noise of
        ``advance`` (its error over one interval in that norm), yet small enough that
        the separation grows linearly over one interval. The caller chooses it.
    scale : array_like, optional
        Per-component scale of the norm ``||(x - y) / scale||`` (r.m.s. over
        components), finite and > 0; default 1 for every component.
    discard : int
        Leading intervals left out of the average, >= 0.
    direction : array_like, optional
        Initial direction of the separation (default a fixed pseudo-random one).
    decided : callable, optional
        ``decided(estimate) -> bool``: asked of the estimate so far once more than
        ``discard + 20`` intervals are in, and then every ``check_every`` intervals; the
        estimate stops at the first True (its interval then says what it decided), or
        after ``n_intervals``.
    check_every : int
        Intervals between two questions to ``decided``, >= 1.

    Returns
    -------
    LyapunovEstimate
        ``exponent_1_s`` and ``half_width_1_s`` [1/s], ``n_intervals`` averaged.
    """
    duration = _require_positive(interval_s, "interval_s")
    dropped = _require_integer(discard, "discard", 0)
    count = _require_integer(n_intervals, "n_intervals", 1)
    if count <= dropped + MIN_KEPT_INTERVALS:
        raise ValueError(
            f"n_intervals = {n_intervals!r} is too small: must exceed discard + "
            f"{MIN_KEPT_INTERVALS} = {dropped + MIN_KEPT_INTERVALS}"
        )
    every = _require_integer(check_every, "check_every", 1)
    first = dropped + MIN_KEPT_INTERVALS + 1
    growths = np.empty(count)
    done = 0
    for done, growth in enumerate(_growths(advance, state, perturbation=perturbation,
                                           scale=scale, direction=direction), 1):
        growths[done - 1] = growth
        if done == count:
            break
        if decided is not None and done >= first and (done - first) % every == 0 and \
                decided(_estimate(growths[dropped:done], duration)):
            break
    return _estimate(growths[dropped:done], duration)


def _estimate(growths: np.ndarray, duration: float) -> LyapunovEstimate:
    """The exponent [1/s] and its 95 % half-width from the kept log growths."""
    estimate = batch_means(growths)
    return LyapunovEstimate(
        exponent_1_s=float(np.mean(growths)) / duration,
        half_width_1_s=estimate.half_width / duration,
        n_intervals=growths.size,
    )


def classify(estimate: LyapunovEstimate, *, tolerance_1_s: float) -> str:
    """The motion's regime from the sign of its largest Lyapunov exponent.

    * ``"chaotic"`` — ``exponent - half_width > tolerance``: positive beyond its error;
    * ``"periodic"`` — ``exponent + half_width < -tolerance``: negative beyond its
      error (a stable periodic orbit, or equilibrium, of the sampled map);
    * ``"torus"`` — otherwise: zero within error and tolerance (quasi-periodic motion
      on a torus, whose largest exponent is 0; also a marginal case the estimate cannot
      decide, which a longer run may resolve).

    Parameters
    ----------
    estimate : LyapunovEstimate
        From :func:`largest_lyapunov_exponent`.
    tolerance_1_s : float
        How far from 0 [1/s] an exponent must lie, beyond its half width, to count as
        non-zero; finite and >= 0.

    Returns
    -------
    str
        One of :data:`REGIMES`.
    """
    tolerance = float(tolerance_1_s)
    if not (math.isfinite(tolerance) and tolerance >= 0.0):
        raise ValueError(
            f"tolerance_1_s = {tolerance_1_s!r} is out of range: must be finite and >= 0"
        )
    if estimate.exponent_1_s - estimate.half_width_1_s > tolerance:
        return "chaotic"
    if estimate.exponent_1_s + estimate.half_width_1_s < -tolerance:
        return "periodic"
    return "torus"
