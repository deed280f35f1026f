"""The sealed state of the leak-free chamber: the member of its family that a vanishing
seal leak selects (``docs/model.md#the-sealed-state-of-the-leak-free-chamber``).

While the orifices stay shut, a leak-free chamber keeps its air mass
``m = rho_UC A_UC x`` and the constant ``K = P_UC / rho_UC^gamma`` of its adiabat
(Eqs. 3.14-3.15 without a flow term). Its steady states form a two-parameter family,
one for every ``u = (ln m, ln K)``, and the member a run ends on is whatever its start
and the rounding left in the chamber. A seal leak of area ``a``, however small, drifts
the motion along the family, ``du/dt = a F(u)``, where ``F`` is the leak's effect at
unit area (:func:`hammerstudy.kernel.hammer.leak_drift_rates`) averaged over the fast
cycle of the member at ``u``, until ``F(u) = 0``. As ``a`` tends to zero that balance
selects one member, whatever the leak's size: it is the sealed state this module
reports for ``tool.leak_area_m2 = 0``.

:func:`select_sealed_member` follows the drift from the member a start reached:

1. **Probes.** The leak-free steady state on the level set ``u``: a short run from the
   previous member's state with its air set to ``u``; where the sections repeat with a
   period ``k``, the orbit is converged by Anderson acceleration of the k-revolution map
   (the air held at ``u``) and its drift is the mean over one period; otherwise the drift
   is the mean over the run's revolutions, with a 95 % half-width.
2. **Steps.** On a stable periodic branch, Newton on ``F`` (Jacobian by finite
   differences on the branch, Broyden updates), within a trust radius; elsewhere, or
   where the branch's Jacobian does not attract (an eigenvalue with a non-negative real
   part), a step along ``F``, as the leak itself would go, whose length adapts.
3. **The balance.** Close to the root on a periodic branch: Anderson acceleration of the
   combined map (the k-revolution map in the orbit's other directions, a Newton step on
   ``F`` in ``u``), until the orbit closes to ``sim.orbit_tolerance`` and the Newton step
   is below :data:`INVARIANT_TOLERANCE`. The member there is measured like any orbit.

A probe whose orifices open has left the sealed family: the drift has carried the
chamber to a state that exchanges air through its orifices, and the caller runs that
state to its steady state. Where no period is found near the balance, the member is a
motion without a period, measured as such at the ``u`` where its drift is zero within
its half-width.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..kernel.hammer import A, P, S, leak_drift_rates
from .integrate import Integrator, SimulationError
from .orbit import (
    ANDERSON_DEPTH,
    DETECTION_WINDOW,
    EXTRAPOLATION_FAILURES,
    NEUTRAL_MODES,
    SteadyState,
    guarded_anderson,
    stable_but_neutral,
)
from .settings import SimulationSettings
from .shooting import detect_period, dmd_estimate

__all__ = [
    "SealedSelection",
    "chamber_invariants",
    "with_chamber_invariants",
    "leak_drift",
    "needs_selection",
    "select_sealed_member",
    "INVARIANT_TOLERANCE",
]

#: Samples per revolution of a probe: the drift is a smooth integrand over the cycle,
#: and 128 samples resolve it to well below the orbit's own tolerance.
PROBE_SAMPLES_PER_REV = 128
#: Revolutions of a probe's run (the period detection needs 12 + sim.max_period_revs).
PROBE_REVOLUTIONS = 24
#: A probe's first revolutions, left out of a drift mean where no period is found.
PROBE_SETTLE_REVOLUTIONS = 8
#: Most probes one selection may spend.
MAX_PROBES = 16
#: The selected member's invariants (ln m, ln K) are converged to this: a_hw moves by
#: about 3 % per 1 % of trapped air on a sealed branch, so 1e-4 keeps it to 0.03 %.
INVARIANT_TOLERANCE = 1e-4
#: Finite-difference step of the drift's Jacobian [ln units].
JACOBIAN_STEP = 2e-3
#: Trust radius of a Newton step, and the distance within which a Newton step goes to
#: the member on the same branch without a new probe [ln units].
NEWTON_TRUST = 0.1
BALANCE_RADIUS = 0.02
#: A step along the drift: its first, smallest and largest length [ln units].
DRIFT_STEP = (0.02, 1e-3, 0.16)
#: Maps the Anderson solve of a member on a new level set may spend.
MEMBER_EVALUATIONS = 12
#: A step from within this of a member it was taken from before, to within this of the
#: same point, repeats the selection's path: the drift goes round in a loop [ln units]
#: (ten times INVARIANT_TOLERANCE).
CYCLE_DISTANCE = 1e-3


def _section_chamber_length_m(state: np.ndarray, p: np.ndarray) -> float:
    """The chamber length x at a Poincaré section (crank at top dead centre, where the
    piston sits ``l_rod - r`` above its reference, Eq. 3.1) [m]."""
    striker_rel_m = state[S.Z_STRIKER] - state[S.Z_BODY]
    return striker_rel_m - (p[P.L_ROD] - p[P.R]) - p[P.L_SP_MIN]


def chamber_invariants(state: np.ndarray, p: np.ndarray) -> np.ndarray:
    """``(ln m, ln K)`` of a section state: the trapped air mass ``m = rho A_UC x`` [kg]
    and the adiabat's constant ``K = P / rho^gamma`` [Pa m^(3 gamma)/kg^gamma]."""
    x = _section_chamber_length_m(state, p)
    density = state[S.DENSITY]
    return np.array([math.log(density * p[P.A_UC] * x),
                     math.log(state[S.PRESSURE]) - p[P.GAMMA] * math.log(density)])


def with_chamber_invariants(state: np.ndarray, invariants: np.ndarray,
                            p: np.ndarray) -> np.ndarray:
    """``state`` with the chamber's air set to the invariants ``(ln m, ln K)`` (the
    mechanical state kept)."""
    out = np.array(state, dtype=float)
    density = math.exp(invariants[0]) / (p[P.A_UC] * _section_chamber_length_m(state, p))
    out[S.DENSITY] = density
    out[S.PRESSURE] = math.exp(invariants[1]) * density ** p[P.GAMMA]
    return out


def leak_drift(states: np.ndarray, chamber_length_m: np.ndarray,
               p: np.ndarray) -> np.ndarray:
    """The leak drift rates ``(d ln m/dt, d ln K/dt)`` per unit leak area [1/(s m²)] at
    every sample (``states`` channel-major, as in a :class:`Record`), shape (2, n)."""
    pressure = np.ascontiguousarray(states[S.PRESSURE])
    density = np.ascontiguousarray(states[S.DENSITY])
    rates = np.empty((2, pressure.size))
    leak_drift_rates(pressure, density, np.ascontiguousarray(chamber_length_m), p, rates)
    return rates


def needs_selection(steady: SteadyState, integrator: Integrator) -> bool:
    """A leak-free chamber whose steady state is sealed: a neutral orbit, or a motion
    without a period whose every measured revolution kept the orifices shut."""
    if integrator.tool.leak_area_m2 != 0.0:
        return False
    if steady.orbit == "neutral":
        return True
    run = steady.long_run
    return run is not None and run.stationary and run.metrics.get("sealed_share") == 1.0


@dataclass
class _Probe:
    """One member of the family: its section state, invariants, drift (and 95 %
    half-width: 0 for a periodic member) and branch: the period (0: none found) and
    whether its orifices stayed shut."""

    state: np.ndarray
    invariants: np.ndarray
    drift: np.ndarray
    drift_ci95: np.ndarray
    period_revs: int
    sealed: bool
    multipliers: np.ndarray
    multiplier_error: float = math.nan

    @property
    def branch(self) -> tuple[int, bool]:
        return self.period_revs, self.sealed


@dataclass
class SealedSelection:
    """What the selection found: the member's invariants, the trapped air the start
    left and the selected one [mg], the drift there with its half-width, the probes and
    revolutions it spent, and whether the balance was reached."""

    start_air_mass_mg: float
    air_mass_mg: float
    log_entropy_constant: float
    drift_per_m2_s: tuple[float, float]
    drift_ci95_per_m2_s: tuple[float, float]
    probes: int
    balanced: bool
    left_family: bool
    period_revs: int
    #: no sealed member balances the leak: the drift left the family again after a
    #: refill through the orifices (set by the caller, which follows the refills)
    cycles: bool = False
    #: the member's Floquet multipliers (the branch's last probe that estimated them)
    multipliers: np.ndarray = field(default_factory=lambda: np.array([], dtype=complex))
    multiplier_error: float = math.nan
    #: the drift went round in a loop (a step it had taken from the same member before):
    #: the drift on each side of a boundary between branches points into the other, and
    #: no member of either balances the leak
    alternates: bool = False

    @property
    def note(self) -> str:
        if self.left_family:
            return ("the leak balance carried the sealed chamber's air (from "
                    f"{self.start_air_mass_mg:.2f} mg) until its orifices opened")
        how = ("its net leak flows of mass and entropy over the period vanish"
               if self.period_revs else
               "its long-run net leak flows of mass and entropy vanish within their "
               "95 % half-widths")
        if not self.balanced and self.alternates:
            return (f"the leak balance was not reached: the drift went from the "
                    f"{self.start_air_mass_mg:.2f} mg of air the start left to "
                    f"{self.air_mass_mg:.2f} mg and then round in a loop ({self.probes} "
                    f"probes): on each side of a boundary between branches it points into "
                    f"the other, and no member of either balances the leak")
        if not self.balanced:
            return (f"the leak balance was not reached within {self.probes} probes (the "
                    f"drift went from the {self.start_air_mass_mg:.2f} mg of air the start "
                    f"left to {self.air_mass_mg:.2f} mg)")
        return (f"the member of the leak-free chamber's sealed family that a vanishing "
                f"seal leak selects ({how}): {self.air_mass_mg:.3f} mg of trapped air, "
                f"the start left {self.start_air_mass_mg:.3f} mg; {self.probes} probes")


class _Selector:
    """The probes and steps of one selection (module docstring)."""

    def __init__(self, integrator: Integrator, settings: SimulationSettings) -> None:
        self.integrator = integrator
        self.p = integrator.model.parameters
        self.settings = settings
        self.tol = settings.orbit_tolerance
        self.probes = 0

    # ------------------------------------------------------------ maps
    def _run(self, state: np.ndarray, revolutions: int):
        """``revolutions`` from ``state``, sampled for the drift: the sections, the
        per-revolution drift (2, revolutions) and each revolution's largest orifice
        opening."""
        per_rev = PROBE_SAMPLES_PER_REV
        record = self.integrator.sampled(state, revolutions, "sealed", per_rev=per_rev)
        n = revolutions * per_rev
        rates = leak_drift(record.states[:, :n], record.aux[A.CHAMBER_LENGTH, :n], self.p)
        per_revolution = rates.reshape(2, revolutions, per_rev).mean(axis=2)
        sections = np.ascontiguousarray(record.states[:, ::per_rev].T)
        opened = record.aux[A.ORIFICE_OPEN, :n].reshape(revolutions, per_rev).max(axis=1)
        return sections, per_revolution, opened

    def _map(self, state: np.ndarray, k: int, invariants: np.ndarray | None):
        """The k-revolution map with the air held at ``invariants`` (None: as it
        goes), and the drift over those k revolutions."""
        sections, drift, _ = self._run(state, k)
        end = sections[-1]
        if invariants is not None:
            end = with_chamber_invariants(end, invariants, self.p)
        return end, drift.mean(axis=1)

    def _held_map(self, k: int, invariants: np.ndarray):
        """The k-revolution map with the air held at ``invariants`` for a fixed-point
        solve, and the drift of every state it was evaluated at (by the state's bytes):
        the drift over a period of the solution is then the one its last map measured,
        without integrating that period again (the same integration from the same
        state)."""
        drifts: dict[bytes, np.ndarray] = {}

        def G(x: np.ndarray) -> np.ndarray:
            end, drift = self._map(x, k, invariants)
            drifts[np.ascontiguousarray(x).tobytes()] = drift
            return end

        return G, drifts

    def _period_drift(self, x: np.ndarray, k: int, drifts: dict[bytes, np.ndarray]):
        known = drifts.get(np.ascontiguousarray(x).tobytes())
        return known if known is not None else self._map(x, k, None)[1]

    def member(self, invariants: np.ndarray, state: np.ndarray, k: int) -> _Probe | None:
        """The period-k member on the level set ``invariants`` near ``state`` (Anderson
        on the k-revolution map, the air held there), or None where it does not
        converge: a quick probe on a known branch, for the Jacobian."""
        start = with_chamber_invariants(state, invariants, self.p)
        weights = self.integrator.weights(start)
        G, drifts = self._held_map(k, invariants)
        fixed = guarded_anderson(G, start, weights, tol=self.tol,
                                 max_evaluations=MEMBER_EVALUATIONS, depth=ANDERSON_DEPTH)
        if fixed is None or not fixed.converged:
            return None
        drift = self._period_drift(fixed.x, k, drifts)
        return _Probe(fixed.x, chamber_invariants(fixed.x, self.p), drift, np.zeros(2), k,
                      True, np.array([], dtype=complex))

    def probe(self, invariants: np.ndarray, state: np.ndarray) -> _Probe:
        """The leak-free steady state on the level set ``invariants``, from ``state``
        with its air set there (module docstring, step 1)."""
        self.probes += 1
        K = self.settings.max_period_revs
        start = with_chamber_invariants(state, invariants, self.p)
        sections, drift, opened = self._run(start, PROBE_REVOLUTIONS)
        sealed = bool(np.all(opened[PROBE_SETTLE_REVOLUTIONS:] <= 0.0))
        last = sections[-1]
        weights = self.integrator.weights(last)
        k, distances = detect_period(sections, weights, K, DETECTION_WINDOW)
        d_k = float(distances[k - 1])
        if sealed and (d_k <= self.tol or d_k <= 0.7 * float(np.median(distances))):
            held = chamber_invariants(last, self.p)
            seed = [(sections[j], with_chamber_invariants(sections[j + k], held, self.p))
                    for j in range(max(sections.shape[0] - 1 - k * ANDERSON_DEPTH, 0),
                                   sections.shape[0] - k, k)]
            G, drifts = self._held_map(k, held)
            fixed = guarded_anderson(G, last, weights, tol=self.tol,
                                     max_evaluations=MEMBER_EVALUATIONS,
                                     depth=ANDERSON_DEPTH, seed=seed)
            if fixed is not None and fixed.converged:
                rows = list(range(sections.shape[0] - 1, -1, -k))[:ANDERSON_DEPTH + 2][::-1]
                estimate = dmd_estimate(sections[rows], weights,
                                        noise=max(fixed.residual, 1e-14))
                if stable_but_neutral(estimate.multipliers, NEUTRAL_MODES):
                    period_drift = self._period_drift(fixed.x, k, drifts)
                    return _Probe(fixed.x, chamber_invariants(fixed.x, self.p),
                                  period_drift, np.zeros(2), k, True, estimate.multipliers,
                                  estimate.error)
        kept = drift[:, PROBE_SETTLE_REVOLUTIONS:]
        batches = kept.reshape(2, 4, -1).mean(axis=2)  # 4 batches of 4 revolutions
        half_width = 3.182 * batches.std(axis=1, ddof=1) / 2.0  # Student t, 3 dof
        return _Probe(last, chamber_invariants(last, self.p), kept.mean(axis=1), half_width,
                      0, sealed, np.array([], dtype=complex))

    def jacobian(self, at: _Probe) -> np.ndarray | None:
        """``dF/du`` on ``at``'s periodic branch, by forward differences."""
        J = np.empty((2, 2))
        for j in range(2):
            moved = at.invariants.copy()
            moved[j] += JACOBIAN_STEP
            other = self.member(moved, at.state, at.period_revs)
            if other is None:
                return None
            du = other.invariants - at.invariants
            if abs(du[j]) < 0.5 * JACOBIAN_STEP:
                return None
            J[:, j] = (other.drift - at.drift) / du[j]
        return J


def select_sealed_member(integrator: Integrator, steady: SteadyState,
                         settings: SimulationSettings,
                         start_drift: np.ndarray) -> tuple[np.ndarray, SealedSelection]:
    """Follow the leak drift from the sealed member ``steady`` (whose drift is
    ``start_drift``) to the member it selects (module docstring).

    Returns the selected member's section state (a periodic orbit's, or the last section
    of a motion without a period, or where the orifices first opened) and what was
    found."""
    selector = _Selector(integrator, settings)
    p = selector.p
    state = steady.state
    current = _Probe(state, chamber_invariants(state, p), np.asarray(start_drift, float),
                     np.zeros(2), steady.period_revs if steady.orbit == "neutral" else 0,
                     True, steady.floquet_multipliers)
    start_mass_mg = math.exp(current.invariants[0]) * 1e6
    jacobian: np.ndarray | None = None
    visited: list[tuple[np.ndarray, tuple[int, bool], np.ndarray]] = []
    drift_step = DRIFT_STEP[0]
    balanced = alternates = False
    branch_multipliers = (current.multipliers, steady.multiplier_error)
    while selector.probes < MAX_PROBES:
        F = current.drift
        step, moved = None, None
        if current.period_revs:
            if jacobian is None:
                jacobian = selector.jacobian(current)
            newton = None
            if jacobian is not None and np.all(np.linalg.eigvals(jacobian).real < 0.0):
                newton = -np.linalg.solve(jacobian, F)
            # Newton only where it goes the leak's way: a step against the drift would
            # leave the path the leak takes through the branches for another
            if newton is not None and float(newton @ F) > 0.0:
                step = newton
                size = float(np.abs(step).max())
                if size <= INVARIANT_TOLERANCE:
                    balanced = True
                    break
                if size <= BALANCE_RADIUS:  # close: a member on the branch, no new run
                    moved = selector.member(current.invariants + step, current.state,
                                            current.period_revs)
                    if moved is not None:
                        selector.probes += 1
                step *= min(1.0, NEWTON_TRUST / size)
        elif np.all(np.abs(F) <= current.drift_ci95) and drift_step <= 2.0 * DRIFT_STEP[1]:
            balanced = True  # no period: the drift is zero within its noise
            break
        if step is None:  # along the drift, as the leak itself goes
            scale = float(np.abs(F).max())
            if scale == 0.0:
                balanced = True
                break
            step = F * (drift_step / scale)
        if moved is None:
            target = current.invariants + step
            if any(branch == current.branch and
                   np.abs(u - current.invariants).max() <= CYCLE_DISTANCE and
                   np.abs(t - target).max() <= CYCLE_DISTANCE for u, branch, t in visited):
                alternates = True  # this step was taken before from here: it repeats
                break
            visited.append((current.invariants, current.branch, target))
            try:
                moved = selector.probe(target, current.state)
            except SimulationError as error:
                if error.kind not in EXTRAPOLATION_FAILURES:
                    raise
                drift_step = max(0.5 * drift_step, DRIFT_STEP[1])
                jacobian = None
                continue
        if not moved.sealed:
            current = moved
            break
        same_branch = moved.branch == current.branch
        if same_branch and moved.period_revs and jacobian is not None:
            du = moved.invariants - current.invariants
            if float(du @ du) > 0.0:  # Broyden's update on the branch
                jacobian = jacobian + np.outer(moved.drift - F - jacobian @ du, du) / (du @ du)
        elif not same_branch:
            jacobian = None
        dominant = int(np.argmax(np.abs(F)))
        if not same_branch or np.sign(moved.drift[dominant]) != np.sign(F[dominant]):
            drift_step = max(0.5 * drift_step, DRIFT_STEP[1])
        else:
            drift_step = min(2.0 * drift_step, DRIFT_STEP[2])
        current = moved
        if moved.multipliers.size:
            branch_multipliers = (moved.multipliers, moved.multiplier_error)
    selection = SealedSelection(
        start_air_mass_mg=start_mass_mg,
        air_mass_mg=math.exp(current.invariants[0]) * 1e6,
        log_entropy_constant=float(current.invariants[1]),
        drift_per_m2_s=(float(current.drift[0]), float(current.drift[1])),
        drift_ci95_per_m2_s=(float(current.drift_ci95[0]), float(current.drift_ci95[1])),
        probes=selector.probes, balanced=balanced, left_family=not current.sealed,
        period_revs=current.period_revs, multipliers=branch_multipliers[0],
        multiplier_error=branch_multipliers[1], alternates=alternates)
    return current.state, selection


def drift_of_record(record, revolutions: int, per_rev: int, p: np.ndarray) -> np.ndarray:
    """The mean leak drift over a measured span of ``revolutions`` (a member's period)."""
    n = revolutions * per_rev
    return leak_drift(record.states[:, :n], record.aux[A.CHAMBER_LENGTH, :n], p).mean(axis=1)

