"""One run of the coupled hand-tool-workpiece model: a case in, its steady state and
metrics out.

:func:`simulate_case` runs every start of ``sim.starts`` to its steady state
(:func:`hammerstudy.sim.orbit.steady_state`: the periodic orbit by shooting, or a
measured window where none converges), reduces the first start's measured span to
the metrics of Wang (2014) Chapter 4, ISO 5349-1 and the blow energy
(:func:`hammerstudy.sim.measure.measure`), and counts the distinct attractors the
starts reached. ``sim.steady=window`` instead integrates ``sim.duration_s`` from the
first start and measures its last ``sim.measure_s`` (the fixed window of earlier
versions).
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import os
import tempfile
import time
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np

from ..kernel.hammer import N_TOOL_STATES, A, Counter, Record, S
from ..metrics.exposure import exposure_metrics
from ..models.hammer import ToolParameters, WorkpieceParameters, static_equilibrium
from ..models.hand_arm import HandArmModel
from .case import Case
from .evidence import LabelEvidence, orbit_evidence
from .integrate import Integrator, SimulationError
from .long_run import LYAPUNOV_TOLERANCE_PER_REV
from .measure import REGIMES, SEGMENT_METRICS, measure
from .orbit import (
    ORBITS,
    Search,
    SteadyState,
    measure_context,
    measure_orbit,
    same_attractor,
    steady_state,
)
from .revolutions import (
    AVERAGED_METRICS,
    PEAK_METRICS,
    SHARE_METRICS,
    regime_of_shares,
    summarise,
)
from .sealed import drift_of_record, needs_selection, select_sealed_member

#: Peak metrics: the mean of the per-revolution extremes for every kind of motion.
PEAKS = frozenset(m for m, _, _ in PEAK_METRICS)

__all__ = [
    "InitialState",
    "SimulationResult",
    "SimulationError",
    "simulate_case",
    "steady_state_of",
    "continuation_state",
    "set_cache_dir",
    "static_initial_state",
    "REGIMES",
    "ORBITS",
    "SEGMENT_METRICS",
    "OK_REGIMES",
]

#: The metrics each start's summary (``result.starts``) keeps beside its labels.
START_METRICS = ("handle_acc_hw_rms_m_s2", "handle_acc_rms_m_s2", "bit_acc_rms_m_s2",
                 "p_uc_max_pa", "p_uc_min_pa", "cutting_force_peak_n", "blow_energy_j")

#: Regimes in which the tool does its job: one blow per revolution.
OK_REGIMES = ("working",)


@dataclass(frozen=True)
class InitialState:
    """Where a run starts: the state at a Poincaré section (crank angle 0) and how it
    was made (``strategy``: a name of ``sim.starts``)."""

    state: np.ndarray
    strategy: str


def static_initial_state(
    tool: ToolParameters, workpiece: WorkpieceParameters, hand: HandArmModel
) -> tuple[InitialState, float]:
    """Static equilibrium with the piston at top dead centre and ``P_UC = P_a``
    (Eqs. 3.18, 3.24-3.29 at rest), and the body position there, where the hand-arm
    model is at its own equilibrium (the handle reference)."""
    eq = static_equilibrium(tool, workpiece, hand.push_n)
    n = len(hand.coordinate_names)
    y = np.zeros(N_TOOL_STATES + 2 * n)
    y[S.Z_BODY] = eq.body_m
    y[S.Z_STRIKER] = eq.body_m + eq.striker_rel_m
    y[S.Z_BOLT] = eq.body_m + eq.bolt_rel_m
    y[S.Z_BIT] = eq.body_m + eq.bit_rel_m
    y[S.PRESSURE] = tool.atmospheric_pressure_pa
    y[S.DENSITY] = tool.atmospheric_density_kg_m3
    y[S.Z_PLASTIC] = eq.plastic_zone_m
    return InitialState(y, "static"), eq.body_m


@dataclass
class SimulationResult:
    """The steady state, metrics and labels of one run, and its measured span.

    ``regime`` says what the tool does (:data:`REGIMES`), ``orbit`` what kind of
    steady state it is (:data:`ORBITS`); ``period_revs``, ``residual``,
    ``floquet_multipliers`` and ``stable`` describe the orbit. ``times_s`` is the
    sampling grid of the measured span (one period of a periodic orbit), ``states``
    (samples x states), ``derivatives`` (accelerations at the velocity indices) and
    ``aux`` (derived quantities, :class:`hammerstudy.kernel.hammer.A`). ``starts``
    summarises every start of ``sim.starts``; ``stats`` the revolutions and
    right-hand-side calls by stage (transient, shooting, measurement).
    """

    metrics: dict[str, float]
    regime: str
    orbit: str
    period_revs: int
    residual: float
    floquet_multipliers: np.ndarray
    stable: bool | None
    times_s: np.ndarray
    states: np.ndarray
    derivatives: np.ndarray
    aux: np.ndarray
    hand_coordinates: tuple[str, ...]
    stats: dict[str, float]
    initial_state: InitialState
    starts: list[dict] = field(default_factory=list)
    wall_time_s: float = 0.0
    info: dict = field(default_factory=dict)
    #: whether the orbit label lies within its deciding statistic's error of a
    #: threshold, and that statistic, its error and the threshold in one line
    #: (:func:`hammerstudy.sim.evidence.orbit_evidence`)
    orbit_borderline: bool = False
    orbit_evidence: str = ""

    @cached_property
    def series(self):
        """Every state, ``upper_chamber_pressure_pa``, ``orifice_open_fraction`` (C_AU),
        the contact and spring forces and the accelerations over the measured span, as
        a pandas DataFrame indexed by time [s]."""
        import pandas as pd

        names = [
            "body_pos_m",
            "striker_pos_m",
            "bolt_pos_m",
            "bit_pos_m",
            "body_vel_m_s",
            "striker_vel_m_s",
            "bolt_vel_m_s",
            "bit_vel_m_s",
            "upper_chamber_pressure_pa",
            "upper_chamber_density_kg_m3",
            "workpiece_plastic_deformation_m",
        ]
        n = len(self.hand_coordinates)
        names += [f"hand_{c}" for c in self.hand_coordinates]
        names += [f"hand_{c}_rate" for c in self.hand_coordinates]
        data = {name: self.states[:, i] for i, name in enumerate(names)}
        acc = {
            "body_acc_m_s2": S.V_BODY,
            "striker_acc_m_s2": S.V_STRIKER,
            "bolt_acc_m_s2": S.V_BOLT,
            "bit_acc_m_s2": S.V_BIT,
        }
        for name, i in acc.items():
            data[name] = self.derivatives[:, i]
        for j, c in enumerate(self.hand_coordinates):
            data[f"hand_{c}_acc"] = self.derivatives[:, N_TOOL_STATES + n + j]
        aux_names = {
            "piston_pos_rel_m": A.PISTON_POS,
            "piston_vel_rel_m_s": A.PISTON_VEL,
            "orifice_open_fraction": A.ORIFICE_OPEN,
            "striker_bolt_force_n": A.F_STRIKER_BOLT,
            "bolt_bit_force_n": A.F_BOLT_BIT,
            "bolt_body_force_n": A.F_BOLT_BODY,
            "spring_force_n": A.F_SPRING,
            "cutting_force_n": A.F_CUTTING,
            "hand_dynamic_force_n": A.F_HAND_DYNAMIC,
            "air_mass_flow_out_kg_s": A.MASS_FLOW_OUT,
            "chamber_length_m": A.CHAMBER_LENGTH,
            "bushing_pos_rel_m": A.BUSHING_POS,
            "crank_angle_rad": A.CRANK_ANGLE,
        }
        for name, i in aux_names.items():
            data[name] = self.aux[:, i]
        return pd.DataFrame(data, index=pd.Index(self.times_s, name="time_s"))


# ------------------------------------------------------------------ starts
_CACHE_DIR: Path | None = None
_MEMORY: dict[str, np.ndarray] = {}


def set_cache_dir(path: str | os.PathLike | None) -> None:
    """Keep computed continuation starts in ``path`` too (``None``: in memory only)."""
    global _CACHE_DIR
    _CACHE_DIR = None if path is None else Path(path)


def _kernel_stamp() -> str:
    """A digest of the kernel's, the model's and this layer's source: a cached settled
    state is only reused by the code that computed it."""
    from ..kernel import hammer as kernel
    from ..kernel import pack
    from ..models import hammer as model
    from ..models import hand_arm, handle
    from . import integrate, orbit, shooting

    modules = (kernel, pack, model, hand_arm, handle, integrate, orbit, shooting)
    text = b"".join(Path(m.__file__).read_bytes() for m in modules)
    return hashlib.sha256(text).hexdigest()[:8]


def continuation_state(reference: Case) -> np.ndarray:
    """The section state at which the settled cycle of ``reference`` (the nominal tool
    and workpiece with the case's hand, glove and solver) begins, from its static
    start. Computed once per reference, kept in memory and, after
    :func:`set_cache_dir`, on disk."""
    static = reference.with_values({"sim.starts": ("static",)})
    key = static.config_hash
    if key in _MEMORY:
        return _MEMORY[key]
    path = None if _CACHE_DIR is None else _CACHE_DIR / "continuation" / (
        f"{key}-{_kernel_stamp()}.npy")
    if path is not None and path.is_file():
        state = np.load(path)
    else:
        state = steady_state_of(static, "static")[0].state.copy()
        if path is not None:
            _save_state(path, state)
    _MEMORY[key] = state
    return state


def _save_state(path: Path, state: np.ndarray) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        # a unique temporary name: parallel workers may write the same entry at once
        handle, tmp = tempfile.mkstemp(dir=path.parent, suffix=".npy.tmp")
        with os.fdopen(handle, "wb") as stream:
            np.save(stream, state)
        os.replace(tmp, path)
    except OSError:  # a read-only or full disk: the state stays in memory
        pass


def _initial_state(case: Case, start: str, integrator: Integrator, static: InitialState):
    if start == "static":
        return static
    if start == "spin_up":
        state = integrator.spin_up(static.state, case.settings.spin_up_s, "transient")
        return InitialState(state, "spin_up")
    if case.reference is None:
        raise ValueError("sim.starts: a continuation start needs a case with a reference "
                         "(the nominal tool and workpiece); build it with "
                         "hammerstudy.simulate or give Case.reference")
    state = continuation_state(case.reference)
    if state.shape != static.state.shape:  # pragma: no cover - the reference keeps the hand
        raise ValueError("the continuation state does not fit this case's hand-arm model")
    return InitialState(state, "continuation")


def _integrator(case: Case, deadline: float = 0.0) -> tuple[Integrator, InitialState]:
    """The case's integrator (stopping at the ``time.perf_counter`` ``deadline``; 0:
    ``sim.max_wall_s`` from now) and its static start."""
    static, handle_reference = static_initial_state(case.tool, case.workpiece, case.hand)
    integrator = Integrator(case.tool, case.workpiece, case.hand, case.settings,
                            handle_reference_m=handle_reference, deadline=deadline)
    return integrator, static


def steady_state_of(case: Case, start: str,
                    deadline: float = 0.0) -> tuple[SteadyState, Integrator]:
    """The steady state of ``case`` from one start (a name of ``sim.starts``)."""
    integrator, static = _integrator(case, deadline)
    initial = _initial_state(case, start, integrator, static)
    steady = steady_state(integrator, initial.state, case.settings, start)
    if needs_selection(steady, integrator):
        steady = _selected_member(integrator, steady, case.settings, start)
    return steady, integrator


#: Rounds of selection a run may take: a drift that opens the orifices can end in
#: another sealed state, from which the drift goes on.
SELECTION_ROUNDS = 2


def _selected_member(integrator: Integrator, steady: SteadyState,
                     settings, start: str) -> SteadyState:
    """The sealed state of a leak-free chamber: the member of its family that a
    vanishing seal leak selects (:func:`hammerstudy.sim.sealed.select_sealed_member`),
    measured like any steady state.

    Where the drift opens the orifices, the chamber exchanges air through them and runs
    on to whatever it reaches; a sealed state there is followed in turn. Where no member
    balances the leak (the balance not reached, or the drift leaving the family again
    after a refill), the run keeps the member its start reached, marked so: any other
    choice would depend on the path the search took, not on the tool."""
    p = integrator.model.parameters
    own = steady
    # the shots before the selection met the family's other members, which the leak
    # drift leaves: they say nothing of another attractor
    search = Search(list(steady.attempts), [])
    for _ in range(SELECTION_ROUNDS):
        if steady.long_run is None:
            drift = drift_of_record(steady.record, steady.measured_revs, integrator.per_rev,
                                    p)
        else:  # the long run's last revolutions
            record = steady.long_run.record
            drift = drift_of_record(record, (record.states.shape[1] - 1) // integrator.per_rev,
                                    integrator.per_rev, p)
        state, selection = select_sealed_member(integrator, steady, settings, drift)
        search.notes.append(f"sealed: {selection.note}")
        if not (selection.balanced or selection.left_family):
            break
        if selection.period_revs and not selection.left_family:
            selected = measure_orbit(integrator, state, selection.period_revs,
                                     selection.multipliers, settings, start, search,
                                     multiplier_error=selection.multiplier_error)
        else:  # no period, or out of the sealed family: run it to what it is
            selected = steady_state(integrator, state, settings, start)
            selected.attempts = search.notes + selected.attempts
        selected.note = selection.note + ("; " + selected.note if selected.note and
                                          selected.orbit != "neutral" else "")
        selected.sealed_selection = selection
        if not (selection.left_family and needs_selection(selected, integrator)):
            return selected
        steady = selected
        selection = dataclasses.replace(selection, cycles=True)
    reason = ("no sealed member balances the leak: a vanishing leak would cycle the chamber "
              "between refills through its orifices" if selection.cycles else selection.note)
    own.note = f"{reason}; the run keeps the member its start reached"
    own.attempts = search.notes
    own.sealed_selection = dataclasses.replace(selection, balanced=False)
    return own


def _window(case: Case, deadline: float = 0.0) -> tuple[SteadyState, Integrator]:
    """``sim.steady=window``: ``sim.duration_s`` from the first start, the last
    ``sim.measure_s`` measured."""
    settings = case.settings
    integrator, static = _integrator(case, deadline)
    initial = _initial_state(case, settings.starts[0], integrator, static)
    T = integrator.revolution_s
    total = max(int(math.floor(settings.duration_s / T + 1e-9)), 2)
    measured = min(max(int(round(settings.measure_s / T)), 1), total - 1)
    first = 0 if settings.record == "full" else total - measured
    record = integrator.sampled(initial.state, total, "measurement",
                                count_from_revolution=total - measured,
                                first_sample_revolution=first)
    end = record.states[:, -1]
    per_rev = integrator.per_rev
    start = record.states[:, (total - measured - first) * per_rev]
    residual = integrator.norm(end - start, start) if measured else math.nan
    state = SteadyState(settings.starts[0], "not_converged", 0, residual,
                        np.array([], dtype=complex), None, initial.state, start[None, :],
                        record, measured, note="sim.steady=window: a fixed window")
    return state, integrator


def steady_metrics(case: Case, steady: SteadyState,
                   integrator: Integrator) -> tuple[dict, str]:
    """Every metric of a steady state and its regime, with the same meaning for every
    kind of motion (:mod:`hammerstudy.sim.revolutions`): over one period of an orbit,
    exact (every ``_ci95`` 0); over a motion without a stable period, the long-run
    means of its measurement with their half-widths; over a fixed window
    (``sim.steady=window``), the window's."""
    metrics, regime = measure(
        steady.record, revolutions=steady.measured_revs, per_rev=integrator.per_rev,
        revolution_s=integrator.revolution_s, hand=case.hand,
        striker_mass_kg=case.tool.mass_striker_kg,
        chamber_area_m2=case.tool.upper_chamber_area_m2,
        periodic=steady.long_run is None,
    )
    if steady.long_run is not None:
        metrics.update(steady.long_run.metrics)
        regime = regime_of_shares(metrics, periodic=False)
    elif steady.revolutions:  # one period of an orbit: exact
        summary = summarise(steady.revolutions, measure_context(integrator), periodic=True)
        metrics.update({k: v for k, v in summary.items() if k not in metrics or k in PEAKS})
    else:  # a fixed window: its own extremes; not a mean with a known error
        for metric, _, sign in PEAK_METRICS:
            metrics[f"{metric}_{'max' if sign > 0 else 'min'}"] = metrics[metric]
        for metric in AVERAGED_METRICS:
            metrics[f"{metric}_ci95"] = math.nan
        for share in SHARE_METRICS:
            metrics[share] = math.nan
    if steady.long_run is None:
        metrics["lyapunov_exponent_1_s"] = math.nan
        metrics["lyapunov_exponent_1_s_ci95"] = math.nan
    metrics["period_revs"] = float(steady.period_revs)
    metrics["orbit_residual"] = float(steady.residual)
    mu = steady.floquet_multipliers
    metrics["max_floquet_modulus"] = float(np.abs(mu).max()) if mu.size else math.nan
    metrics.update(exposure_metrics(metrics["handle_acc_hw_rms_m_s2"], case.exposure))
    ci = metrics.get("handle_acc_hw_rms_m_s2_ci95", 0.0)
    if metrics["handle_acc_hw_rms_m_s2"] > 0 and math.isfinite(ci):  # A(8) is linear in a_hw
        metrics["a8_m_s2_ci95"] = metrics["a8_m_s2"] * ci / metrics["handle_acc_hw_rms_m_s2"]
    else:
        metrics["a8_m_s2_ci95"] = ci
    return metrics, regime


def _span(record: Record):
    """Times and samples of a measured record, without its closing sample."""
    n = record.states.shape[1] - 1  # the closing sample is the next period's first
    times = record.first_sample_s + record.sample_step_s * np.arange(n)
    return times, record.states[:, :n].T, record.derivatives[:, :n].T, record.aux[:, :n].T


def simulate_case(case: Case) -> SimulationResult:
    """Run a :class:`Case` to its steady state from every start of ``sim.starts``, and
    reduce the first start's to metrics (with the exposure metrics at
    ``exposure.daily_hours``, ISO 5349-1) and labels.

    ``result.info`` holds the case's model configuration (``config``), its run id
    (``config_hash``) and the starts' notes. Raises :class:`SimulationError` when an
    integration stops early.
    """
    wall0 = time.perf_counter()
    settings = case.settings
    # one wall-time limit for the whole run, whatever the number of starts
    deadline = wall0 + settings.max_wall_s if settings.max_wall_s > 0 else 0.0
    if settings.steady == "window":
        outcomes = [_window(case, deadline)]
    else:
        outcomes = [steady_state_of(case, start, deadline) for start in settings.starts]
    summaries, distinct = [], []
    first_metrics: dict | None = None
    first_regime = ""
    evidence: list[LabelEvidence] = []
    for steady, integrator in outcomes:
        metrics, regime = steady_metrics(case, steady, integrator)
        if first_metrics is None:
            first_metrics, first_regime = metrics, regime
        evidence.append(orbit_evidence(
            steady, orbit_tolerance=settings.orbit_tolerance,
            weights=integrator.weights(steady.state),
            lyapunov_threshold_1_s=LYAPUNOV_TOLERANCE_PER_REV / integrator.revolution_s))
        weights = integrator.weights(steady.state)
        if not any(same_attractor(other, steady, weights, settings.orbit_tolerance, om,
                                  metrics) for other, om in distinct):
            distinct.append((steady, metrics))
        summaries.append({
            "start": steady.start, "regime": regime, "orbit": steady.orbit,
            "period_revs": steady.period_revs, "residual": steady.residual,
            **{m: metrics[m] for m in START_METRICS},
            "revolutions": dict(integrator.revolutions), "note": steady.note,
            "attempts": list(steady.attempts), "orbit_borderline": evidence[-1].borderline,
            "orbit_evidence": evidence[-1].text,
        })
    assert first_metrics is not None
    first_metrics["attractor_count"] = float(len(distinct))
    steady, integrator = outcomes[0]
    times, states, derivatives, aux = _span(steady.record)
    stats = {f"{stage}_revs": float(v) for stage, v in integrator.revolutions.items()}
    stats.update({f"{stage}_rhs_calls": v for stage, v in integrator.rhs_calls.items()})
    stats["simulated_s"] = sum(integrator.revolutions.values()) * integrator.revolution_s
    stats["simulated_s_all_starts"] = sum(
        sum(i.revolutions.values()) * i.revolution_s for _, i in outcomes)
    stats["accepted_steps"] = float(steady.record.counters[Counter.ACCEPTED])
    result = SimulationResult(
        metrics=first_metrics,
        regime=first_regime,
        orbit=steady.orbit,
        period_revs=steady.period_revs,
        residual=steady.residual,
        floquet_multipliers=steady.floquet_multipliers,
        stable=steady.stable,
        times_s=times,
        states=states,
        derivatives=derivatives,
        aux=aux,
        hand_coordinates=tuple(case.hand.coordinate_names),
        stats=stats,
        initial_state=InitialState(steady.state, steady.start),
        starts=summaries,
        wall_time_s=time.perf_counter() - wall0,
        orbit_borderline=evidence[0].borderline,
        orbit_evidence=evidence[0].text,
    )
    result.info.update(
        config=case.model_config(),
        config_hash=case.config_hash,
        initial_state=steady.start,
        daily_hours=case.exposure.daily_hours,
        note=steady.note,
        samples_per_revolution=integrator.per_rev,
        sample_rate_hz=integrator.per_rev / integrator.revolution_s,
        # a long run's own count (its record holds only its last revolutions)
        measured_revolutions=steady.measured_revs if steady.long_run is None
        else steady.long_run.measured_revs,
    )
    return result
