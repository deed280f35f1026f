"""One run of the coupled hand-tool-workpiece model: parameters in, metrics out.

:func:`run` packs the model dataclasses into the kernel's flat arrays, integrates
(compiled once per process), discards the transient, and reduces a whole number of
crank revolutions of the settled cycle to the metrics of Wang (2014) Chapter 4 and
ISO 5349-1. It also classifies the run's regime (working / sealed / multi-impact /
no impact / not settled), since from rest some parameter points seal the upper
chamber around a trapped air mass (``docs/model.md``, "Regimes and history").
"""

from __future__ import annotations

import hashlib
import math
import os
import tempfile
import time
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np
from scipy import fft as scipy_fft
from scipy.fft import next_fast_len

from ..kernel.hammer import (
    N_TOOL_STATES,
    STATUS_MESSAGES,
    A,
    Counter,
    Peak,
    S,
    Status,
    StepControl,
    integrate_dopri5,
    integrate_rk4,
)
from ..kernel.pack import new_record, pack_model
from ..metrics import rms, weighted_rms
from ..metrics.exposure import exposure_metrics
from ..models.hammer import ToolParameters, WorkpieceParameters, static_equilibrium
from ..models.hand_arm import HandArmModel
from .case import Case
from .settings import SimulationSettings

__all__ = [
    "SimulationSettings",
    "InitialState",
    "SimulationResult",
    "SimulationError",
    "run",
    "simulate_case",
    "continuation_state",
    "set_cache_dir",
    "static_initial_state",
    "METRIC_NAMES",
    "REGIMES",
]

#: Regime labels, in the order they are tested.
REGIMES = ("sealed", "no_impact", "multi_impact", "not_settled", "working_modulated", "working")

METRIC_NAMES = (
    "p_uc_max_pa",
    "p_uc_min_pa",
    "blow_frequency_hz",
    "cycle_frequency_hz",
    "striker_bolt_impacts_per_rev",
    "bolt_body_impacts_per_rev",
    "bit_acc_peak_down_m_s2",
    "bit_acc_peak_up_m_s2",
    "bit_acc_rms_m_s2",
    "handle_acc_rms_m_s2",
    "handle_acc_hw_rms_m_s2",
    "handle_acc_peak_down_m_s2",
    "handle_acc_peak_up_m_s2",
    "cutting_force_peak_n",
    "striker_bolt_contacts_per_rev",
    "orifice_open_max",
    "cycle_repeat_error",
    "cycle_drift",
    "state_repeat_error",
)

SEGMENT_METRICS = {
    "fingers": "fingers_acc_rms_m_s2",
    "palm": "palm_acc_rms_m_s2",
    "forearm": "forearm_acc_rms_m_s2",
    "upper_arm": "upper_arm_acc_rms_m_s2",
}


#: First trial step of the adaptive integrator [s]; the step control adapts it within
#: a few steps.
INITIAL_STEP_S = 1e-6

#: ``error_kind`` of a run whose integration ended with a :class:`Status`.
FAILURE_KINDS = {
    Status.NONPHYSICAL: "diverged",
    Status.NOT_FINITE: "diverged",
    Status.STEP_LIMIT: "step-limit",
    Status.STEP_UNDERFLOW: "step-underflow",
    Status.WALL_TIME: "timeout",
}


class SimulationError(RuntimeError):
    """The integration stopped early; ``kind`` is the run's ``error_kind``
    (:data:`FAILURE_KINDS`: a non-physical state or NaN ``"diverged"``, the step limit
    ``"step-limit"``, an unresolvable step ``"step-underflow"``, the wall-time limit
    ``"timeout"``)."""

    def __init__(self, message: str, kind: str = "diverged") -> None:
        super().__init__(message)
        self.kind = kind


@dataclass(frozen=True)
class InitialState:
    """Where a run starts: the state vector, the crank angle at t = 0 and the body
    position at which the hand-arm model is at its static equilibrium."""

    state: np.ndarray
    crank_phase_rad: float
    handle_reference_m: float
    strategy: str


def static_initial_state(
    tool: ToolParameters, workpiece: WorkpieceParameters, hand: HandArmModel
) -> InitialState:
    """Static equilibrium with the piston at top dead centre, ``P_UC = P_a``."""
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
    return InitialState(y, 0.0, eq.body_m, "static")


def _error_scales(n_hand: int) -> tuple[np.ndarray, np.ndarray]:
    """Absolute scales and relative weights of the error norm, per state.

    Positions are absolute (~0.1 m) but matter to within contact compressions of
    ~10 µm, so they are controlled absolutely on a 1 mm scale; velocities on 1 m/s;
    pressure and density relative to their value.
    """
    ns = N_TOOL_STATES + 2 * n_hand
    scale = np.empty(ns)
    rel = np.zeros(ns)
    scale[S.Z_BODY : S.Z_BIT + 1] = 1e-3
    scale[S.V_BODY : S.V_BIT + 1] = 1.0
    scale[S.PRESSURE] = 1e4
    rel[S.PRESSURE] = 1.0
    scale[S.DENSITY] = 0.1
    rel[S.DENSITY] = 1.0
    scale[S.Z_PLASTIC] = 1e-4
    scale[N_TOOL_STATES : N_TOOL_STATES + n_hand] = 1e-3
    scale[N_TOOL_STATES + n_hand :] = 0.1
    return scale, rel


@dataclass
class SimulationResult:
    """Metrics, regime and the sampled record of one run.

    ``times_s`` is the sampling grid, ``states`` (samples × states), ``derivatives``
    (their time derivatives: accelerations at the velocity indices) and ``aux``
    (derived quantities, :class:`hammerstudy.kernel.hammer.A`).
    """

    metrics: dict[str, float]
    regime: str
    times_s: np.ndarray
    states: np.ndarray
    derivatives: np.ndarray
    aux: np.ndarray
    hand_coordinates: tuple[str, ...]
    stats: dict[str, float]
    initial_state: InitialState
    final_state: np.ndarray
    final_crank_phase_rad: float
    measure_start_s: float
    wall_time_s: float = 0.0
    info: dict = field(default_factory=dict)

    @cached_property
    def series(self):
        """All states, P_UC, C_AU, contact and spring forces and accelerations,
        as a pandas DataFrame indexed by time [s]."""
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
        frame = pd.DataFrame(data, index=pd.Index(self.times_s, name="time_s"))
        return frame


def _revolution_grid(tool: ToolParameters, settings: SimulationSettings):
    """Whole revolutions: total, measured, samples per revolution and sample step."""
    rev = tool.revolution_s
    n_total = max(int(math.floor(settings.duration_s / rev + 1e-9)), 2)
    n_measured = min(max(int(round(settings.measure_s / rev)), 1), n_total - 1)
    # a 5-smooth count keeps every FFT of the measured record fast
    per_rev = next_fast_len(max(int(math.ceil(settings.sample_rate_hz * rev)), 16), real=True)
    return n_total, n_measured, per_rev, rev / per_rev


def run(
    tool: ToolParameters,
    workpiece: WorkpieceParameters,
    hand: HandArmModel,
    settings: SimulationSettings,
    initial: InitialState | None = None,
    *,
    piston_running: bool = True,
) -> SimulationResult:
    """Simulate one design point and reduce it to metrics.

    Raises :class:`SimulationError` (with the reason) when the integration stops early.
    """
    wall0 = time.perf_counter()
    if initial is None:
        initial = static_initial_state(tool, workpiece, hand)
    n_hand = len(hand.coordinate_names)
    ns = N_TOOL_STATES + 2 * n_hand
    if initial.state.shape != (ns,):
        raise ValueError(
            f"initial state has {initial.state.shape[0]} entries; the model with hand "
            f"'{hand.name}' needs {ns}"
        )
    model = pack_model(
        tool,
        workpiece,
        hand,
        handle_reference_m=initial.handle_reference_m,
        crank_phase_rad=initial.crank_phase_rad,
        piston_running=piston_running,
    )
    n_total, n_measured, per_rev, dt = _revolution_grid(tool, settings)
    rev = tool.revolution_s
    t_end = n_total * rev
    t_measure = (n_total - n_measured) * rev
    t_out0 = 0.0 if settings.record == "full" else t_measure
    n_out = int(round((t_end - t_out0) / dt)) + 1
    record = new_record(ns, first_sample_s=t_out0, sample_step_s=dt, samples=n_out,
                        count_from_s=t_measure, max_onsets=64 * n_measured + 64)
    y0 = np.ascontiguousarray(initial.state, dtype=np.float64)
    deadline = time.perf_counter() + settings.max_wall_s if settings.max_wall_s > 0 else 0.0
    if settings.method == "dopri5":
        scale, rel = _error_scales(n_hand)
        control = StepControl(settings.rtol, scale, rel, INITIAL_STEP_S, settings.max_step_s,
                              settings.event_min_step_s, settings.max_steps, deadline)
        status = integrate_dopri5(y0, 0.0, model, control, record)
    else:
        steps_per_sample = max(int(math.ceil(dt / settings.rk4_step_s - 1e-9)), 1)
        status = integrate_rk4(y0, 0.0, model, steps_per_sample, deadline, record)
    stats = record.counters
    peaks = record.peaks
    onset_times = record.onset_times
    out_y, out_dy, out_aux = record.states, record.derivatives, record.aux
    if status != Status.OK:
        raise SimulationError(
            f"integration stopped at t = {stats[Counter.STOP_TIME_S]:.6f} s: "
            f"{STATUS_MESSAGES[Status(int(status))]}",
            FAILURE_KINDS.get(Status(int(status)), "diverged"),
        )
    times = t_out0 + dt * np.arange(n_out)
    first = int(round((t_measure - t_out0) / dt))
    # the measured window: n_measured revolutions, the closing sample left out so the
    # record is exactly periodic for the spectra
    window = slice(first, first + n_measured * per_rev)
    n_onsets = min(int(stats[Counter.STRIKER_BOLT_ONSETS]), onset_times.size)
    metrics, regime = _reduce(
        out_y.T,  # (samples, channels) views of the channel-major records
        out_dy.T,
        out_aux.T,
        window,
        per_rev,
        dt,
        stats,
        onset_times[:n_onsets],
        peaks,
        n_measured,
        rev,
        hand,
        settings,
    )
    stats_dict = {
        "accepted_steps": float(stats[Counter.ACCEPTED]),
        "rejected_steps": float(stats[Counter.REJECTED]),
        "rhs_calls": float(stats[Counter.RHS_CALLS]),
        "event_retries": float(stats[Counter.EVENT_RETRIES]),
        "switch_crossings": float(stats[Counter.SWITCH_CROSSINGS]),
    }
    return SimulationResult(
        metrics=metrics,
        regime=regime,
        times_s=times,
        states=out_y.T,
        derivatives=out_dy.T,
        aux=out_aux.T,
        hand_coordinates=tuple(hand.coordinate_names),
        stats=stats_dict,
        initial_state=initial,
        final_state=out_y[:, -1].copy(),
        final_crank_phase_rad=float(
            (tool.crank_speed_rad_s * t_end + initial.crank_phase_rad) % (2 * math.pi)
        ),
        measure_start_s=t_measure,
        wall_time_s=time.perf_counter() - wall0,
        info={
            "samples_per_revolution": per_rev,
            "measured_revolutions": n_measured,
            "sample_rate_hz": 1.0 / dt,
        },
    )


def _reduce(
    out_y, out_dy, out_aux, window, per_rev, dt, stats, onset_times, peaks, n_measured, rev, hand,
    settings,
):
    """Metrics over the measured revolutions and the regime label.

    A *blow* is a cluster of striker-bolt contacts: the striker rebounds off the bolt
    and touches it again within a millisecond (seen in every working cycle), which
    is one impact in the sense of the thesis (§4.3). Contacts closer than a tenth of
    a revolution to the previous one belong to the same blow; both counts are kept.

    Peaks come from ``peaks``, the extremes the integrator saw at every accepted step
    end and every sample in the window: the bit's upward peak sits in the microseconds
    before the bolt-bit release, which the sampling grid alone catches only by chance.
    """
    fs = 1.0 / dt
    y = out_y[window]
    dy = out_dy[window]
    aux = out_aux[window]
    bit_acc = dy[:, S.V_BIT]
    handle_acc = dy[:, S.V_BODY]
    pressure = y[:, S.PRESSURE]
    m: dict[str, float] = {}
    m["p_uc_max_pa"] = float(pressure.max())
    m["p_uc_min_pa"] = float(pressure.min())
    gaps = np.diff(onset_times)
    blows = int(onset_times.size > 0) + int(np.count_nonzero(gaps > 0.1 * rev))
    m["blow_frequency_hz"] = blows / (n_measured * rev)
    m["cycle_frequency_hz"] = _fundamental_hz(bit_acc, fs)
    m["striker_bolt_impacts_per_rev"] = blows / n_measured
    m["striker_bolt_contacts_per_rev"] = float(stats[Counter.STRIKER_BOLT_ONSETS]) / n_measured
    m["bolt_body_impacts_per_rev"] = float(stats[Counter.BOLT_BODY_ONSETS]) / n_measured
    m["bit_acc_peak_down_m_s2"] = max(0.0, float(peaks[Peak.BIT_ACC_MAX]))
    m["bit_acc_peak_up_m_s2"] = max(0.0, -float(peaks[Peak.BIT_ACC_MIN]))
    m["bit_acc_rms_m_s2"] = rms(bit_acc)
    m["handle_acc_rms_m_s2"] = rms(handle_acc)
    m["handle_acc_hw_rms_m_s2"] = weighted_rms(handle_acc, fs)
    m["handle_acc_peak_down_m_s2"] = max(0.0, float(peaks[Peak.BODY_ACC_MAX]))
    m["handle_acc_peak_up_m_s2"] = max(0.0, -float(peaks[Peak.BODY_ACC_MIN]))
    m["cutting_force_peak_n"] = float(peaks[Peak.CUTTING_MAX])
    m["orifice_open_max"] = float(aux[:, A.ORIFICE_OPEN].max())
    n = len(hand.coordinate_names)
    for segment, name in SEGMENT_METRICS.items():
        if segment in hand.segment_index:
            idx = N_TOOL_STATES + n + hand.segment_index[segment]
            m[name] = rms(dy[:, idx])
    m["cycle_repeat_error"], m["cycle_drift"] = _cycle_spread(y, dy, aux, per_rev, n_measured)
    m["state_repeat_error"] = _state_repeat_error(out_y, window, per_rev)

    if m["orifice_open_max"] <= 0.0:
        regime = "sealed"
    elif m["striker_bolt_impacts_per_rev"] < 0.5:
        regime = "no_impact"
    elif m["striker_bolt_impacts_per_rev"] > 1.5:
        regime = "multi_impact"
    elif m["cycle_drift"] > settings.settle_tolerance:
        regime = "not_settled"
    elif m["cycle_repeat_error"] > settings.settle_tolerance:
        regime = "working_modulated"
    else:
        regime = "working"
    return m, regime


def _fundamental_hz(signal: np.ndarray, fs: float) -> float:
    """Fundamental frequency of a periodic ``signal`` [Hz] from its autocorrelation:
    the blow rate for a cycle that repeats every revolution, a fraction of it for a
    modulated one (the rigid-hand cycle repeats every 4 blows: 7.6 Hz at 1830 bpm).

    The period is the first lag (beyond 2 ms) where the circular autocorrelation
    reaches 90 % of its largest value beyond 2 ms, refined by a parabola through the
    neighbouring lags. Independent of the impact counting, and immune to the strong
    higher harmonics of impact signals that fool a plain spectral-peak pick.
    """
    x = signal - signal.mean()
    spectrum = scipy_fft.rfft(x)
    acf = scipy_fft.irfft(np.abs(spectrum) ** 2, n=x.size)
    if acf[0] <= 0.0:
        return 0.0
    acf /= acf[0]
    lo = max(int(0.002 * fs), 1)
    hi = x.size // 2
    if hi <= lo + 2:
        return 0.0
    seg = acf[lo:hi]
    threshold = 0.9 * seg.max()
    k = lo + int(np.argmax(seg >= threshold))
    while k + 1 < hi and acf[k + 1] > acf[k]:
        k += 1
    a, b, c = acf[k - 1], acf[k], acf[k + 1]
    denom = a - 2.0 * b + c
    shift = 0.5 * (a - c) / denom if denom != 0.0 else 0.0
    return float(fs / (k + shift))


def _cycle_spread(y, dy, aux, per_rev, n_measured) -> tuple[float, float]:
    """Cycle-to-cycle spread and drift of the per-revolution P_UC maximum and
    minimum, cutting-force peak, and handle and bit r.m.s. over the measured window.

    *spread*: largest (max - min)/mean over the revolutions; 0 when the cycle repeats
    exactly. *drift*: largest change of the mean between the first and the second half
    of the window, relative to the mean; small for a steady cycle even when the low
    hand-arm modes modulate it (the nominal cycle repeats every 4 revolutions, with
    about 0.4 % on P_UC max), large while a transient is still dying out.
    """
    count = n_measured * per_rev
    if n_measured < 2:
        return 0.0, 0.0

    def per_rev_values(values, reducer):
        return reducer(values[:count].reshape(n_measured, per_rev), axis=1)

    def rms_rows(a, axis):
        return np.sqrt(np.mean(a * a, axis=axis))

    series = (
        per_rev_values(y[:, S.PRESSURE], np.max),
        per_rev_values(y[:, S.PRESSURE], np.min),
        per_rev_values(aux[:, A.F_CUTTING], np.max),
        per_rev_values(dy[:, S.V_BODY], rms_rows),
        per_rev_values(dy[:, S.V_BIT], rms_rows),
    )
    spread = drift = 0.0
    half = n_measured // 2
    for values in series:
        mean = float(np.mean(np.abs(values)))
        if mean > 0.0:
            spread = max(spread, float((values.max() - values.min()) / mean))
            if half >= 1:
                change = abs(values[-half:].mean() - values[:half].mean()) / mean
                drift = max(drift, float(change))
    return spread, drift


def _state_repeat_error(states: np.ndarray, window: slice, per_rev: int) -> float:
    """Largest change of a state over the last revolution relative to its range in the
    measured window (body position excluded: it drifts with the hand-arm's slow modes;
    striker, bolt and bit taken relative to the body). ``states`` is (samples, states)."""
    last = min(window.stop, states.shape[0] - 1)
    prev = last - per_rev
    span = states[window]
    rng = span.max(axis=0) - span.min(axis=0)
    change = np.abs(states[last] - states[prev])
    relative = span[:, 1:4] - span[:, [0]]
    rng[1:4] = relative.max(axis=0) - relative.min(axis=0)
    change[1:4] = np.abs(
        (states[last, 1:4] - states[last, 0]) - (states[prev, 1:4] - states[prev, 0])
    )
    change = change / np.where(rng > 0.0, rng, 1.0)
    change[0] = 0.0
    return float(change.max())




# ------------------------------------------------------------------ cases and starts
_CACHE_DIR: Path | None = None
_MEMORY: dict[str, InitialState] = {}


def set_cache_dir(path: str | os.PathLike | None) -> None:
    """Keep computed continuation starts in ``path`` too (``None``: in memory only)."""
    global _CACHE_DIR
    _CACHE_DIR = None if path is None else Path(path)


def _kernel_stamp() -> str:
    """A digest of the kernel's and the model's source: a cached settled state is only
    reused by the code that computed it."""
    from ..kernel import hammer as kernel
    from ..models import hammer as model

    text = Path(kernel.__file__).read_bytes() + Path(model.__file__).read_bytes()
    return hashlib.sha256(text).hexdigest()[:8]


def continuation_state(reference: Case) -> InitialState:
    """The settled cycle of ``reference`` (the nominal tool and workpiece with the
    case's hand, glove and solver): the final state of its static-start run. Computed
    once per reference, kept in memory and, after :func:`set_cache_dir`, on disk."""
    static = reference.with_values({"sim.initial_state": "static"})
    key = static.config_hash
    if key in _MEMORY:
        return _MEMORY[key]
    path = None if _CACHE_DIR is None else _CACHE_DIR / "continuation" / (
        f"{key}-{_kernel_stamp()}.npz")
    if path is not None and path.is_file():
        with np.load(path) as data:
            state = InitialState(data["state"].copy(), float(data["phase"]),
                                 float(data["reference"]), "continuation")
    else:
        result = run(static.tool, static.workpiece, static.hand, static.settings)
        state = InitialState(result.final_state.copy(), result.final_crank_phase_rad,
                             result.initial_state.handle_reference_m, "continuation")
        if path is not None:
            _save_state(path, state)
    _MEMORY[key] = state
    return state


def _save_state(path: Path, state: InitialState) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        # a unique temporary name: parallel workers may write the same entry at once
        handle, tmp = tempfile.mkstemp(dir=path.parent, suffix=".npz.tmp")
        with os.fdopen(handle, "wb") as stream:
            np.savez(stream, state=state.state, phase=state.crank_phase_rad,
                     reference=state.handle_reference_m)
        os.replace(tmp, path)
    except OSError:  # a read-only or full disk: the state stays in memory
        pass


def simulate_case(case: Case) -> SimulationResult:
    """Run a :class:`Case` from its initial-state strategy and add the exposure metrics
    (A(8) at ``case.exposure.daily_hours``, ISO 5349-1) to the run's own.

    ``result.info`` holds the case's model configuration (``config``), its run id
    (``config_hash``) and the initial-state strategy (``initial_state``).
    """
    initial = None
    if case.settings.initial_state == "continuation":
        if case.reference is None:
            raise ValueError("sim.initial_state=continuation needs a case with a reference "
                             "(the nominal tool and workpiece); build it with "
                             "hammerstudy.simulate or give Case.reference")
        initial = continuation_state(case.reference)
    result = run(case.tool, case.workpiece, case.hand, case.settings, initial)
    result.metrics.update(
        exposure_metrics(result.metrics["handle_acc_hw_rms_m_s2"], case.exposure))
    result.info["config"] = case.model_config()
    result.info["config_hash"] = case.config_hash
    result.info["initial_state"] = result.initial_state.strategy
    result.info["daily_hours"] = case.exposure.daily_hours
    return result
