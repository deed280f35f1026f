"""Per-revolution values of a measured motion, and the metrics they give.

A motion is measured one crank revolution at a time (a kernel :class:`Record` each):
:func:`revolution_values` reduces one revolution to the quantities its metrics are
means of — mean squares of the accelerations (the W_h-weighted handle's included), the
revolution's extremes, its blows and their energy, whether its orifices opened — and
:func:`summarise` turns a sequence of them into metrics.

The same definitions hold for every kind of row, so that a metric means the same
thing whatever the motion (``docs/model.md#measuring-a-motion``):

* an **averaged** metric (an r.m.s. value, a_hw, blows per revolution, blow energy,
  impact power, the chamber's air mass) is the mean over the revolutions;
* a **peak** (``*_peak_*``, ``p_uc_max_pa``, ``p_uc_min_pa``) is the mean of the
  per-revolution extremes; ``<peak>_max`` (``p_uc_min_pa_min``) is the most extreme
  single value;
* a **share** (``multi_impact_share``, ``sealed_share``, ``skipped_blow_share``) is
  the fraction of revolutions with two blows or more, with the orifices shut, without
  a blow.

Over a periodic orbit the revolutions are those of one period, so the means are exact
and every ``<metric>_ci95`` is 0. Over a non-periodic motion they are long-run means of
a stationary sequence, each with the 95 % half-width of its batch-means confidence
interval (:mod:`hammerstudy.metrics.stationarity`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from ..kernel.hammer import N_TOOL_STATES, A, Counter, Peak, Record, S
from ..metrics.stationarity import batch_means, ratio_batch_means, root_mean_square
from ..models.hand_arm import HandArmModel
from ..models.handle import HANDLE_SEGMENT
from .measure import BLOW_CLUSTER_REVOLUTIONS, SEGMENT_METRICS

__all__ = [
    "Revolution",
    "MeasureContext",
    "revolution_values",
    "revolution_table",
    "split_revolutions",
    "summarise",
    "regime_of_shares",
    "AVERAGED_METRICS",
    "PEAK_METRICS",
    "SHARE_METRICS",
    "STOPPING_METRICS",
]

#: r.m.s. metrics: (metric, per-revolution mean-square key).
RMS_METRICS = (
    ("handle_acc_hw_rms_m_s2", "handle_hw_ms"),
    ("handle_acc_rms_m_s2", "handle_ms"),
    ("bit_acc_rms_m_s2", "bit_ms"),
    *((metric, f"{segment}_ms") for segment, metric in SEGMENT_METRICS.items()),
)
#: Averaged metrics that are plain means of a per-revolution value.
MEAN_METRICS = (
    ("striker_bolt_impacts_per_rev", "blows"),
    ("striker_bolt_contacts_per_rev", "contacts"),
    ("bolt_body_impacts_per_rev", "bolt_body"),
    ("chamber_air_mass_mg", "air_mass_mg"),
)
#: Peaks: (metric, per-revolution key, sign): the mean of the per-revolution extremes,
#: and the most extreme one (largest for sign +1, smallest for -1).
PEAK_METRICS = (
    ("p_uc_max_pa", "p_max", 1),
    ("p_uc_min_pa", "p_min", -1),
    ("cutting_force_peak_n", "cut_max", 1),
    ("bit_acc_peak_down_m_s2", "bit_down", 1),
    ("bit_acc_peak_up_m_s2", "bit_up", 1),
    ("handle_acc_peak_down_m_s2", "handle_down", 1),
    ("handle_acc_peak_up_m_s2", "handle_up", 1),
)
SHARE_METRICS = ("multi_impact_share", "sealed_share", "skipped_blow_share")
#: Batches of a long-run mean's interval: the fewest Schmeiser (1982) advises, so that
#: each batch spans as many revolutions as it can (a chaotic motion's per-revolution
#: values stay correlated over a second or more; short batches would make the interval
#: too narrow: the tolerance ladder found chaotic means 1.4-3.4 times their interval
#: apart with sqrt(n) batches). Even so adjacent batches stay correlated, and every
#: long-run interval is widened for it (the lag-1 correction of
#: hammerstudy.metrics.stationarity.batch_means; benchmarks/bench_ci_coverage.py).
LONG_RUN_BATCHES = 10
#: Every metric given with a ``_ci95`` half-width.
AVERAGED_METRICS = (
    *(m for m, _ in RMS_METRICS), *(m for m, _ in MEAN_METRICS), "blow_energy_j",
    "impact_power_w", "blow_frequency_hz", *(m for m, _, _ in PEAK_METRICS),
)
#: The outputs whose relative half-width ``sim.mean_tolerance`` bounds (the others are
#: counts and extremes that follow them, or near zero in some regimes).
STOPPING_METRICS = ("handle_acc_hw_rms_m_s2", "handle_acc_rms_m_s2", "bit_acc_rms_m_s2",
                    "blow_energy_j", "impact_power_w", "p_uc_max_pa", "cutting_force_peak_n")


@dataclass(frozen=True)
class MeasureContext:
    """What the reduction of a revolution needs of the case."""

    revolution_s: float
    per_rev: int
    hand: HandArmModel
    striker_mass_kg: float
    chamber_area_m2: float

    @property
    def sample_rate_hz(self) -> float:
        return self.per_rev / self.revolution_s


@dataclass(frozen=True)
class Revolution:
    """One revolution's values (keys of :func:`revolution_values`) and the time of its
    last striker-bolt contact relative to the revolution's end [s] (≤ 0; -inf: none),
    which the next revolution's first contact is clustered with."""

    values: dict[str, float]
    last_onset_s: float


def _hand_acceleration(derivatives: np.ndarray, hand: HandArmModel, segment: str):
    n_hand = len(hand.coordinate_names)
    return derivatives[N_TOOL_STATES + n_hand + hand.segment_index[segment]]


def handle_acceleration(record: Record, hand: HandArmModel) -> np.ndarray:
    """The handle accelerometer's signal [m/s²] over the record's samples: the body's,
    or a flexible handle's own mass."""
    if HANDLE_SEGMENT in hand.segment_index:
        return _hand_acceleration(record.derivatives, hand, HANDLE_SEGMENT)
    return record.derivatives[S.V_BODY]


def revolution_values(record: Record, weighted_handle_m_s2: np.ndarray,
                      context: MeasureContext, previous_onset_s: float) -> Revolution:
    """The values of the one revolution ``record`` holds (its ``per_rev`` samples, the
    closing sample left out; its onsets and extremes counted over the revolution).

    ``weighted_handle_m_s2``: the W_h-weighted handle acceleration at those samples;
    ``previous_onset_s``: the previous revolution's :attr:`Revolution.last_onset_s`.
    Contacts closer than :data:`BLOW_CLUSTER_REVOLUTIONS` of a revolution form one
    blow (§4.3: the striker rebounds off the bolt and touches it again within a
    millisecond); a blow's energy is ½ M_S v² at its first contact [J].
    """
    n = context.per_rev
    hand = context.hand
    derivatives = record.derivatives[:, :n]
    handle = handle_acceleration(record, hand)[:n]
    bit = derivatives[S.V_BIT]
    pressure = record.states[S.PRESSURE, :n]
    peaks, counters = record.peaks[0], record.counters
    v: dict[str, float] = {
        "handle_hw_ms": float(np.mean(np.square(weighted_handle_m_s2[:n]))),
        "handle_ms": float(np.mean(np.square(handle))),
        "bit_ms": float(np.mean(np.square(bit))),
        "p_max": float(pressure.max()),
        "p_min": float(pressure.min()),
        "cut_max": float(peaks[Peak.CUTTING_MAX]),
        "bit_down": max(0.0, float(peaks[Peak.BIT_ACC_MAX])),
        "bit_up": max(0.0, -float(peaks[Peak.BIT_ACC_MIN])),
        "orifice_max": float(record.aux[A.ORIFICE_OPEN, :n].max()),
        "contacts": float(counters[Counter.STRIKER_BOLT_ONSETS]),
        "bolt_body": float(counters[Counter.BOLT_BODY_ONSETS]),
    }
    if HANDLE_SEGMENT in hand.segment_index:  # sampled: the kernel tracks the body only
        v["handle_down"], v["handle_up"] = max(0.0, float(handle.max())), \
            max(0.0, -float(handle.min()))
    else:
        v["handle_down"] = max(0.0, float(peaks[Peak.BODY_ACC_MAX]))
        v["handle_up"] = max(0.0, -float(peaks[Peak.BODY_ACC_MIN]))
    for segment in SEGMENT_METRICS:
        if segment in hand.segment_index:
            v[f"{segment}_ms"] = float(np.mean(np.square(
                _hand_acceleration(derivatives, hand, segment))))
    mass = record.states[S.DENSITY, :n] * context.chamber_area_m2 * \
        record.aux[A.CHAMBER_LENGTH, :n]
    v["air_mass_mg"] = float(mass.mean()) * 1e6
    count = min(int(counters[Counter.STRIKER_BOLT_ONSETS]), record.onset_times.size)
    times = record.onset_times[:count] - record.count_from_s
    gap = BLOW_CLUSTER_REVOLUTIONS * context.revolution_s
    previous = np.concatenate([[previous_onset_s], times[:-1]]) if count else times
    starts = times - previous > gap
    speeds = record.onset_velocities[:count][starts]
    v["blows"] = float(starts.sum())
    v["energy_j"] = float(np.sum(0.5 * context.striker_mass_kg * speeds**2))
    last = float(times[-1] - context.revolution_s) if count else \
        previous_onset_s - context.revolution_s
    return Revolution(v, last)


def revolution_table(record: Record, count: int, weighted_handle_m_s2: np.ndarray,
                     context: MeasureContext, previous_onset_s: float
                     ) -> tuple[dict[str, np.ndarray], float]:
    """The values of :func:`revolution_values` for each of the ``count`` revolutions of a
    record sampled from its counting start (one ``peaks`` row each), as columns (one
    array a key, a revolution an element), computed for all revolutions at once with
    the same arithmetic as :func:`split_revolutions` followed by
    :func:`revolution_values` revolution by revolution; and the last onset's time
    relative to the span's end (the next span's ``previous_onset_s``).

    ``weighted_handle_m_s2``: the W_h-weighted handle acceleration at the ``count x
    per_rev`` samples of the span."""
    n = context.per_rev
    hand = context.hand
    offset = int(round((record.count_from_s - record.first_sample_s) / record.sample_step_s))
    span = slice(offset, offset + count * n)

    def rows(channel: np.ndarray) -> np.ndarray:  # (count, per_rev), without closing samples
        return channel[span].reshape(count, n)

    def mean_square(channel: np.ndarray) -> np.ndarray:
        block = rows(channel)
        return np.mean(np.square(block), axis=1)

    derivatives = record.derivatives
    peaks = record.peaks[:count]
    pressure = rows(record.states[S.PRESSURE])
    v: dict[str, np.ndarray] = {
        "handle_hw_ms": np.mean(np.square(
            weighted_handle_m_s2[: count * n].reshape(count, n)), axis=1),
        "handle_ms": mean_square(handle_acceleration(record, hand)),
        "bit_ms": mean_square(derivatives[S.V_BIT]),
        "p_max": pressure.max(axis=1),
        "p_min": pressure.min(axis=1),
        "cut_max": peaks[:, Peak.CUTTING_MAX].copy(),
        "bit_down": np.maximum(0.0, peaks[:, Peak.BIT_ACC_MAX]),
        "bit_up": np.maximum(0.0, -peaks[:, Peak.BIT_ACC_MIN]),
        "orifice_max": rows(record.aux[A.ORIFICE_OPEN]).max(axis=1),
    }
    T = n * record.sample_step_s  # the revolution as split_revolutions cuts it
    n_onsets = min(int(record.counters[Counter.STRIKER_BOLT_ONSETS]), record.onset_times.size)
    times = record.onset_times[:n_onsets] - record.count_from_s
    which = np.minimum((times / T).astype(int), count - 1) if n_onsets else \
        np.zeros(0, dtype=int)
    v["contacts"] = np.bincount(which, minlength=count).astype(float)
    v["bolt_body"] = np.full(count, record.counters[Counter.BOLT_BODY_ONSETS] / count)
    if HANDLE_SEGMENT in hand.segment_index:  # sampled: the kernel tracks the body only
        handle = rows(handle_acceleration(record, hand))
        v["handle_down"] = np.maximum(0.0, handle.max(axis=1))
        v["handle_up"] = np.maximum(0.0, -handle.min(axis=1))
    else:
        v["handle_down"] = np.maximum(0.0, peaks[:, Peak.BODY_ACC_MAX])
        v["handle_up"] = np.maximum(0.0, -peaks[:, Peak.BODY_ACC_MIN])
    for segment in SEGMENT_METRICS:
        if segment in hand.segment_index:
            v[f"{segment}_ms"] = mean_square(_hand_acceleration(derivatives, hand, segment))
    mass = rows(record.states[S.DENSITY]) * context.chamber_area_m2 * \
        rows(record.aux[A.CHAMBER_LENGTH])
    v["air_mass_mg"] = mass.mean(axis=1) * 1e6
    # blows: the clustering of revolution_values, onset by onset, in each revolution's
    # own time (onset - i T) so that every difference is the one it computes
    gap = BLOW_CLUSTER_REVOLUTIONS * context.revolution_s
    blows = np.zeros(count)
    energy = np.zeros(count)
    local = times - which * T if n_onsets else times
    speeds = record.onset_velocities[:n_onsets]
    first = np.searchsorted(which, np.arange(count + 1)) if n_onsets else \
        np.zeros(count + 1, dtype=int)
    previous = previous_onset_s
    for i in range(count):
        lo, hi = int(first[i]), int(first[i + 1])
        if hi > lo:
            mine = local[lo:hi]
            before = np.concatenate([[previous], mine[:-1]])
            starts = mine - before > gap
            blows[i] = float(starts.sum())
            energy[i] = float(np.sum(0.5 * context.striker_mass_kg * speeds[lo:hi][starts]**2))
            previous = float(mine[-1] - context.revolution_s)
        else:
            previous = previous - context.revolution_s
    v["blows"] = blows
    v["energy_j"] = energy
    return v, previous


def split_revolutions(record: Record, count: int, per_rev: int) -> list[Record]:
    """The ``count`` revolutions of a record sampled from its counting start (one row of
    ``peaks`` per revolution), each as a one-revolution record of its own: samples
    (with the closing one), onsets, extremes; the per-revolution counters are the
    striker-bolt onsets of the revolution and the span's other counts shared evenly."""
    T = per_rev * record.sample_step_s
    offset = int(round((record.count_from_s - record.first_sample_s) / record.sample_step_s))
    n_onsets = min(int(record.counters[Counter.STRIKER_BOLT_ONSETS]), record.onset_times.size)
    times = record.onset_times[:n_onsets] - record.count_from_s
    which = np.minimum((times / T).astype(int), count - 1) if n_onsets else times
    out = []
    for i in range(count):
        lo = offset + i * per_rev
        window = slice(lo, lo + per_rev + 1)
        mine = which == i
        counters = record.counters / count
        counters[Counter.STRIKER_BOLT_ONSETS] = float(mine.sum())
        out.append(Record(record.first_sample_s + lo * record.sample_step_s,
                          record.sample_step_s, record.states[:, window],
                          record.derivatives[:, window], record.aux[:, window], 0.0,
                          times[mine] - i * T, record.onset_velocities[:n_onsets][mine],
                          record.peaks[i:i + 1], counters))
    return out


def _stack(revolutions: Sequence[Mapping[str, float]] | Mapping[str, np.ndarray]
           ) -> dict[str, np.ndarray]:
    if isinstance(revolutions, Mapping):  # already columns (revolution_table's)
        return {k: np.asarray(v, dtype=float) for k, v in revolutions.items()}
    keys = revolutions[0].keys()
    return {k: np.array([r[k] for r in revolutions], dtype=float) for k in keys}


def _exact(values: np.ndarray):
    from ..metrics.stationarity import MeanEstimate

    return MeanEstimate(float(np.mean(values)), 0.0, 1, values.size)


def summarise(revolutions: Sequence[Mapping[str, float]] | Mapping[str, np.ndarray],
              context: MeasureContext, *, periodic: bool) -> dict[str, float]:
    """The metrics of a sequence of revolutions (module docstring; a sequence of
    :func:`revolution_values` or the columns of :func:`revolution_table`): exact means
    with ``_ci95`` = 0 over the revolutions of one period (``periodic``), long-run means
    with batch-means half-widths otherwise."""
    values = _stack(revolutions)
    T = context.revolution_s

    def mean(x: np.ndarray):
        return _exact(x) if periodic else batch_means(x, n_batches=LONG_RUN_BATCHES,
                                                       lag1_correction=True)

    m: dict[str, float] = {}

    def put(metric: str, estimate) -> None:
        m[metric] = float(estimate.mean)
        m[f"{metric}_ci95"] = float(estimate.half_width)

    for metric, key in RMS_METRICS:
        if key in values:
            put(metric, _exact(np.array([math.sqrt(np.mean(values[key]))])) if periodic
                else root_mean_square(values[key], n_batches=LONG_RUN_BATCHES,
                                      lag1_correction=True))
    for metric, key in MEAN_METRICS:
        put(metric, mean(values[key]))
    blows = values["blows"]
    put("blow_frequency_hz", mean(blows / T))
    if blows.sum() > 0:
        put("blow_energy_j", _exact(np.array([values["energy_j"].sum() / blows.sum()]))
            if periodic else ratio_batch_means(values["energy_j"], blows,
                                               n_batches=LONG_RUN_BATCHES,
                                               lag1_correction=True))
    else:
        m["blow_energy_j"], m["blow_energy_j_ci95"] = 0.0, 0.0
    put("impact_power_w", mean(values["energy_j"] / T))
    for metric, key, sign in PEAK_METRICS:
        put(metric, mean(values[key]))
        extreme = values[key].max() if sign > 0 else values[key].min()
        m[f"{metric}_{'max' if sign > 0 else 'min'}"] = float(extreme)
    sealed = values["orifice_max"] <= 0.0
    m["orifice_open_max"] = float(values["orifice_max"].max())
    m["sealed_share"] = float(np.mean(sealed))
    m["multi_impact_share"] = float(np.mean(blows > 1))
    m["skipped_blow_share"] = float(np.mean((blows == 0) & ~sealed))
    m["cycle_repeat_error"], m["cycle_drift"] = _spread_and_drift(values)
    return m


def _spread_and_drift(values: Mapping[str, np.ndarray]) -> tuple[float, float]:
    """Revolution-to-revolution spread and drift of the per-revolution P_UC extremes,
    cutting-force peak and handle and bit r.m.s.: *spread* the largest (max - min) /
    mean, 0 over a period-1 cycle; *drift* the largest change of the mean between the
    first and the second half, relative to the mean."""
    series = (values["p_max"], values["p_min"], values["cut_max"],
              np.sqrt(values["handle_ms"]), np.sqrt(values["bit_ms"]))
    n = series[0].size
    if n < 2:
        return 0.0, 0.0
    half = n // 2
    spread = drift = 0.0
    for x in series:
        scale = float(np.mean(np.abs(x)))
        if scale > 0.0:
            spread = max(spread, float((x.max() - x.min()) / scale))
            drift = max(drift, float(abs(x[-half:].mean() - x[:half].mean()) / scale))
    return spread, drift


def regime_of_shares(metrics: Mapping[str, float], *, periodic: bool) -> str:
    """The regime of a measured motion (``docs/model.md``): over one period of an orbit
    every revolution counts (``sealed`` when the orifices never open, ``no_impact``
    without a blow, ``multi_impact`` where any revolution has two, ``skipped_blows``
    where any has none, else ``working``); over a non-periodic motion the dominant one:
    the class of the largest share (sealed, multi-impact, skipped, or one blow)."""
    sealed = metrics["sealed_share"]
    multi, skipped = metrics["multi_impact_share"], metrics["skipped_blow_share"]
    no_blow = metrics["striker_bolt_impacts_per_rev"] <= 0.0
    if periodic:
        if metrics["orifice_open_max"] <= 0.0:
            return "sealed"
        if no_blow:
            return "no_impact"
        if multi > 0.0:
            return "multi_impact"
        if skipped > 0.0:
            return "skipped_blows"
        return "working"
    if no_blow:
        return "sealed" if sealed >= 0.5 else "no_impact"
    shares = {"sealed": sealed, "multi_impact": multi, "skipped_blows": skipped,
              "working": max(0.0, 1.0 - sealed - multi - skipped)}
    return max(shares, key=lambda k: (shares[k], k == "working"))
