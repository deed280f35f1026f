"""What the live dashboard shows of one run, and of two side by side, as JSON-ready
dicts: the same content as ``python -m hammerstudy.app.runs show`` and ``diff``
(:mod:`hammerstudy.report.runs` makes the config sections and the differences), laid
out for a page.

* :func:`run_page`: where the run is, its outcome, the labels with what they mean and
  the evidence behind them (period, orbit residual, Floquet multiplier, Lyapunov
  exponent, revolution shares; ``orbit_borderline`` and ``orbit_evidence`` when the
  rows carry them), the config by group with units, every metric with its 95 %
  half-width (``<metric>_ci95``) and unit, the solver statistics, the provenance, and
  the commands that open it again (``runs show``, a rerun with the Rerun viewer).
* :func:`diff_page`: the config values that differ, with units, and each metric's
  change from A to B, largest first (:func:`~hammerstudy.report.runs.metric_deltas`).
* :func:`series_panel`: the steady-state time series a run's configuration gives again
  (the store keeps metrics, not series), P_UC, handle acceleration and cutting force
  over one period.
"""

from __future__ import annotations

import json
import shlex
from typing import Any

import numpy as np
import pandas as pd

from ..results import metric_columns
from ..sim.catalogue import METRICS, metric_info
from .common import ORBIT_MEANINGS, REGIME_MEANINGS, REGIME_NAMES, orbit_name
from .live import BORDERLINE, EVIDENCE, jsonable
from .runs import (
    Run,
    config_differences,
    config_sections,
    format_delta,
    format_value,
    metric_deltas,
)

__all__ = ["run_page", "diff_page", "series_panel", "SERIES", "EVIDENCE_METRICS",
           "rerun_command"]

#: The series the run page plots: (column of ``SimulationResult.series``, label, unit).
SERIES = (("upper_chamber_pressure_pa", "upper-chamber pressure P_UC", "Pa"),
          ("body_acc_m_s2", "handle (tool-body) acceleration", "m/s²"),
          ("cutting_force_n", "cutting force", "N"))
#: The metrics that are the evidence of the regime and orbit labels.
EVIDENCE_METRICS = ("period_revs", "orbit_residual", "max_floquet_modulus",
                    "lyapunov_exponent_1_s", "lyapunov_exponent_1_s_ci95", "attractor_count",
                    "sealed_share", "multi_impact_share", "skipped_blow_share",
                    "striker_bolt_impacts_per_rev", "cycle_repeat_error", "cycle_drift")


def _missing(value: Any) -> bool:
    return value is None or value is pd.NA or (isinstance(value, float) and np.isnan(value))


def overrides_of(row: pd.Series) -> list[str] | None:
    """The row's override strings (``overrides`` column), None when not stored."""
    text = row.get("overrides")
    if _missing(text):
        return None
    try:
        items = json.loads(str(text))
    except ValueError:
        return None
    return [str(i) for i in items] if isinstance(items, list) else None


def rerun_command(row: pd.Series) -> str | None:
    """The command that runs the row again and opens it in the Rerun viewer."""
    overrides = overrides_of(row)
    if overrides is None:
        return None
    return shlex.join(["python", "-m", "hammerstudy", *overrides, "rerun=spawn"])


def _metrics(row: pd.Series) -> list[dict]:
    names = [c for c in metric_columns(row.to_frame().T) if not c.endswith("_ci95")]
    names = [m for m in METRICS if m in names] + [m for m in names if m not in METRICS]
    out = []
    for name in names:
        value = row.get(name)
        if _missing(value):
            continue
        info = metric_info(name)
        ci = row.get(f"{name}_ci95")
        out.append({"metric": name, "label": info.label, "unit": info.unit,
                    "description": info.description, "value": value,
                    "text": format_value(value),
                    "ci95": None if _missing(ci) else ci,
                    "ci95_text": None if _missing(ci) else format_value(ci)})
    return out


def _labels(row: pd.Series) -> dict:
    regime, orbit = row.get("regime"), row.get("orbit")
    evidence = []
    for name in EVIDENCE_METRICS:
        value = row.get(name)
        if not _missing(value):
            info = metric_info(name)
            evidence.append({"metric": name, "label": info.label, "unit": info.unit,
                             "text": format_value(value), "description": info.description})
    out = {
        "regime": None if _missing(regime) else str(regime),
        "regime_name": None if _missing(regime) else REGIME_NAMES.get(str(regime), str(regime)),
        "regime_meaning": None if _missing(regime) else REGIME_MEANINGS.get(str(regime), ""),
        "orbit": None if _missing(orbit) else str(orbit),
        "orbit_name": None if _missing(orbit) else orbit_name(orbit),
        "orbit_meaning": None if _missing(orbit) else ORBIT_MEANINGS.get(str(orbit), ""),
        "evidence": evidence,
    }
    if BORDERLINE in row.index:
        out["borderline"] = None if _missing(row[BORDERLINE]) else bool(row[BORDERLINE])
    if EVIDENCE in row.index and not _missing(row[EVIDENCE]):
        out["orbit_evidence"] = str(row[EVIDENCE])
    return out


def run_page(run: Run, where: str) -> dict:
    """Everything stored for one run (``where``: its store, as the dashboard names it)."""
    row, store = run.row, run.store
    stats = [{"name": c[5:], "text": format_value(row[c])} for c in row.index
             if c.startswith("stat.") and not _missing(row[c])]
    provenance = {k: v for k, v in store.provenance.items()
                  if k not in ("config_yaml", "provenance_history")}
    return jsonable({
        "run_id": run.run_id,
        "store": where,
        "store_kind": store.kind,
        "study_id": row.get("study_id"),
        "sample_index": row.get("sample_index"),
        "status": row.get("status"),
        "finished_at": row.get("finished_at"),
        "wall_time_s": row.get("wall_time_s"),
        "error": None if row.get("status") != "failed" else row.get("error"),
        "error_kind": None if row.get("status") != "failed" else row.get("error_kind"),
        "labels": _labels(row),
        "config": [{"group": heading, "rows": rows}
                   for heading, rows in config_sections(row, run.hav_kind)],
        "metrics": _metrics(row),
        "stats": stats,
        "provenance": provenance,
        "overrides": overrides_of(row),
        "commands": {"show": f"python -m hammerstudy.app.runs show {run.run_id} --store "
                             + shlex.quote(where),
                     "rerun": rerun_command(row)},
    })


def diff_page(a: Run, b: Run, where_a: str, where_b: str) -> dict:
    """Two runs side by side: what ``runs diff`` shows."""
    head = []
    for name in ("status", "regime", "orbit"):
        head.append({"name": name, "a": format_value(a.row.get(name)),
                     "b": format_value(b.row.get(name))})
    config = [{"key": k, "a": va, "b": vb, "unit": unit}
              for k, va, vb, unit in config_differences(a, b)]
    metrics = []
    for name, va, vb, delta in metric_deltas(a.row, b.row):
        info = metric_info(name)
        metrics.append({"metric": name, "label": info.label, "unit": info.unit,
                        "a": format_value(va), "b": format_value(vb), "delta_pct": delta,
                        "change": format_delta(delta)})
    return jsonable({"a": {"run_id": a.run_id, "store": where_a,
                           "sample_index": a.row.get("sample_index")},
                     "b": {"run_id": b.run_id, "store": where_b,
                           "sample_index": b.row.get("sample_index")},
                     "same_run": a.run_id == b.run_id, "head": head, "config": config,
                     "metrics": metrics})


def series_panel(result: Any, stored_row: pd.Series) -> dict:
    """The plotted series of a run simulated again (``result``: a
    :class:`~hammerstudy.sim.run.SimulationResult`), with its a_hw beside the stored
    one so that the page says whether the series are the stored run's."""
    series = result.series
    t = series.index.to_numpy(dtype=float)
    traces = []
    for column, label, unit in SERIES:
        if column in series.columns:
            traces.append({"column": column, "label": label, "unit": unit,
                           "y": series[column].to_numpy(dtype=float).tolist()})
    metric = "handle_acc_hw_rms_m_s2"
    again, stored = result.metrics.get(metric), stored_row.get(metric)
    return jsonable({"t_s": (t - t[0]).tolist() if len(t) else [], "traces": traces,
                     "regime": result.regime, "orbit": getattr(result, "orbit", None),
                     "check": {"metric": metric, "label": metric_info(metric).axis_label,
                               "again": again, "stored": stored}})
