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
* ``neutral`` — periodic, but one of a family: a sealed orbit of a leak-free chamber
  (``tool.leak_area_m2 = 0``) keeps whatever air mass the start trapped, a multiplier
  at +1; the start sets the member;
* ``unstable`` — the shooting converged, but to an orbit with a multiplier >= 1, so the
  motion is not that orbit: the metrics are the motion's long-run means;
* ``chaotic`` — no stable period, a stationary motion whose largest Lyapunov exponent
  is positive beyond its error;
* ``quasi_periodic`` — no stable period, a stationary motion whose exponent is not
  positive: a torus;
* ``aperiodic`` — no stable period, a stationary motion whose exponent was not
  estimated (``sim.lyapunov=false``): chaos or a torus, not told apart;
* ``not_converged`` — ``sim.max_settle_s`` ran out while the motion was still
  settling (not stationary).

A motion without a stable period is measured by :func:`hammerstudy.sim.long_run.
measure_long_run`: long-run means with confidence intervals, after a stationarity test.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..kernel.hammer import Record
from .integrate import Integrator, SimulationError
from .long_run import LongRun, measure_long_run
from .revolutions import (
    MeasureContext,
    handle_acceleration,
    revolution_table,
)
from .settings import DETECTION_WINDOW, SimulationSettings
from .shooting import (
    FixedPoint,
    anderson,
    detect_period,
    dmd_estimate,
    newton_picard_known_subspace,
    scaled_norm,
)

__all__ = ["SteadyState", "steady_state", "ORBITS", "same_attractor", "minimal_period",
           "measure_orbit"]

ORBITS = ("periodic", "neutral", "unstable", "chaotic", "quasi_periodic", "aperiodic",
          "not_converged")
#: The labels of a converged, stable (or neutral) periodic orbit.
PERIODIC = ("periodic", "neutral")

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
#: A leak-free chamber's sealed orbit has a multiplier at +1 (the trapped air mass);
#: estimated from the iterates it lies within this of +1.
NEUTRAL_SLACK = 0.05
#: Maps the Newton–Picard refinement of a sealed orbit may spend (2 for its Jacobian).
SEALED_REFINE_EVALUATIONS = 6
NEUTRAL_MODES = 2
#: Integration failures of a shooting iterate that end only that attempt.
EXTRAPOLATION_FAILURES = ("diverged", "step-underflow", "chattering")


@dataclass(frozen=True)
class Shot:
    """One attempt at the k-revolution orbit: whether the shooting converged, its
    residual, and the largest multiplier modulus (NaN where it did not converge)."""

    period_revs: int
    converged: bool
    residual: float
    max_modulus: float = math.nan


@dataclass
class Search:
    """What a start's search tried: a line per attempt (``notes``) and each shot."""

    notes: list[str] = field(default_factory=list)
    shots: list[Shot] = field(default_factory=list)


@dataclass
class SteadyState:
    """Where a start ends up, and how it got there.

    ``state`` is the Poincaré section where the measured span begins; ``record`` the
    measured span (``measured_revs`` revolutions: one period, or the window);
    ``sections`` the orbit's ``period_revs`` sections (or the window's first);
    ``floquet_multipliers`` the dominant multipliers of the k-revolution map (largest
    modulus first; empty where none could be estimated); ``revolutions`` the
    per-revolution values of the measured period, a column a value
    (:func:`hammerstudy.sim.revolutions.revolution_table`), or ``long_run`` the
    measurement of a motion without a stable period.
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
    shots: list[Shot] = field(default_factory=list)
    #: revolutions of a non-periodic transient before the orbit was reached
    nonperiodic_transient_revs: int = 0
    revolutions: dict[str, np.ndarray] = field(default_factory=dict)
    long_run: LongRun | None = None
    #: the size of the multipliers' error (:class:`hammerstudy.sim.shooting.DmdEstimate`)
    multiplier_error: float = math.nan
    #: a leak-free chamber's sealed state: how its member was selected
    #: (:class:`hammerstudy.sim.sealed.SealedSelection`)
    sealed_selection: object | None = None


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


def measure_context(integrator: Integrator) -> MeasureContext:
    """What the reduction of a revolution needs of the integrator's case."""
    return MeasureContext(integrator.revolution_s, integrator.per_rev, integrator.hand,
                          integrator.tool.mass_striker_kg,
                          integrator.tool.upper_chamber_area_m2)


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
    search = Search()
    unstable: tuple[int, np.ndarray, float, float] | None = None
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
                orbit = _try_orbit(integrator, sections, k, settings, weights, start,
                                   search)
                if isinstance(orbit, SteadyState):
                    return orbit
                if orbit is not None:
                    unstable = orbit
                failed_at[k] = d_k
        if stall.at is not None:  # stationary without a period: a torus or chaos
            return _measure_motion(integrator, sections[stall.at], settings, start,
                                   search, unstable, settle_revs=max(budget - _used(
                                       integrator), 0))
        if _used(integrator) >= budget:
            break
        more = integrator.sections(sections[-1], stretch, "transient")
        sections = np.vstack([sections, more[1:]])
    return _measure_motion(integrator, sections[-1], settings, start, search, unstable,
                           settle_revs=0)


def _used(integrator: Integrator) -> int:
    """Revolutions spent settling (the transient and the shooting)."""
    return sum(integrator.revolutions.get(s, 0) for s in ("transient", "shooting"))


def _try_orbit(integrator: Integrator, sections: np.ndarray, k: int,
               settings: SimulationSettings, weights: np.ndarray, start: str,
               search: Search):
    """Shoot for the k-revolution orbit: its measured :class:`SteadyState` where it is
    stable (or neutral), ``(k, multipliers, shooting residual, multipliers' error)``
    where it converged but is unstable, else None."""
    note, shot, found = _shoot(integrator, sections, k, settings, weights)
    search.notes.append(note)
    search.shots.append(shot)
    if found is None:
        return None
    state, multipliers, stable, residual, error = found
    if stable is False:
        return k, multipliers, residual, error
    measured = measure_orbit(integrator, state, k, multipliers, settings, start, search,
                             multiplier_error=error)
    if measured.orbit == "periodic" and integrator.tool.leak_area_m2 > 0.0 and \
            measured.revolutions and bool(np.all(measured.revolutions["orifice_max"] <= 0.0)):
        measured = _refine_sealed(integrator, measured, k, settings, start, search)
    if stable is None and measured.orbit != "neutral":  # near +1, but not a sealed family
        return k, multipliers, residual, error
    return measured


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
    note, the :class:`Shot` and ``(state, multipliers, stable, residual, multipliers'
    error)``, or None when it does not converge.
    ``stable`` is None where only multipliers at +1 lie outside the unit circle in a
    leak-free chamber (neutral, if the orbit is sealed)."""
    tol = settings.orbit_tolerance

    def G(x: np.ndarray) -> np.ndarray:
        return integrator.advance(x, k, "shooting")

    fixed = guarded_anderson(G, sections[-1], weights, tol=tol,
                             max_evaluations=ANDERSON_EVALUATIONS, depth=ANDERSON_DEPTH,
                             seed=_seed(sections, k, ANDERSON_DEPTH))
    if fixed is None:
        return (f"k={k}: an accelerated iterate left the physical states",
                Shot(k, False, math.inf), None)
    if not fixed.converged:
        return (f"k={k}: not converged ({fixed.evaluations} maps, residual "
                f"{fixed.residual:.2g})", Shot(k, False, fixed.residual), None)
    iterates = _iterates(sections, k, ANDERSON_DEPTH + 2)
    estimate = dmd_estimate(iterates, weights, noise=max(fixed.residual, 1e-14))
    multipliers = estimate.multipliers
    stable: bool | None = bool(multipliers.size == 0 or np.abs(multipliers).max() < 1.0)
    if not stable and integrator.tool.leak_area_m2 == 0.0 and \
            stable_but_neutral(multipliers, NEUTRAL_MODES):
        stable = None  # a leak-free sealed family, if the measured orbit is sealed
    note = (f"k={k}: converged in {fixed.evaluations} maps to {fixed.residual:.2g}, "
            f"max |mu| {np.abs(multipliers).max() if multipliers.size else 0.0:.3f}")
    modulus = float(np.abs(multipliers).max()) if multipliers.size else 0.0
    return note, Shot(k, True, fixed.residual, modulus), (fixed.x, multipliers, stable,
                                                          fixed.residual, estimate.error)


def _refine_sealed(integrator: Integrator, measured: SteadyState, k: int,
                   settings: SimulationSettings, start: str,
                   search: Search) -> SteadyState:
    """A sealed orbit of a leaking chamber: its trapped air mass and entropy relax only
    through the leak, a slow mode that a residual test stops short of (the shooting's
    point lies about r / (1 - mu) from the orbit). Newton–Picard on the known subspace of
    the chamber's density and pressure (:func:`newton_picard_known_subspace`) converges
    it to the tolerance, so the orbit does not depend on the start."""
    from ..kernel.hammer import S

    def G(x: np.ndarray) -> np.ndarray:
        return integrator.advance(x, k, "shooting")

    x0 = measured.state
    directions = np.zeros((2, x0.size))
    directions[0, S.DENSITY] = x0[S.DENSITY]
    directions[1, S.PRESSURE] = x0[S.PRESSURE]
    weights = integrator.weights(x0)
    # a tenth of the tolerance: the slow error is the residual over (1 - mu)
    fixed = newton_picard_known_subspace(G, x0, directions, weights,
                                         tol=0.1 * settings.orbit_tolerance,
                                         max_evaluations=SEALED_REFINE_EVALUATIONS)
    search.notes.append(f"k={k}: sealed, Newton-Picard on the trapped air: "
                        f"{fixed.evaluations} maps to {fixed.residual:.2g}")
    if fixed.residual >= measured.residual:
        return measured
    return measure_orbit(integrator, fixed.x, k, measured.floquet_multipliers, settings,
                         start, search, multiplier_error=measured.multiplier_error)


def stable_but_neutral(multipliers: np.ndarray, neutral: int) -> bool:
    """Every multiplier inside the unit circle, but for up to ``neutral`` of them within
    :data:`NEUTRAL_SLACK` of +1 (a sealed, leak-free chamber keeps its trapped air mass
    and its entropy: its orbits form a two-parameter family, two multipliers exactly
    1)."""
    moduli = np.abs(multipliers)
    if neutral:
        at_one = np.argsort(np.abs(multipliers - 1.0))[:neutral]
        at_one = [i for i in at_one if abs(multipliers[i] - 1.0) < NEUTRAL_SLACK]
        moduli = np.delete(moduli, at_one)
    return bool(moduli.size == 0 or moduli.max() < 1.0)


def measured_revolutions(integrator: Integrator, state: np.ndarray, k: int,
                         stage: str = "measurement"
                         ) -> tuple[Record, dict[str, np.ndarray]]:
    """``k`` revolutions from ``state`` in one integration: the span's record and each
    revolution's values, the W_h weighting taken over the span as one period of a
    periodic signal (exact for an orbit) and the first revolution's blows clustered
    with the last one's contacts (the orbit closes on itself)."""
    from ..metrics.weighting import apply_wh_fft

    per_rev = integrator.per_rev
    record = integrator.sampled(state, k, stage)
    context = measure_context(integrator)
    handle = handle_acceleration(record, integrator.hand)[: k * per_rev]
    weighted = apply_wh_fft(handle, context.sample_rate_hz)
    values, last = revolution_table(record, k, weighted, context, -math.inf)
    if math.isfinite(last):  # again, from the period's last blow
        values, _ = revolution_table(record, k, weighted, context, last)
    return record, values


def measure_orbit(integrator: Integrator, state: np.ndarray, k: int,
                  multipliers: np.ndarray, settings: SimulationSettings, start: str,
                  search: Search, *, multiplier_error: float = math.nan) -> SteadyState:
    """The orbit through the section ``state`` of period ``k`` (or a divisor of it that
    already closes), measured over one period: its labels and per-revolution values."""
    record, revolutions = measured_revolutions(integrator, state, k)
    per_rev = integrator.per_rev
    sections = np.ascontiguousarray(record.states[:, ::per_rev].T)  # k + 1 sections
    weights = integrator.weights(state)
    residual = scaled_norm(sections[-1] - sections[0], weights)
    tol = settings.orbit_tolerance
    period = minimal_period(sections, k, weights, RECHECK_SLACK * tol)
    if period < k:
        record, revolutions = measured_revolutions(integrator, state, period)
        sections = sections[: period + 1]
        residual = scaled_norm(sections[-1] - sections[0], weights)
    converged = residual <= RECHECK_SLACK * tol
    sealed = bool(revolutions) and bool(np.all(revolutions["orifice_max"] <= 0.0))
    neutral = converged and sealed and integrator.tool.leak_area_m2 == 0.0
    orbit = ("neutral" if neutral else "periodic") if converged else "not_converged"
    note = "" if converged else f"the measured period did not close ({residual:.2g})"
    if neutral:
        note = ("one of a family of sealed orbits: the leak-free chamber keeps the air "
                "mass the start trapped (tool.leak_area_m2 = 0)")
    return SteadyState(
        start=start,
        orbit=orbit,
        period_revs=period if converged else 0,
        residual=residual,
        floquet_multipliers=multipliers,
        stable=True,
        state=state,
        sections=sections[:-1],
        record=record,
        measured_revs=period,
        note=note,
        attempts=search.notes,
        shots=search.shots,
        revolutions=revolutions,
        multiplier_error=multiplier_error,
    )


def _measure_motion(integrator: Integrator, state: np.ndarray,
                    settings: SimulationSettings, start: str, search: Search,
                    unstable: tuple[int, np.ndarray, float, float] | None, *,
                    settle_revs: int) -> SteadyState:
    """No stable periodic orbit (yet): measure the motion's long-run means
    (:func:`hammerstudy.sim.long_run.measure_long_run`); where its sections settle onto
    a period meanwhile, shoot for that orbit once more."""
    context = measure_context(integrator)
    run = measure_long_run(integrator, state, settings, context, settle_revs=settle_revs)
    if run.period_found is not None:
        k, sections = run.period_found
        weights = integrator.weights(sections[-1])
        orbit = _try_orbit(integrator, sections, k, settings, weights, start, search)
        if isinstance(orbit, SteadyState):
            orbit.note = (orbit.note + "; " if orbit.note else "") + \
                f"reached after a non-periodic transient of {sections.shape[0] - 1} revolutions"
            orbit.nonperiodic_transient_revs = sections.shape[0] - 1
            return orbit
        if orbit is not None:
            unstable = orbit
        left = max(settle_revs - (sections.shape[0] - 1), 0)
        run = measure_long_run(integrator, sections[-1], settings, context,
                               settle_revs=left, look_for_period=False)
    residual, error = math.nan, math.nan
    if unstable is not None:
        orbit, (period, multipliers, residual, error) = "unstable", unstable
        note = (f"the period-{period} orbit (shooting residual {residual:.2g}) is unstable; "
                f"{run.note}")
    elif run.stationary and run.lyapunov is None:  # sim.lyapunov=false
        orbit, period, multipliers = "aperiodic", 0, np.array([], dtype=complex)
        note = (f"no stable period <= {settings.max_period_revs} revolutions, chaos or a "
                f"torus not told apart (no Lyapunov estimate); {run.note}")
    elif run.stationary and run.motion != "periodic":
        orbit, period, multipliers = ("chaotic" if run.motion == "chaotic" else
                                      "quasi_periodic"), 0, np.array([], dtype=complex)
        note = f"no stable period <= {settings.max_period_revs} revolutions; {run.note}"
    elif run.stationary:  # it contracts: an orbit the search did not close, not a torus
        orbit, period, multipliers = "not_converged", 0, np.array([], dtype=complex)
        note = (f"the motion contracts (Lyapunov exponent below 0) but no period <= "
                f"{settings.max_period_revs} revolutions closed; {run.note}")
    else:
        orbit, period, multipliers = "not_converged", 0, np.array([], dtype=complex)
        note = f"still settling after sim.max_settle_s = {settings.max_settle_s:g} s; " \
            f"{run.note}"
    return SteadyState(
        start=start, orbit=orbit, period_revs=period, residual=residual,
        floquet_multipliers=multipliers, stable=False if unstable is not None else None,
        state=run.state, sections=run.state[None, :], record=run.record,
        measured_revs=min(run.measured_revs, run.record.states.shape[1] // context.per_rev),
        note=note, attempts=search.notes, shots=search.shots, long_run=run,
        multiplier_error=error,
    )


def same_attractor(a: SteadyState, b: SteadyState, weights: np.ndarray, tol: float,
                   metrics_a: dict, metrics_b: dict) -> bool:
    """Whether two steady states are the same attractor: periodic orbits of the same
    period through the same sections (any phase) within 10 x tol / (1 - |mu|), |mu| the
    larger leading multiplier of the two (a residual r leaves a shooting iterate about
    r / (1 - |mu|) from the orbit: a slow mode, like the leak's trapped air mass, widens
    it); or non-periodic motions whose weighted handle r.m.s. and P_UC maximum agree
    within 1 % or within their confidence intervals."""
    if a.orbit in PERIODIC and b.orbit in PERIODIC:
        if a.period_revs != b.period_revs:
            return False
        moduli = [float(np.abs(s.floquet_multipliers).max()) if s.floquet_multipliers.size
                  else 0.0 for s in (a, b)]
        slow = min(max(moduli), 0.99)
        reach = 10.0 * tol / (1.0 - slow)
        return any(scaled_norm(b.sections[0] - s, weights) <= reach for s in a.sections)
    if (a.orbit in PERIODIC) != (b.orbit in PERIODIC):
        return False
    keys = ("handle_acc_hw_rms_m_s2", "p_uc_max_pa")
    return all(abs(metrics_a[k] - metrics_b[k]) <= max(
        0.01 * abs(metrics_a[k]),
        float(np.hypot(metrics_a.get(f"{k}_ci95", 0.0), metrics_b.get(f"{k}_ci95", 0.0))))
        for k in keys)
