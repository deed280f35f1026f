"""The steady state a start reaches: a periodic orbit found by shooting, or a measured
window where no periodic orbit is.

:func:`steady_state` integrates a transient of ``sim.transient_s``, records the state at
every Poincaré section (crank angle 0 mod 2π), detects the period k <=
``sim.max_period_revs`` of the sequence, converges the fixed point of the k-revolution
map by Anderson acceleration seeded with the transient's own iterates, estimates the
orbit's Floquet multipliers from those iterates, and measures every metric over exactly
one period of the converged orbit (so the FFT of the weighted r.m.s. sees whole
periods). Where no stable periodic orbit converges within ``sim.max_settle_s``, the
metrics come from a measured window of ``sim.measure_s`` at the end, and the label
says so (``docs/model.md#regimes-and-steady-states``):

* ``periodic`` — converged to ``sim.orbit_tolerance`` and stable (every multiplier
  inside the unit circle);
* ``unstable`` — the shooting converged, but to an orbit with a multiplier >= 1, so the
  motion is not that orbit: the metrics are the measured window's;
* ``quasi_periodic`` — no period <= ``sim.max_period_revs``, and the motion's closest
  repeat has stopped improving: a stationary motion, on a torus or a chaotic
  attractor;
* ``not_converged`` — ``sim.max_settle_s`` ran out while the motion was still
  settling.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..kernel.hammer import Record
from .integrate import Integrator, SimulationError
from .settings import SimulationSettings
from .shooting import FixedPoint, anderson, detect_period, dmd_multipliers, scaled_norm

__all__ = ["SteadyState", "steady_state", "ORBITS", "same_attractor", "minimal_period"]

ORBITS = ("periodic", "unstable", "quasi_periodic", "not_converged")

#: Poincaré sections over which a period must repeat to be detected.
DETECTION_WINDOW = 12
#: The forward integration runs in stretches of this many revolutions from the start
#: (sim.transient_s is rounded up to a whole number of them), so the sequence of
#: sections is the same whatever sim.transient_s is: only when the detection starts
#: looking at it changes.
STRETCH_REVOLUTIONS = 8
#: Anderson acceleration: history depth and k-revolution maps per attempt.
ANDERSON_DEPTH = 5
ANDERSON_EVALUATIONS = 6
#: Shooting is tried on the detected period when its repeat distance is at most this
#: fraction of the median over all k <= max_period_revs (some structure), and tried
#: again on a period whose shooting failed once its distance has fallen to
#: RETRY_FRACTION of what it was then.
ATTEMPT_FRACTION = 0.7
RETRY_FRACTION = 0.5
#: Stretches without the closest repeat improving by RETRY_FRACTION after which the
#: motion counts as not periodic and is measured as a window.
STALLED_STRETCHES = 5
#: The measured period's own residual may exceed the shooting's by this factor (the
#: map's noise at the integration tolerance) and still count as converged.
RECHECK_SLACK = 3.0
#: Integration failures of a shooting iterate that end only that attempt.
EXTRAPOLATION_FAILURES = ("diverged", "step-underflow", "chattering")


@dataclass
class SteadyState:
    """Where a start ends up, and how it got there.

    ``state`` is the Poincaré section where the measured span begins; ``record`` the
    measured span (``measured_revs`` revolutions: one period, or the window);
    ``sections`` the orbit's ``period_revs`` sections (or the window's first);
    ``floquet_multipliers`` the dominant multipliers of the k-revolution map (largest
    modulus first; empty where none could be estimated).
    """

    start: str
    orbit: str
    period_revs: int
    residual: float
    floquet_multipliers: np.ndarray
    stable: bool | None
    state: np.ndarray
    sections: np.ndarray
    record: Record
    measured_revs: int
    note: str = ""
    attempts: list[str] = field(default_factory=list)


def _seed(sections: np.ndarray, k: int, depth: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """The last ``depth`` pairs ``(P_j, P_{j+k})`` of k-spaced sections ending at the
    last one (plain iterates of the k-revolution map)."""
    last = sections.shape[0] - 1
    pairs = []
    for i in range(depth, 0, -1):
        a, b = last - i * k, last - (i - 1) * k
        if a >= 0:
            pairs.append((sections[a], sections[b]))
    return pairs


def _iterates(sections: np.ndarray, k: int, count: int) -> np.ndarray:
    """The last ``count`` k-spaced sections, oldest first."""
    last = sections.shape[0] - 1
    rows = [last - i * k for i in range(count - 1, -1, -1) if last - i * k >= 0]
    return sections[rows]


def minimal_period(sections: np.ndarray, k: int, weights: np.ndarray, tol: float) -> int:
    """The smallest divisor d of k whose map already closes the orbit (``sections`` are
    the k + 1 sections of the measured period)."""
    for d in range(1, k):
        if k % d == 0 and scaled_norm(sections[d] - sections[0], weights) <= tol:
            return d
    return k


@dataclass
class _Stall:
    """Whether the motion's closest repeat has stopped improving, judged at every
    stretch boundary from the start, so the verdict and where it fell do not depend on
    when the detection began (``sim.transient_s``)."""

    best: float = math.inf
    stalled: int = 0
    judged: int = 0  # sections judged so far
    at: int | None = None  # the section where the motion was first judged stationary

    def update(self, sections: np.ndarray, weights_of, max_period: int) -> None:
        n = sections.shape[0] - 1
        first = DETECTION_WINDOW + max_period
        for end in range(max(self.judged, first), n + 1, STRETCH_REVOLUTIONS):
            head = sections[: end + 1]
            _, distances = detect_period(head, weights_of(head[-1]), max_period,
                                         DETECTION_WINDOW)
            closest = float(distances.min())
            if closest < RETRY_FRACTION * self.best:
                self.best, self.stalled = closest, 0
            else:
                self.stalled += 1
            if self.at is None and self.stalled >= STALLED_STRETCHES:
                self.at = end
            self.judged = end + STRETCH_REVOLUTIONS


def steady_state(integrator: Integrator, y0: np.ndarray, settings: SimulationSettings,
                 start: str) -> SteadyState:
    """Run ``start``'s state ``y0`` (at a Poincaré section) to its steady state."""
    T = integrator.revolution_s
    K = settings.max_period_revs
    tol = settings.orbit_tolerance
    stretch = STRETCH_REVOLUTIONS
    n_transient = stretch * max(int(math.ceil(settings.transient_s / T / stretch - 1e-9)), 1)
    budget = max(int(math.ceil(settings.max_settle_s / T - 1e-9)), n_transient)
    sections = y0[None, :]
    while sections.shape[0] - 1 < n_transient:
        more = integrator.sections(sections[-1], stretch, "transient")
        sections = np.vstack([sections, more[1:]])
    attempts: list[str] = []
    unstable: tuple[int, np.ndarray] | None = None
    failed_at: dict[int, float] = {}  # k -> repeat distance when its shooting last failed
    stall = _Stall()
    while True:
        stall.update(sections, integrator.weights, K)
        if sections.shape[0] - 1 >= DETECTION_WINDOW + K:
            weights = integrator.weights(sections[-1])
            k, distances = detect_period(sections, weights, K, DETECTION_WINDOW)
            d_k = float(distances[k - 1])
            structured = d_k <= tol or d_k <= ATTEMPT_FRACTION * float(np.median(distances))
            fresh = k not in failed_at or d_k <= RETRY_FRACTION * failed_at[k]
            # a stalled motion gets one last attempt before it counts as stationary
            if (structured and fresh) or stall.at is not None:
                found = _shoot(integrator, sections, k, settings, weights)
                attempts.append(found[0])
                if found[1] is not None:
                    state, multipliers, stable = found[1]
                    if stable:
                        return _measure_orbit(integrator, state, k, multipliers, settings,
                                              start, attempts)
                    unstable = (k, multipliers)
                failed_at[k] = d_k
        if stall.at is not None:  # stationary without a period: a torus or chaos
            return _measure_window(integrator, sections[stall.at], settings, start,
                                   attempts, unstable, stationary=True)
        used = sum(integrator.revolutions.get(s, 0) for s in ("transient", "shooting"))
        if used >= budget:
            break
        more = integrator.sections(sections[-1], stretch, "transient")
        sections = np.vstack([sections, more[1:]])
    return _measure_window(integrator, sections[-1], settings, start, attempts, unstable,
                           stationary=False)


def guarded_anderson(G, x0: np.ndarray, weights: np.ndarray, **kwargs) -> FixedPoint | None:
    """:func:`anderson` on ``G``, or None when an iterate's integration fails with one
    of :data:`EXTRAPOLATION_FAILURES`: an accelerated iterate is an extrapolation, not a
    state the tool reached, so such a failure ends this attempt, not the run."""
    try:
        return anderson(G, x0, weights, **kwargs)
    except SimulationError as error:
        if error.kind not in EXTRAPOLATION_FAILURES:
            raise
        return None


def _shoot(integrator: Integrator, sections: np.ndarray, k: int,
           settings: SimulationSettings, weights: np.ndarray):
    """Converge the k-revolution orbit from the transient's last sections; returns a
    note and ``(state, multipliers, stable)``, or None when it does not converge."""
    tol = settings.orbit_tolerance

    def G(x: np.ndarray) -> np.ndarray:
        return integrator.advance(x, k, "shooting")

    fixed = guarded_anderson(G, sections[-1], weights, tol=tol,
                             max_evaluations=ANDERSON_EVALUATIONS, depth=ANDERSON_DEPTH,
                             seed=_seed(sections, k, ANDERSON_DEPTH))
    if fixed is None:
        return (f"k={k}: an accelerated iterate left the physical states", None)
    if not fixed.converged:
        return (f"k={k}: not converged ({fixed.evaluations} maps, residual "
                f"{fixed.residual:.2g})", None)
    iterates = _iterates(sections, k, ANDERSON_DEPTH + 2)
    multipliers = dmd_multipliers(iterates, weights, noise=max(fixed.residual, 1e-14))
    stable = bool(multipliers.size == 0 or np.abs(multipliers).max() < 1.0)
    note = (f"k={k}: converged in {fixed.evaluations} maps to {fixed.residual:.2g}, "
            f"max |mu| {np.abs(multipliers).max() if multipliers.size else 0.0:.3f}")
    return note, (fixed.x, multipliers, stable)


def _measure_orbit(integrator: Integrator, state: np.ndarray, k: int,
                   multipliers: np.ndarray, settings: SimulationSettings, start: str,
                   attempts: list[str]) -> SteadyState:
    record = integrator.sampled(state, k, "measurement")
    per_rev = integrator.per_rev
    sections = np.ascontiguousarray(record.states[:, ::per_rev].T)  # k + 1 sections
    weights = integrator.weights(state)
    residual = scaled_norm(sections[-1] - sections[0], weights)
    tol = settings.orbit_tolerance
    period = minimal_period(sections, k, weights, RECHECK_SLACK * tol)
    if period < k:
        record = integrator.sampled(state, period, "measurement")
        sections = sections[: period + 1]
        residual = scaled_norm(sections[-1] - sections[0], weights)
    converged = residual <= RECHECK_SLACK * tol
    return SteadyState(
        start=start,
        orbit="periodic" if converged else "not_converged",
        period_revs=period if converged else 0,
        residual=residual,
        floquet_multipliers=multipliers,
        stable=True,
        state=state,
        sections=sections[:-1],
        record=record,
        measured_revs=period,
        note="" if converged else f"the measured period did not close ({residual:.2g})",
        attempts=attempts,
    )


def _measure_window(integrator: Integrator, state: np.ndarray, settings: SimulationSettings,
                    start: str, attempts: list[str],
                    unstable: tuple[int, np.ndarray] | None, *,
                    stationary: bool) -> SteadyState:
    """No stable periodic orbit: measure a window of ``sim.measure_s`` at the end.

    ``stationary``: the motion's closest repeat had stopped improving (a torus or a
    chaotic attractor, ``quasi_periodic``); otherwise ``sim.max_settle_s`` ran out while
    it was still changing (``not_converged``). A converged but unstable orbit makes
    the label ``unstable``.
    """
    revolutions = max(int(round(settings.measure_s / integrator.revolution_s)), 2)
    record = integrator.sampled(state, revolutions, "measurement")
    if unstable is not None:
        orbit, period, multipliers = "unstable", unstable[0], unstable[1]
        note = (f"the period-{period} orbit is unstable; metrics over a {revolutions}-"
                "revolution window of the motion")
    elif stationary:
        orbit, period, multipliers = "quasi_periodic", 0, np.array([], dtype=complex)
        note = (f"no period <= {settings.max_period_revs} revolutions; metrics over a "
                f"{revolutions}-revolution window")
    else:
        orbit, period, multipliers = "not_converged", 0, np.array([], dtype=complex)
        note = (f"still settling after sim.max_settle_s = {settings.max_settle_s:g} s; "
                f"metrics over a {revolutions}-revolution window")
    return SteadyState(
        start=start, orbit=orbit, period_revs=period, residual=math.nan,
        floquet_multipliers=multipliers, stable=False if unstable is not None else None,
        state=state, sections=state[None, :], record=record, measured_revs=revolutions,
        note=note, attempts=attempts,
    )


def same_attractor(a: SteadyState, b: SteadyState, weights: np.ndarray, tol: float,
                   metrics_a: dict, metrics_b: dict) -> bool:
    """Whether two steady states are the same attractor: periodic orbits of the same
    period through the same sections (within 10 x tol, any phase), or non-periodic
    motions whose weighted handle r.m.s. and P_UC maximum agree within 1 %."""
    if a.orbit == "periodic" and b.orbit == "periodic":
        if a.period_revs != b.period_revs:
            return False
        return any(scaled_norm(b.sections[0] - s, weights) <= 10.0 * tol for s in a.sections)
    if (a.orbit == "periodic") != (b.orbit == "periodic"):
        return False
    keys = ("handle_acc_hw_rms_m_s2", "p_uc_max_pa")
    return all(abs(metrics_a[k] - metrics_b[k]) <= 0.01 * abs(metrics_a[k]) for k in keys)
