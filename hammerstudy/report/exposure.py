"""The exposure verdict in words, the same in every report and in the single run's
printout: the daily exposure A(8) against the EU action and limit values, with what the
model cannot tell beside it.

Every verdict says

* the **axis factor** it used (``exposure.axis_factor``: the model gives one axis, and
  ISO 5349-1 estimates the vibration total value ``a_hv`` from it with a factor between
  1.0 and 1.7), and the verdict at the ends of that range where it differs;
* the **validation error** of the model against the laboratory (thesis Table 4.5, from
  :func:`~hammerstudy.metrics.exposure.laboratory_validation`) and a second reading with
  a_hw scaled by the laboratory ratio (``laboratory-scaled``), so that a risk assessment
  sees both;
* that a run **not in the working cycle** (regime ``no_impact``, ``sealed``,
  ``multi_impact``, ``skipped_blows``) has no verdict: the tool is not chipping, and its
  A(8) is not that of a working tool.

The class (below the action value, above it, above the limit value) is decided by
:func:`~hammerstudy.metrics.exposure.exposure_class` alone. A stored row's ``a8_m_s2``
and times are at its own ``exposure.daily_hours`` and ``exposure.axis_factor`` (a row
without the factor's column was stored with a_hv = a_hw, factor 1.0); a reading at
another factor or scale follows from them exactly (A(8) is linear in a_hv, the times go
as 1/a_hv²).

The design reports' exposure sections (:func:`exposure_lines`) give the share of rows
in each class over the rows **in the working cycle** only, per reading, and count the
other rows in a column of their own ("not chipping"): their A(8) is left out of the
medians, ranges and shares.
"""

from __future__ import annotations

import math
import re
import textwrap
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from ..metrics.exposure import (
    EU_ACTION_VALUE_M_S2,
    EU_LIMIT_VALUE_M_S2,
    EXPOSURE_CLASSES,
    REFERENCE_DURATION_H,
    axis_factor_range,
    exposure_class,
    laboratory_validation,
    time_to_action_value_h,
    time_to_limit_value_h,
)
from .common import (
    REGIME_MEANINGS,
    REGIME_NAMES,
    finite,
    fmt_g,
    md_table,
    variant_columns,
    variant_groups,
    working_mask,
)

__all__ = [
    "EXPOSURE_CLASSES", "NOT_CHIPPING", "Reading", "model_and_lab", "reading_values",
    "reading_frame",
    "axis_factor_note", "validation_line", "not_chipping_text", "verdict_text",
    "verdict_lines", "verdict_cell", "exposure_rows", "exposure_lines", "line_with_lab",
    "exposure_summary", "wrap", "fmt_factor", "factors_text",
]

#: The class of a row that is not in the working cycle: it has no exposure verdict.
NOT_CHIPPING = "not chipping"
#: The stored row's exposure settings (a row without the axis factor: 1.0, a_hv = a_hw).
HOURS_COLUMN = "cfg.exposure.daily_hours"
AXIS_COLUMN = "cfg.exposure.axis_factor"
DEFAULT_AXIS_FACTOR = 1.0
#: Plain-text lines (the single run's printout) wrap at this width.
WRAP = 100


@dataclass(frozen=True)
class Reading:
    """One way to read a run's a_hw as an exposure: ``scale`` multiplies a_hw (1: the
    model; the laboratory ratio: ``laboratory-scaled``), ``axis_factor`` replaces the
    row's own (None: keep it)."""

    name: str
    scale: float
    axis_factor: float | None = None


def model_and_lab() -> tuple[Reading, Reading]:
    """The model's a_hw, and a_hw times the laboratory ratio (thesis Table 4.5)."""
    return Reading("model", 1.0), Reading("laboratory-scaled", laboratory_validation().a_hw_ratio)


def _ends() -> tuple[float, float]:
    return axis_factor_range()


def reading_values(a8: Any, t_action: Any, t_limit: Any, own_factor: Any,
                   reading: Reading) -> tuple[Any, Any, Any]:
    """``(A(8), time to the action value, time to the limit value)`` of a reading, from
    a row's stored values at its own axis factor (numbers or arrays): A(8) goes with
    ``scale · k / k_own``, the times with its inverse square."""
    own = np.asarray(own_factor, dtype=float)
    k = own if reading.axis_factor is None else reading.axis_factor
    gain = reading.scale * k / own
    with np.errstate(divide="ignore", invalid="ignore"):
        out = (np.asarray(a8, dtype=float) * gain, np.asarray(t_action, dtype=float) / gain**2,
               np.asarray(t_limit, dtype=float) / gain**2)
    if np.ndim(out[0]) == 0:
        return tuple(float(v) for v in out)  # type: ignore[return-value]
    return out


# --------------------------------------------------------------------------------------
# sentences
# --------------------------------------------------------------------------------------
def _hours(value: float) -> str:
    if not math.isfinite(value):
        return "never"
    if value >= 24.0:
        return "more than 24 h"
    if value < 1.0:
        return f"{60.0 * value:.0f} min"
    return f"{value:.1f} h"


def fmt_factor(k: float) -> str:
    """An axis factor with one decimal at least and two at most: ``1.0``, ``1.35``."""
    text = f"{float(k):.2f}"
    return text[:-1] if text.endswith("0") else text


def factors_text(values: Any) -> str:
    """The axis factors of some rows: ``"1.0"``, ``"1.0 / 1.7"``, or their range
    ``"1.0 to 1.7"`` when there are more than three."""
    distinct = np.unique(np.round(np.asarray(values, dtype=float), 6))
    distinct = distinct[np.isfinite(distinct)]
    if distinct.size <= 3:
        return " / ".join(fmt_factor(k) for k in distinct)
    return f"{fmt_factor(distinct.min())} to {fmt_factor(distinct.max())}"


def _percent(x: float) -> str:
    return f"{100 * x:+.0f} %".replace("-", "−")


def axis_factor_note(axis_factor: float) -> str:
    """``"a_hv = 1.0 × a_hw (exposure.axis_factor; ISO 5349-1: 1.0 to 1.7 from the one
    modelled axis)"``."""
    low, high = _ends()
    return (f"a_hv = {fmt_factor(axis_factor)} × a_hw (exposure.axis_factor; ISO 5349-1: "
            f"{fmt_factor(low)} to {fmt_factor(high)} from the one modelled axis)")


def validation_line() -> str:
    """The model's validation error and what the laboratory-scaled reading does."""
    v = laboratory_validation()
    return (f"Validation: the model misses the laboratory (thesis Table 4.5; the laboratory's "
            f"trials 2-3 at 1830 bpm, 78 N push): a_hw {v.model_a_hw_m_s2:g} against "
            f"{v.lab_a_hw_m_s2:g} m/s² "
            f"({_percent(v.a_hw_error)}), handle r.m.s. {v.model_rms_m_s2:g} against "
            f"{v.lab_rms_m_s2:g} m/s² ({_percent(v.rms_error)}); the laboratory-scaled "
            f"reading multiplies a_hw by {v.lab_a_hw_m_s2:g}/{v.model_a_hw_m_s2:g} = "
            f"{v.a_hw_ratio:.3f}.")


def not_chipping_text(regime: Any) -> str:
    """The verdict of a run that is not in the working cycle: ``"the tool is not chipping
    in its working cycle (regime no impact: the striker never hits the bolt): no exposure
    verdict"``."""
    key = str(regime)
    name = REGIME_NAMES.get(key, key.replace("_", " "))
    meaning = REGIME_MEANINGS.get(key)
    return (f"the tool is not chipping in its working cycle (regime {name}"
            + (f": {meaning}" if meaning else "") + "): no exposure verdict, its A(8) is "
            "not that of a working tool")


def verdict_text(a8: float, t_action: float, t_limit: float, hours: float,
                 axis_factor: float) -> str:
    """One line: ``"A(8) at 4 h, axis factor 1.0: 5.20 m/s² — above the EU limit value;
    limit reached after 3.7 h"`` (the class from
    :func:`~hammerstudy.metrics.exposure.exposure_class`)."""
    verdict = exposure_class(a8)
    if verdict == EXPOSURE_CLASSES[2]:
        where = f"above the EU limit value; limit reached after {_hours(t_limit)}"
    elif verdict == EXPOSURE_CLASSES[1]:
        where = (f"above the EU action value, below the limit value; action value reached "
                 f"after {_hours(t_action)}, limit after {_hours(t_limit)}")
    else:
        where = f"below the EU action value; action value reached after {_hours(t_action)}"
    return f"A(8) at {hours:g} h, axis factor {fmt_factor(axis_factor)}: {a8:.2f} m/s² — {where}"


def _row_values(record: Mapping) -> tuple[float, float, float, float, float]:
    """``(a8, t_action, t_limit, hours, axis factor)`` of a stored row or a run's
    metrics with its settings."""
    def number(key: str, default: float = math.nan) -> float:
        value = record.get(key, default)
        try:
            return float(value)
        except (TypeError, ValueError):
            return default
    return (number("a8_m_s2"), number("time_to_action_value_h"),
            number("time_to_limit_value_h"), number(HOURS_COLUMN),
            number(AXIS_COLUMN, DEFAULT_AXIS_FACTOR))


def _is_working(regime: Any) -> bool:
    return regime is None or (isinstance(regime, float) and math.isnan(regime)) or \
        str(regime) == "working"


def verdict_lines(record: Mapping, *, indent: str = "  ") -> list[str]:
    """The whole verdict of one run as plain-text lines (the single run's printout): its
    regime, or the model's verdict in one sentence (:func:`verdict_text`: ``Exposure
    verdict (the model): A(8) at 4 h, axis factor 1.0: ...``) and a table of the
    readings (the model and the laboratory-scaled a_hw, at the run's axis factor and at
    the ends of the range where the verdict differs) with A(8), the class and the daily
    times to the EU values, and the validation error.
    ``record`` holds ``a8_m_s2``, the two times, ``cfg.exposure.daily_hours``,
    ``cfg.exposure.axis_factor`` (1.0 when absent) and ``regime``."""
    regime = record.get("regime")
    if not _is_working(regime):
        return [f"Exposure: {not_chipping_text(regime)}."]
    a8, t_action, t_limit, hours, k = _row_values(record)
    if not (math.isfinite(a8) and math.isfinite(hours)):
        return ["Exposure: no verdict (the run has no A(8))."]
    rows = []
    same_note = []
    for base in model_and_lab():
        values = reading_values(a8, t_action, t_limit, k, base)
        own = exposure_class(values[0])
        rows.append((f"{base.name}, axis factor {fmt_factor(k)}", values))
        for end in _ends():
            if math.isclose(end, k):
                continue
            at = reading_values(a8, t_action, t_limit, k, Reading(base.name, base.scale, end))
            if exposure_class(at[0]) == own:
                same_note.append(f"{base.name} at axis factor {fmt_factor(end)}")
            else:
                rows.append((f"{base.name}, axis factor {fmt_factor(end)}", at))
    width = max(len(r[0]) for r in rows)
    # the verdict first, in the words every report uses (verdict_text); the readings after
    lines = [*wrap(f"Exposure verdict (the model): "
                   f"{verdict_text(a8, t_action, t_limit, hours, k)}.", ""),
             *wrap(f"{axis_factor_note(k)}:", ""),
             f"{indent}{'reading':{width}s}  {'A(8)':>10s}  {'EU verdict':22s}  "
             f"{'action value after':>18s}  {'limit value after':>17s}"]
    for label, (v, ta, tl) in rows:
        lines.append(f"{indent}{label:{width}s}  {f'{v:.2f} m/s²':>10s}  "
                     f"{exposure_class(v):22s}  {_hours(ta):>18s}  {_hours(tl):>17s}")
    if same_note:
        lines.append(f"{indent}The same verdict: {'; '.join(same_note)}.")
    lines += wrap(validation_line(), indent)
    return lines


_UNIT = re.compile(r"(\d) (%|m/s²|bpm|N\b|h\b|kPa)")


def wrap(text: str, indent: str = "  ") -> list[str]:
    """``text`` as plain-text lines of at most :data:`WRAP` characters, never breaking
    between a number and its unit."""
    glued = _UNIT.sub(lambda m: f"{m.group(1)}\u00a0{m.group(2)}", text)
    return [line.replace("\u00a0", " ") for line in textwrap.wrap(
        glued, width=WRAP, initial_indent=indent, subsequent_indent=indent)]


def verdict_cell(record: Mapping) -> str:
    """The verdict of one run in one line (a table cell, a list item): the model's verdict
    line, the laboratory-scaled A(8) and class, and the A(8) and class at each end of
    the axis-factor range where the class differs; a run not in the working cycle: that
    it is not chipping."""
    regime = record.get("regime")
    if not _is_working(regime):
        return not_chipping_text(regime)
    a8, t_action, t_limit, hours, k = _row_values(record)
    if not (math.isfinite(a8) and math.isfinite(hours)):
        return "no A(8)"
    return _cell(a8, t_action, t_limit, hours, k)


def _cell(a8: float, t_action: float, t_limit: float, hours: float, k: float) -> str:
    model, lab = model_and_lab()
    parts = [verdict_text(a8, t_action, t_limit, hours, k)]
    for base in (model, lab):
        own = exposure_class(reading_values(a8, t_action, t_limit, k, base)[0])
        if base is lab:
            parts.append(f"laboratory-scaled {reading_values(a8, t_action, t_limit, k, lab)[0]:.2f}"
                         f" m/s², {own}")
        for end in _ends():
            if math.isclose(end, k):
                continue
            at = reading_values(a8, t_action, t_limit, k, Reading(base.name, base.scale, end))
            verdict = exposure_class(at[0])
            if verdict != own:
                parts.append(f"{base.name} at axis factor {fmt_factor(end)}: {at[0]:.2f} m/s², "
                             f"{verdict}")
    return "; ".join(parts)


# --------------------------------------------------------------------------------------
# the design reports' exposure section
# --------------------------------------------------------------------------------------
def exposure_rows(frame: pd.DataFrame) -> pd.DataFrame | None:
    """Per row that ran: ``a8``, ``hours``, ``axis_factor``, ``t_action``, ``t_limit``
    (the stored values, at the row's own settings), ``working``, ``regime``,
    ``verdict`` (one of :data:`EXPOSURE_CLASSES`, or :data:`NOT_CHIPPING` for a row not
    in the working cycle) and ``line`` (its one-line verdict), indexed like ``frame``.

    Uses the rows' ``a8_m_s2`` and times at ``cfg.exposure.daily_hours``, or works them
    out from ``handle_acc_hw_rms_m_s2`` and the axis factor; None when neither is there.
    """
    rows = frame
    if "status" in frame.columns:
        rows = frame[frame["status"].astype(object).ne("failed")]
    factor = (pd.to_numeric(rows[AXIS_COLUMN], errors="coerce").fillna(DEFAULT_AXIS_FACTOR)
              if AXIS_COLUMN in rows.columns
              else pd.Series(DEFAULT_AXIS_FACTOR, index=rows.index)).astype(float)
    hw = pd.to_numeric(rows["handle_acc_hw_rms_m_s2"], errors="coerce") if (
        "handle_acc_hw_rms_m_s2" in rows.columns) else None
    hv = None if hw is None else hw * factor
    a8 = pd.to_numeric(rows["a8_m_s2"], errors="coerce") if "a8_m_s2" in rows.columns else None
    hours = pd.to_numeric(rows[HOURS_COLUMN], errors="coerce") if (
        HOURS_COLUMN in rows.columns) else None
    if a8 is None and (hv is None or hours is None):
        return None
    if hours is None:
        if hv is None:
            return None
        with np.errstate(divide="ignore", invalid="ignore"):
            hours = REFERENCE_DURATION_H * (a8 / hv) ** 2
    if a8 is None:
        a8 = hv * np.sqrt(hours / REFERENCE_DURATION_H)
    out = pd.DataFrame({"a8": a8.astype(float), "hours": hours.astype(float),
                        "axis_factor": factor}, index=rows.index)
    for col, fn, src in (("t_action", time_to_action_value_h, "time_to_action_value_h"),
                         ("t_limit", time_to_limit_value_h, "time_to_limit_value_h")):
        if src in rows.columns:
            out[col] = pd.to_numeric(rows[src], errors="coerce").astype(float)
        elif hv is not None:
            out[col] = [fn(v) if finite(v) and v > 0 else math.inf for v in hv]
        else:
            out[col] = math.nan
    out["working"] = working_mask(rows).astype(bool)
    out["regime"] = rows["regime"].astype(object) if "regime" in rows.columns else "working"
    out = out[np.isfinite(out["a8"]) & np.isfinite(out["hours"])]
    out["verdict"] = [exposure_class(r.a8) if r.working else NOT_CHIPPING
                      for r in out.itertuples()]
    out["line"] = [verdict_text(r.a8, r.t_action, r.t_limit, r.hours, r.axis_factor)
                   if r.working else not_chipping_text(r.regime) for r in out.itertuples()]
    return out


def reading_frame(ex: pd.DataFrame, reading: Reading) -> pd.DataFrame:
    """``a8``, ``t_action``, ``t_limit`` and ``verdict`` of the working rows of an
    :func:`exposure_rows` frame under ``reading``."""
    w = ex[ex["working"]]
    a8, t_action, t_limit = reading_values(w["a8"].to_numpy(), w["t_action"].to_numpy(),
                                           w["t_limit"].to_numpy(),
                                           w["axis_factor"].to_numpy(), reading)
    return pd.DataFrame({"a8": a8, "t_action": t_action, "t_limit": t_limit,
                         "verdict": [exposure_class(v) for v in a8]}, index=w.index)


def _factors_text(ex: pd.DataFrame) -> str:
    return factors_text(ex["axis_factor"])


def exposure_lines(
    frame: pd.DataFrame,
    groups: Sequence[tuple[str, pd.Series]] | None = None,
    *,
    heading: str = "## Exposure: A(8) and the EU values",
) -> list[str]:
    """The exposure section: per group (``(name, boolean mask over frame)``; default:
    all runs, and one group per variant when a ``group.<g>`` column varies) and per
    reading (the model and the laboratory-scaled a_hw at the rows' axis factor, and at
    the ends of the range where the shares differ), the share of the working rows in
    each verdict class; the rows not in the working cycle are counted apart and have
    no verdict. Then the verdict line of each group's median and worst working run."""
    ex = exposure_rows(frame)
    if ex is None or ex.empty:
        return []
    if groups is None:
        groups = [("all runs", pd.Series(True, index=frame.index))]
        vcols = variant_columns(frame)
        if vcols:
            groups += variant_groups(frame, vcols)
    hours = sorted(set(ex["hours"].round(6)))
    at = " / ".join(f"{h:g} h" for h in hours)
    lines = ["", heading, ""]
    low, high = (fmt_factor(k) for k in _ends())
    lines.append(
        f"A(8) = a_hv √(T / 8 h) at the daily use T = exposure.daily_hours = {at} (ISO "
        f"5349-1 Eq. 2), a_hv = axis factor × a_hw with the rows' axis factor "
        f"{_factors_text(ex)} (`exposure.axis_factor`; ISO 5349-1 allows {low} to {high} "
        "from the one modelled axis: the shares at the ends are given where they differ), "
        f"against the EU action value {EU_ACTION_VALUE_M_S2:g} m/s² and limit value "
        f"{EU_LIMIT_VALUE_M_S2:g} m/s² (2002/44/EC). Only runs in the working cycle have a "
        "verdict: a run in another regime is the tool not chipping, counted under *not "
        "chipping* and left out of the A(8) columns and the shares. Failed runs have no "
        "exposure and are left out.")
    lines += ["", validation_line()]
    model, lab = model_and_lab()
    table, verdicts = [], []
    for name, mask in groups:
        idx = [i for i in ex.index if bool(mask.get(i, False))]
        sub = ex.loc[idx]
        if sub.empty:
            continue
        not_chipping = int((~sub["working"]).sum())
        working = sub[sub["working"]]
        if working.empty:
            table.append((name, len(sub), not_chipping, "—", "n/a", "n/a", "", "", ""))
            verdicts.append(f"- {name}: no run in the working cycle, so no exposure verdict "
                            "(the tool is not chipping)")
            continue
        shown: list[tuple[str, pd.DataFrame]] = []
        for base in (model, lab):
            own = reading_frame(sub, base)
            shown.append((f"{base.name}, axis factor {_factors_text(working)}", own))
            for end in _ends():
                at = reading_frame(sub, Reading(base.name, base.scale, end))
                if (np.allclose(sub.loc[working.index, "axis_factor"], end)
                        or at["verdict"].value_counts().to_dict()
                        == own["verdict"].value_counts().to_dict()):
                    continue
                shown.append((f"{base.name}, axis factor {fmt_factor(end)}", at))
        for label, r in shown:
            order = r.sort_values("a8", kind="stable")
            median_a8 = order["a8"].iloc[(len(order) - 1) // 2]
            shares = [f"{100 * (r['verdict'] == c).mean():.0f} %" for c in EXPOSURE_CLASSES]
            table.append((name, len(sub), not_chipping, label, fmt_g(median_a8),
                          f"{fmt_g(r['a8'].min())} – {fmt_g(r['a8'].max())}", *shares))
        order = working.sort_values("a8", kind="stable")
        median_row, worst = order.iloc[(len(order) - 1) // 2], order.iloc[-1]
        text = f"- {name}: median working run: {line_with_lab(median_row)}"
        if len(order) > 1:
            text += f"; worst working run: {line_with_lab(worst)}"
        if not_chipping:
            text += f"; {not_chipping} run(s) not chipping ({_regime_counts(sub)})"
        verdicts.append(text)
    lines += ["", *md_table(("runs", "n", "not chipping", "reading",
                             "A(8) of the median run [m/s²]", "A(8) range [m/s²]",
                             *EXPOSURE_CLASSES), table), "", *verdicts]
    return lines


def line_with_lab(row: pd.Series) -> str:
    """The one-line verdict (:func:`verdict_cell`) of a row of an :func:`exposure_rows`
    frame."""
    if not row["working"]:
        return row["line"]
    return _cell(row["a8"], row["t_action"], row["t_limit"], row["hours"], row["axis_factor"])


def _regime_counts(sub: pd.DataFrame) -> str:
    counts = sub.loc[~sub["working"], "regime"].astype(str).value_counts()
    return ", ".join(f"{REGIME_NAMES.get(k, k)}: {int(v)}" for k, v in counts.items())


def exposure_summary(frame: pd.DataFrame) -> list[str]:
    """The exposure verdict of a design in a few Markdown lines (a report's summary): the
    share of the working runs in each class for the model and the laboratory-scaled
    a_hw, at the rows' axis factor and at the top of the range, the median working
    run's verdict, the runs not chipping and the validation error."""
    ex = exposure_rows(frame)
    if ex is None or ex.empty:
        return []
    working = ex[ex["working"]]
    not_chipping = len(ex) - len(working)
    if working.empty:
        return [f"Exposure: no run is in the working cycle ({_regime_counts(ex)}), so there "
                "is no exposure verdict."]
    model, lab = model_and_lab()
    high = _ends()[1]
    rows = []
    for reading in (model, lab, Reading(model.name, model.scale, high),
                    Reading(lab.name, lab.scale, high)):
        if reading.axis_factor is not None and np.allclose(working["axis_factor"], high):
            continue
        r = reading_frame(ex, reading)
        k = _factors_text(working) if reading.axis_factor is None else fmt_factor(high)
        rows.append((f"{reading.name}, axis factor {k}",
                     *[f"{100 * (r['verdict'] == c).mean():.0f} %"
                       for c in reversed(EXPOSURE_CLASSES)]))
    hours = " / ".join(f"{h:g} h" for h in sorted(set(working["hours"].round(6))))
    order = working.sort_values("a8", kind="stable")
    median_row = order.iloc[(len(order) - 1) // 2]
    lines = [*md_table((f"exposure of the {len(working)} working runs, A(8) at {hours}",
                        *reversed(EXPOSURE_CLASSES)), rows), "",
             f"- Median working run: {line_with_lab(median_row)}."]
    if not_chipping:
        lines.append(f"- {not_chipping} run(s) not chipping ({_regime_counts(ex)}): no "
                     "exposure verdict.")
    lines.append(f"- {validation_line()}")
    return lines
