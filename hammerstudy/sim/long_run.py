"""A motion without a stable periodic orbit, measured as what it is.

Where no stable period converges (a torus, chaos, an unstable orbit, or a motion still
settling when ``sim.max_settle_s`` ran out), a window of fixed length would give a
number that moves with the window and the solver tolerance. :func:`measure_long_run`
instead (``docs/model.md#measuring-a-motion``):

1. integrates one revolution at a time, reducing each to its values
   (:func:`hammerstudy.sim.revolutions.revolution_values`), the W_h filter running
   across the revolutions;
2. **stationarity first**: every :data:`CHECK_REVOLUTIONS` revolutions, MSER
   truncation (:func:`hammerstudy.metrics.stationarity.mser_truncation`) of the
   per-revolution a_hw, P_UC maximum, cutting-force peak and blow count decides where
   the transient ends; the measured span starts there, and no earlier than the W_h
   filter's warm-up;
3. **a stopping rule**: it measures on until the 95 % batch-means half-width of every
   metric of :data:`~hammerstudy.sim.revolutions.STOPPING_METRICS` is at most
   ``sim.mean_tolerance`` of its mean, or ``sim.max_measure_s`` of stationary motion
   have been measured, and says which;
4. **the largest Lyapunov exponent** of the Poincaré map: the measured trajectory and a
   perturbed one, renormalised every revolution, the perturbation well above the
   integration noise (:func:`perturbation_of`); ``chaotic`` where it is positive beyond
   its error.

If the sections settle onto a period while it measures (a chaotic transient that ends
in a periodic state, e.g. the sealed one), it stops and says so, and the caller shoots.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..kernel.hammer import Record
from ..metrics.stationarity import is_stationary, mser_truncation
from ..metrics.weighting import FILTER_WARM_UP_S, WeightingFilter
from .integrate import Integrator
from .lyapunov import LyapunovEstimate, classify, largest_lyapunov_exponent
from .revolutions import (
    STOPPING_METRICS,
    MeasureContext,
    handle_acceleration,
    revolution_values,
    split_revolutions,
    summarise,
)
from .settings import DETECTION_WINDOW, SimulationSettings
from .shooting import detect_period

__all__ = ["LongRun", "measure_long_run", "perturbation_of",
           "CHECK_REVOLUTIONS", "MIN_MEASURED_REVOLUTIONS"]

#: Stationarity, the stopping rule and a period are checked every this many revolutions.
CHECK_REVOLUTIONS = 16
#: MSER batch size [revolutions]: MSER-2, so that a stationary series is recognised
#: after 40 revolutions (MSER-5 would need 100).
MSER_BATCH = 2
#: Per-revolution values whose stationarity is tested.
STATIONARITY_KEYS = ("handle_hw_ms", "p_max", "cut_max", "blows")
#: Fewest revolutions a long-run mean is taken over (20 batches of 2).
MIN_MEASURED_REVOLUTIONS = 40
#: The Lyapunov estimate: intervals (revolutions) followed, of which the first are
#: dropped while the separation turns into the leading direction.
LYAPUNOV_INTERVALS = 40
LYAPUNOV_DISCARD = 8
#: The perturbation is this many times ``sim.rtol`` in the kernel's scaled norm (the
#: map's noise is about 10 rtol: docs/model.md, noise floor), within these bounds: at
#: least 1e-3, since the located switches (contacts, the bushing seat) add noise of
#: their own that does not shrink with rtol (a 1-revolution map differs from a longer
#: integration by ~6e-5 at rtol 1e-8).
PERTURBATION_PER_RTOL = 300.0
PERTURBATION_BOUNDS = (1e-3, 1e-2)
#: An exponent counts as non-zero beyond its half-width plus this, per revolution.
LYAPUNOV_TOLERANCE_PER_REV = 0.01
#: Sections whose repeat distance is within this many orbit tolerances have a period.
PERIOD_FOUND_FACTOR = 3.0


@dataclass
class LongRun:
    """A measured non-periodic motion: its metrics (with ``_ci95`` half-widths), its last
    :data:`CHECK_REVOLUTIONS` revolutions as one record (the run's series), and how it
    was measured."""

    metrics: dict[str, float]
    record: Record
    state: np.ndarray
    measured_revs: int
    dropped_revs: int
    stationary: bool
    stopped_by: str
    lyapunov: LyapunovEstimate | None
    motion: str
    #: set where the sections settled onto a period: (k, the sections)
    period_found: tuple[int, np.ndarray] | None = None

    @property
    def note(self) -> str:
        lyapunov = "" if self.lyapunov is None else (
            f"; largest Lyapunov exponent {self.lyapunov.exponent_1_s:.3g} "
            f"± {self.lyapunov.half_width_1_s:.2g} /s ({self.motion})")
        where = ("stationary after " if self.stationary else "not stationary within "
                 "sim.max_settle_s; from ") + f"{self.dropped_revs} revolutions"
        return (f"long-run means over {self.measured_revs} revolutions ({where}), "
                f"stopped by {self.stopped_by}{lyapunov}")


def perturbation_of(settings: SimulationSettings) -> float:
    """The Lyapunov perturbation in the kernel's scaled norm (:data:`PERTURBATION_PER_RTOL`
    times ``sim.rtol``, within :data:`PERTURBATION_BOUNDS`)."""
    low, high = PERTURBATION_BOUNDS
    return float(min(max(PERTURBATION_PER_RTOL * settings.rtol, low), high))


def _truncation(revolutions: list[dict[str, float]], warm_up: int) -> tuple[int, bool]:
    """Where the stationary part of the per-revolution series begins, and whether it
    has been reached (every tested series stationary after its MSER truncation)."""
    drop, stationary = warm_up, True
    if len(revolutions) <= warm_up:  # the W_h filter has not settled yet: nothing to judge
        return warm_up, False
    for key in STATIONARITY_KEYS:
        series = np.array([r[key] for r in revolutions[warm_up:]])
        if np.ptp(series) == 0.0:  # a constant (one blow every revolution): no transient
            continue
        drop = max(drop, warm_up + mser_truncation(series, MSER_BATCH))
        stationary = stationary and is_stationary(series, MSER_BATCH)
    return drop, stationary


def _precise_enough(metrics: dict[str, float], tolerance: float) -> bool:
    for metric in STOPPING_METRICS:
        mean, half = metrics.get(metric, 0.0), metrics.get(f"{metric}_ci95", 0.0)
        if mean != 0.0 and not half <= tolerance * abs(mean):
            return False
    return True


def measure_long_run(integrator: Integrator, state: np.ndarray,
                     settings: SimulationSettings, context: MeasureContext, *,
                     settle_revs: int, look_for_period: bool = True) -> LongRun:
    """Measure the motion from the section ``state`` (module docstring).

    ``settle_revs``: revolutions left of ``sim.max_settle_s`` for the transient to end
    in; the stationary part may then take up to ``sim.max_measure_s``."""
    T = integrator.revolution_s
    per_rev = integrator.per_rev
    weighting = WeightingFilter(context.sample_rate_hz)
    warm_up = int(math.ceil(FILTER_WARM_UP_S / T - 1e-9))
    measure_revs = max(int(math.ceil(settings.max_measure_s / T - 1e-9)), 1)
    revolutions: list[dict[str, float]] = []
    sections = [np.array(state, dtype=float)]
    previous_onset = -math.inf
    while True:
        # one integration per check: a restart every revolution would add its own noise
        tail = integrator.sampled(sections[-1], CHECK_REVOLUTIONS, "measurement")
        weighted = weighting.apply(
            handle_acceleration(tail, context.hand)[: CHECK_REVOLUTIONS * per_rev])
        for i, piece in enumerate(split_revolutions(tail, CHECK_REVOLUTIONS, per_rev)):
            revolution = revolution_values(piece, weighted[i * per_rev:(i + 1) * per_rev],
                                           context, previous_onset)
            previous_onset = revolution.last_onset_s
            revolutions.append(revolution.values)
            sections.append(np.ascontiguousarray(piece.states[:, per_rev]))
        n = len(revolutions)
        if look_for_period:
            found = _period(integrator, np.array(sections), settings)
            if found is not None:
                return _result(revolutions, sections, tail, context, settings, integrator,
                               warm_up, n, False, "a period", period_found=found)
        drop, stationary = _truncation(revolutions, warm_up)
        kept = n - drop
        out_of_time = n >= settle_revs + measure_revs or (stationary
                                                          and kept >= measure_revs)
        if stationary and kept >= MIN_MEASURED_REVOLUTIONS:
            metrics = summarise(revolutions[drop:], context, periodic=False)
            if _precise_enough(metrics, settings.mean_tolerance):
                return _result(revolutions, sections, tail, context, settings, integrator,
                               drop, n, True, "sim.mean_tolerance")
        if out_of_time:
            drop = min(drop, max(n - MIN_MEASURED_REVOLUTIONS, 0))
            return _result(revolutions, sections, tail, context, settings, integrator,
                           drop, n, stationary,
                           "sim.max_measure_s" if stationary else "sim.max_settle_s")


def _period(integrator: Integrator, sections: np.ndarray, settings: SimulationSettings):
    K = settings.max_period_revs
    if sections.shape[0] - 1 < DETECTION_WINDOW + K:
        return None
    weights = integrator.weights(sections[-1])
    k, distances = detect_period(sections, weights, K, DETECTION_WINDOW)
    if distances[k - 1] <= PERIOD_FOUND_FACTOR * settings.orbit_tolerance:
        return k, sections
    return None


def _result(revolutions, sections, tail, context, settings, integrator, drop, n,
            stationary, stopped_by, period_found=None) -> LongRun:
    metrics = summarise(revolutions[drop:], context, periodic=False)
    lyapunov, motion = None, "not estimated"
    if period_found is None:
        lyapunov = _lyapunov(integrator, sections[drop:], settings)
        if lyapunov is not None:
            motion = classify(lyapunov, tolerance_1_s=LYAPUNOV_TOLERANCE_PER_REV
                              / integrator.revolution_s)
    metrics["lyapunov_exponent_1_s"] = math.nan if lyapunov is None else \
        lyapunov.exponent_1_s
    metrics["lyapunov_exponent_1_s_ci95"] = math.nan if lyapunov is None else \
        lyapunov.half_width_1_s
    return LongRun(metrics, tail, sections[drop],
                   n - drop, drop, stationary, stopped_by, lyapunov, motion, period_found)


def _lyapunov(integrator: Integrator, reference: list[np.ndarray],
              settings: SimulationSettings) -> LyapunovEstimate | None:
    """The largest exponent of the Poincaré map from the start of the measured span:
    both trajectories integrated the same way, one revolution at a time (the measured
    sections come from longer integrations, whose different step sequence differs from
    a one-revolution map by far more than its tolerance: a periodic orbit would look
    chaotic)."""
    intervals = min(LYAPUNOV_INTERVALS, len(reference) - 1)
    if intervals <= LYAPUNOV_DISCARD + 20:
        return None

    def advance(x: np.ndarray, k: int) -> np.ndarray:  # noqa: ARG001 - autonomous map
        return integrator.advance(x, 1, "lyapunov")

    return largest_lyapunov_exponent(
        advance, reference[0], interval_s=integrator.revolution_s, n_intervals=intervals,
        perturbation=perturbation_of(settings), scale=integrator.weights(reference[0]),
        discard=LYAPUNOV_DISCARD)
