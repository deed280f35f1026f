"""The printout of one run (``python -m hammerstudy``): what ran, its steady state, the
metrics grouped by what they describe with their units in a column, and the exposure
verdict.

* **What ran**: the tool, hand-arm model (push and grip), glove, workpiece, solver and
  exposure settings with their group options, the options beyond the thesis that are
  on, the overrides and the run id.
* **Metrics**: one line each, grouped (:data:`METRIC_GROUPS`), in the display unit
  (pressures in kPa, :func:`~hammerstudy.report.common.display_unit`), with its 95 %
  interval only where it is not 0 (a motion without a period: a long-run mean) and its
  most extreme revolution only where that differs from the mean (a column of its own);
  with the thesis's
  nominal values, the thesis value and our error. Metrics that are 0 or not defined for
  this run (the regime shares of a working run, a periodic orbit's Lyapunov exponent)
  are named in one line; every metric is in ``metrics.json`` by its key.
* **Exposure**: :func:`hammerstudy.report.exposure.verdict_lines`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from ..sim.case import Case
from ..sim.catalogue import metric_info
from ..sim.run import SimulationResult
from .common import VARIANT_NAMES, display_unit, finite, fmt_g, fmt_pm
from .exposure import AXIS_COLUMN, HOURS_COLUMN, fmt_factor, verdict_lines, wrap

__all__ = ["METRIC_GROUPS", "QUIET_METRICS", "steady_state_line", "what_ran_lines",
           "metric_lines", "single_run_text"]

#: The printout's groups of metrics, in order; a metric in none goes under "other".
METRIC_GROUPS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("upper chamber", ("p_uc_max_pa", "p_uc_min_pa", "chamber_air_mass_mg",
                       "orifice_open_max")),
    ("blows", ("blow_frequency_hz", "cycle_frequency_hz", "striker_bolt_impacts_per_rev",
               "striker_bolt_contacts_per_rev", "bolt_body_impacts_per_rev", "blow_energy_j",
               "impact_power_w")),
    ("tool bit and workpiece", ("bit_acc_peak_down_m_s2", "bit_acc_peak_up_m_s2",
                                "bit_acc_rms_m_s2", "cutting_force_peak_n")),
    ("handle", ("handle_acc_rms_m_s2", "handle_acc_hw_rms_m_s2", "handle_acc_peak_down_m_s2",
                "handle_acc_peak_up_m_s2")),
    ("hand and arm", ("fingers_acc_rms_m_s2", "palm_acc_rms_m_s2", "forearm_acc_rms_m_s2",
                      "upper_arm_acc_rms_m_s2")),
    ("exposure (at exposure.daily_hours and exposure.axis_factor)",
     ("a8_m_s2", "time_to_action_value_h", "time_to_limit_value_h",
      "years_to_10pct_blanching")),
    ("steady state", ("cycle_repeat_error", "cycle_drift", "sealed_share",
                      "multi_impact_share", "skipped_blow_share", "lyapunov_exponent_1_s")),
)
#: Metrics the steady-state line above the table gives (period, residual, largest
#: Floquet multiplier, attractors).
IN_STEADY_STATE_LINE = ("period_revs", "orbit_residual", "max_floquet_modulus",
                        "attractor_count")
#: Metrics printed only where they are neither 0 nor undefined (for most runs they are).
QUIET_METRICS = ("cycle_repeat_error", "cycle_drift", "sealed_share", "multi_impact_share",
                 "skipped_blow_share", "lyapunov_exponent_1_s", "bolt_body_impacts_per_rev")
#: Suffixes of the companion columns printed with their metric, not on their own line.
_CI, _EXTREMES = "_ci95", ("_max", "_min")


def steady_state_line(result: SimulationResult) -> str:
    """``regime: working; steady state: periodic, 4 revolutions (residual 2.1e-04,
    largest Floquet multiplier 0.51)``."""
    text = f"regime: {result.regime}; steady state: {result.orbit}"
    if result.period_revs:
        mu = result.floquet_multipliers
        largest = f", largest Floquet multiplier {abs(mu[0]):.2f}" if len(mu) else ""
        text += (f", {result.period_revs} revolution{'s' if result.period_revs > 1 else ''}"
                 f" (residual {result.residual:.1e}{largest})")
    attractors = result.metrics.get("attractor_count", 1.0)
    if finite(attractors) and attractors > 1:
        text += (f"; {attractors:.0f} distinct steady states from the {len(result.starts)} "
                 "starts of sim.starts (the first start's is reported)")
    note = result.info.get("note")
    return f"{text}; {note}" if note and result.orbit != "periodic" else text


def _option(group: str, choices: Mapping[str, str], default: str) -> str:
    option = choices.get(group)
    if option is None:
        return default
    words = VARIANT_NAMES.get(group, {}).get(option, option)
    return f"{words} ({group}={option})"


def _mm(metres: float) -> str:
    return f"{1e3 * metres:.3g} mm"


def what_ran_lines(case: Case, choices: Mapping[str, str], overrides: Sequence[str]) -> list[str]:
    """The configuration that ran, one line per part, with the group options chosen."""
    tool, hand, s, ex = case.tool, case.hand_arm, case.settings, case.exposure
    beyond = []
    if tool.leak_area_m2 > 0:
        beyond.append(f"seal leak {tool.leak_area_m2:.3g} m² (tool.leak_area_m2)")
    if tool.choked_flow:
        beyond.append("choked orifice flow")
    if tool.clip_contact_forces:
        beyond.append("contact forces never tensile")
    if tool.handle_mass_kg > 0:
        beyond.append(f"flexible handle {tool.handle_mass_kg:g} kg")
    if case.workpiece.tip_separation:
        beyond.append("the tip may leave the workpiece")
    rows = [
        ("tool", f"{_option('tool', choices, 'tool')}: {tool.speed_bpm:g} bpm, "
                 f"{tool.orifice_count} orifices of {_mm(tool.orifice_diameter_m)}"),
        ("hand-arm", f"{_option('hav', choices, 'hand-arm model')}: push {hand.push_n:g} N, "
                     f"grip {hand.grip_n:g} N"),
        ("glove", _option("glove", choices, "bare hand" if case.glove is None else "glove")),
        ("workpiece", _option("workpiece", choices, "workpiece")),
        ("solver", f"{_option('solver', choices, s.method)}: sim.rtol={s.rtol:g}, "
                   f"sim.steady={s.steady}"),
        ("exposure", f"{ex.daily_hours:g} h a day (exposure.daily_hours), axis factor "
                     f"{fmt_factor(ex.axis_factor)} (exposure.axis_factor)"),
        ("beyond the thesis", "; ".join(beyond) if beyond else "none (the thesis's model)"),
        ("overrides", " ".join(overrides) if overrides else "none"),
    ]
    width = max(len(k) for k, _ in rows)
    return [f"One run, run id {case.config_hash}:",
            *[f"  {k:{width}s}  {v}" for k, v in rows]]


def _scaled(value: Any, scale: float) -> float:
    return float(value) * scale if finite(value) else math.nan


def metric_lines(metrics: Mapping[str, float],
                 reference: Mapping[str, float] | None = None) -> tuple[list[str], list[str]]:
    """The grouped metric table and the names of the quiet metrics left out (0 or not
    defined). A column ``extreme revolution`` holds a peak metric's most extreme
    revolution where it differs from the mean (a period of several revolutions, a
    motion without a period). With ``reference`` (the thesis's nominal values), its
    value and our relative error beside ours."""
    companions = {m for m in metrics if m.endswith(_CI) and m[:-len(_CI)] in metrics}
    companions |= {m for m in metrics for e in _EXTREMES
                   if m.endswith(e) and m[:-len(e)] in metrics}
    grouped = [name for _, names in METRIC_GROUPS for name in names]
    other = tuple(m for m in metrics if m not in companions and m not in grouped
                  and m not in IN_STEADY_STATE_LINE)
    groups = [*METRIC_GROUPS, *([("other", other)] if other else [])]
    rows, quiet = [], []
    for title, names in groups:
        block = []
        for name in names:
            if name not in metrics:
                continue
            value = metrics[name]
            if name in QUIET_METRICS and (not finite(value) or float(value) == 0.0):
                quiet.append(name)
                continue
            info = metric_info(name)
            unit, scale = display_unit(info.unit)
            ci = metrics.get(name + _CI, 0.0)
            ref = (reference or {}).get(name)
            thesis = error = extreme_text = ""
            if ref is not None and finite(value):
                thesis, error = fmt_g(ref * scale), f"{100.0 * (value / ref - 1.0):+.1f} %"
            for suffix in _EXTREMES:
                extreme = metrics.get(name + suffix)
                if finite(extreme) and finite(value) and not math.isclose(
                        float(extreme), float(value), rel_tol=1e-9, abs_tol=0.0):
                    extreme_text = fmt_g(_scaled(extreme, scale))
            block.append((info.label, fmt_pm(_scaled(value, scale), _scaled(ci, scale)),
                          unit, extreme_text, thesis, error, name))
        if block:
            rows += [(title, None), *[(None, r) for r in block]]
    cells = [r for _, r in rows if r is not None]
    head = ("metric", "ours", "unit", "extreme revolution", "thesis", "error", "key")
    show = [True, True, True, any(c[3] for c in cells), bool(reference), bool(reference), True]
    widths = [max(len(c[i]) for c in [*cells, head]) for i in range(len(head))]

    def line(c: Sequence[str], indent: str = "    ") -> str:
        parts = [f"{c[0]:{widths[0] + 4 - len(indent)}s}", f"{c[1]:>{widths[1]}s}",
                 f"{c[2]:{widths[2]}s}", f"{c[3]:>{widths[3]}s}", f"{c[4]:>{widths[4]}s}",
                 f"{c[5]:>{widths[5]}s}", c[6]]
        return indent + "  ".join(p for p, keep in zip(parts, show, strict=True) if keep)

    lines = [line(head, "  ")]
    for title, cell in rows:
        lines.append(f"  {title}" if cell is None else line(cell))
    return lines, quiet


def single_run_text(case: Case, result: SimulationResult, *,
                    reference: Mapping[str, float] | None = None,
                    choices: Mapping[str, str] | None = None,
                    overrides: Sequence[str] = ()) -> str:
    """The whole printout of one run (see the module doc); ``reference``: the thesis's
    nominal values, given when the case is the nominal one."""
    lines = what_ran_lines(case, choices or {}, overrides)
    lines += ["", steady_state_line(result)]
    evidence = getattr(result, "orbit_evidence", "")
    if evidence:
        border = "borderline: " if getattr(result, "orbit_borderline", False) else ""
        lines += wrap(f"evidence of the orbit label: {border}{evidence}", "")
    lines.append("")
    table, quiet = metric_lines(result.metrics, reference)
    if reference:
        lines += wrap("Metrics beside the thesis's nominal case (Wang 2014, Tables 4.3-4.6 "
                      "and 4.12); ± is a 95 % interval (a motion without a period):", "")
    else:
        lines.append("Metrics (± is a 95 % interval, for a motion without a period):")
    lines += table
    if quiet:
        lines += wrap("Not shown, 0 or not defined for this run: " + ", ".join(quiet)
                      + "; every metric by its key: metrics.json in the run directory.", "  ")
    record = {**result.metrics, "regime": result.regime,
              HOURS_COLUMN: case.exposure.daily_hours, AXIS_COLUMN: case.exposure.axis_factor}
    lines += ["", *verdict_lines(record)]
    return "\n".join(lines)
