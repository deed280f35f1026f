"""The metric catalogue: every metric a run reports, with its label, unit and meaning.

One place for what a metric is called in a table or on an axis ("handle a_hw
[m/s²]"); reports, the run browser and study-file checks read it from here.
"""

from __future__ import annotations

from dataclasses import dataclass

from .revolutions import AVERAGED_METRICS, PEAK_METRICS

__all__ = ["MetricInfo", "METRICS", "metric_info", "axis_label", "known_metrics"]


@dataclass(frozen=True)
class MetricInfo:
    """A metric's short label (for axes and tables), unit and one-line description."""

    name: str
    label: str
    unit: str
    description: str

    @property
    def axis_label(self) -> str:
        """``"handle a_hw [m/s²]"`` (no brackets for a dimensionless metric)."""
        return f"{self.label} [{self.unit}]" if self.unit else self.label


def _m(name: str, label: str, unit: str, description: str) -> MetricInfo:
    return MetricInfo(name, label, unit, description)


_ALL = [
    _m("p_uc_max_pa", "P_UC max", "Pa",
       "largest upper-chamber pressure of a revolution, mean over the revolutions "
       "(Table 4.6)"),
    _m("p_uc_min_pa", "P_UC min", "Pa",
       "smallest upper-chamber pressure of a revolution, mean over the revolutions "
       "(Table 4.6)"),
    _m("blow_frequency_hz", "blow frequency", "Hz",
       "striker-bolt blows per second (contacts within 0.1 revolution are one blow)"),
    _m("cycle_frequency_hz", "cycle frequency", "Hz",
       "fundamental of the bit acceleration, from its autocorrelation (NaN for a motion "
       "without a period that no shorter lag repeats)"),
    _m("striker_bolt_impacts_per_rev", "blows per revolution", "",
       "striker-bolt blows per crank revolution (1 in the working cycle)"),
    _m("striker_bolt_contacts_per_rev", "striker-bolt contacts per revolution", "",
       "every striker-bolt contact onset, rebounds included"),
    _m("bolt_body_impacts_per_rev", "bolt-body impacts per revolution", "",
       "bolt-body contact onsets per revolution (0 in the thesis, §4.3)"),
    _m("bit_acc_peak_down_m_s2", "bit peak, down", "m/s²",
       "largest downward tool-bit acceleration of a revolution, mean (Table 4.4)"),
    _m("bit_acc_peak_up_m_s2", "bit peak, up", "m/s²",
       "largest upward tool-bit acceleration of a revolution, mean (Table 4.4)"),
    _m("bit_acc_rms_m_s2", "bit r.m.s.", "m/s²", "r.m.s. tool-bit acceleration (Table 4.6)"),
    _m("handle_acc_rms_m_s2", "handle r.m.s.", "m/s²",
       "unweighted r.m.s. handle acceleration (Table 4.5)"),
    _m("handle_acc_hw_rms_m_s2", "handle a_hw", "m/s²",
       "ISO 5349-1 W_h-weighted r.m.s. handle acceleration (Table 4.5)"),
    _m("handle_acc_peak_down_m_s2", "handle peak, down", "m/s²",
       "largest downward handle acceleration of a revolution, mean (Table 4.3)"),
    _m("handle_acc_peak_up_m_s2", "handle peak, up", "m/s²",
       "largest upward handle acceleration of a revolution, mean (Table 4.3)"),
    _m("cutting_force_peak_n", "cutting force peak", "N",
       "largest tool-tip force on the workpiece in a revolution, mean (Table 4.12)"),
    _m("orifice_open_max", "orifice opening max", "",
       "largest open fraction C_AU of the upper orifices (0: sealed)"),
    _m("cycle_repeat_error", "revolution spread", "",
       "largest revolution-to-revolution spread of P_UC, cutting force and r.m.s. values "
       "over the measured span, relative (0 for a period-1 orbit)"),
    _m("cycle_drift", "cycle drift", "",
       "change of the per-revolution means between the halves of the window, relative"),
    _m("blow_energy_j", "blow energy", "J",
       "mean kinetic energy 1/2 M_S v^2 of the striker at the first contact of each blow"),
    _m("impact_power_w", "impact power", "W", "blow energy times the blow frequency"),
    _m("chamber_air_mass_mg", "upper-chamber air", "mg",
       "mean air mass in the upper chamber (constant on a sealed orbit)"),
    _m("period_revs", "period", "rev",
       "period of the steady state in crank revolutions (0: no period found)"),
    _m("orbit_residual", "orbit residual", "",
       "||G_k(y) - y|| of the orbit in the kernel's scaled norm (NaN: not an orbit)"),
    _m("max_floquet_modulus", "largest Floquet multiplier", "",
       "modulus of the orbit's largest Floquet multiplier (< 1: stable)"),
    _m("attractor_count", "attractors", "",
       "distinct steady states reached from the starts of sim.starts"),
    _m("fingers_acc_rms_m_s2", "fingers r.m.s.", "m/s²",
       "r.m.s. finger acceleration (Table 4.11)"),
    _m("palm_acc_rms_m_s2", "palm r.m.s.", "m/s²", "r.m.s. palm-wrist acceleration (Table 4.11)"),
    _m("forearm_acc_rms_m_s2", "forearm r.m.s.", "m/s²", "r.m.s. forearm acceleration"),
    _m("upper_arm_acc_rms_m_s2", "upper arm r.m.s.", "m/s²", "r.m.s. upper-arm acceleration"),
    _m("a8_m_s2", "A(8)", "m/s²",
       "daily exposure at exposure.daily_hours, ISO 5349-1 Eq. 2, of a_hv = "
       "exposure.axis_factor x a_hw (one modelled axis)"),
    _m("time_to_action_value_h", "time to the EU action value", "h",
       "daily use after which A(8) reaches 2.5 m/s² (2002/44/EC), at exposure.axis_factor"),
    _m("time_to_limit_value_h", "time to the EU limit value", "h",
       "daily use after which A(8) reaches 5 m/s² (2002/44/EC), at exposure.axis_factor"),
    _m("years_to_10pct_blanching", "years to 10 % blanching", "a",
       "group-mean exposure years to 10 % finger blanching, ISO 5349-1 Annex C"),
]

_ALL += [
    _m("multi_impact_share", "two-blow share", "",
       "share of the revolutions with two blows or more"),
    _m("sealed_share", "sealed share", "",
       "share of the revolutions whose upper orifices stay shut"),
    _m("skipped_blow_share", "skipped-blow share", "",
       "share of the revolutions without a blow (orifices open)"),
    _m("lyapunov_exponent_1_s", "largest Lyapunov exponent", "1/s",
       "of the Poincaré map of a motion without a stable period (> 0: chaotic; NaN: "
       "not estimated, e.g. a periodic orbit)"),
    _m("lyapunov_exponent_1_s_ci95", "Lyapunov exponent ±95 %", "1/s",
       "half-width of its 95 % batch-means confidence interval"),
]
_BY_NAME = {m.name: m for m in _ALL}
_ALL += [
    _m(f"{name}_{'max' if sign > 0 else 'min'}", f"{_BY_NAME[name].label}, extreme",
       _BY_NAME[name].unit, f"most extreme single value of {_BY_NAME[name].label} over "
       "the measured revolutions")
    for name, _, sign in PEAK_METRICS
]
_ALL += [
    _m(f"{name}_ci95", f"{_BY_NAME[name].label} ±95 %", _BY_NAME[name].unit,
       f"95 % confidence half-width of {_BY_NAME[name].label}: 0 over a periodic orbit, "
       "batch means over a motion without one, NaN over a fixed window")
    for name in (*AVERAGED_METRICS, "a8_m_s2")
]

#: name -> :class:`MetricInfo`
METRICS: dict[str, MetricInfo] = {m.name: m for m in _ALL}


def known_metrics() -> tuple[str, ...]:
    """Every metric name a run may report."""
    return tuple(METRICS)


def metric_info(name: str) -> MetricInfo:
    """The catalogue entry of ``name``; an unknown name gets a plain entry (its name as
    the label, no unit), so a report never fails on a new column."""
    return METRICS.get(name, MetricInfo(name, name, "", ""))


def axis_label(name: str) -> str:
    """``"handle a_hw [m/s²]"`` for a metric name."""
    return metric_info(name).axis_label
