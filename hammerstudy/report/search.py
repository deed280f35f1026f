"""Report of a ``study=optimize`` search: the Pareto front, the best designs with their
exposure verdicts, and the check that every front design reproduces when re-run.

Writes ``report.md``, ``pareto.csv`` / ``pareto.parquet`` (the front's rows: factors,
objectives, constraints, exposure, overrides that re-run each) and ``pareto.png`` (the
first two objectives, every trial, the front and the nominal design marked).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import pandas as pd

from ..metrics.exposure import exposure_verdict
from ..sim.catalogue import axis_label, metric_info
from ..study.search import SearchRun, pareto_front, safe_url
from .common import column_label, fmt_g, md_table, pyplot, save_figure

__all__ = ["write_search_report", "VERIFY_TOLERANCE"]

#: A front design re-run from its stored overrides must reproduce its objectives to this.
VERIFY_TOLERANCE = 0.005


def _nominal_row(run: SearchRun) -> pd.Series | None:
    """The row of the trial that ran the nominal design (trial 0 unless that trial was
    lost to a kill and queued again)."""
    if run.nominal_index is None:
        return None
    rows = run.frame[run.frame["sample_index"] == run.nominal_index]
    return None if rows.empty else rows.iloc[0]


def _nominal_name(run: SearchRun) -> str:
    return ("the nominal design is not in the store" if run.nominal_index is None
            else f"trial {run.nominal_index}")


def _plot(run: SearchRun, front: pd.DataFrame, path: Path) -> Path | None:
    objectives = run.study_file.objectives
    if len(objectives) < 2:
        return None
    x, y = objectives[0].metric, objectives[1].metric
    frame = run.frame[run.frame["status"] != "failed"]
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7.5, 5.0))
    feasible = [all(c.holds(r) for c in run.study_file.constraints)
                for r in frame.to_dict("records")]
    frame = frame.assign(_feasible=feasible)
    good, bad = frame[frame["_feasible"]], frame[~frame["_feasible"]]
    ax.scatter(bad[x], bad[y], s=14, color="0.75", marker="x",
               label=f"trials breaking a constraint ({len(bad)})")
    ax.scatter(good[x], good[y], s=16, color="tab:blue", alpha=0.5,
               label=f"feasible trials ({len(good)})")
    ordered = front.sort_values(x)
    ax.plot(ordered[x], ordered[y], "-o", color="tab:red", markersize=5,
            label=f"Pareto front ({len(front)})")
    nominal = _nominal_row(run)
    if nominal is not None and nominal["status"] != "failed":
        ax.plot(nominal[x], nominal[y], "*", color="black", markersize=14,
                label=f"nominal design ({_nominal_name(run)})")
    arrows = {"minimize": "lower is better", "maximize": "higher is better"}
    ax.set_xlabel(f"{axis_label(x)} ({arrows[objectives[0].direction]})")
    ax.set_ylabel(f"{axis_label(y)} ({arrows[objectives[1].direction]})")
    ax.set_title(f"Design search {run.study_id}")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    return save_figure(fig, path)


def rerun_gap(again: Mapping[str, float], stored: Mapping[str, float],
              metrics: Sequence[str]) -> float:
    """The largest relative difference between re-run and stored objective values
    (relative to the stored value, or absolute where it is 0)."""
    return max(abs(again[m] - stored[m]) / (abs(stored[m]) or 1.0) for m in metrics)


def write_search_report(
    run: SearchRun,
    front: pd.DataFrame | None = None,
    verification: Mapping[int, Mapping[str, float] | None] | None = None,
) -> Path:
    """Write the search report of ``run`` and its Pareto ``front`` (computed when not
    given); ``verification`` maps a front row's sample index to the objective values its
    re-run gave, or None where the re-run failed (:data:`VERIFY_TOLERANCE`). Returns
    ``report.md``."""
    root = run.root
    if run.frame.empty:  # a store that joined a shared study after its budget was spent
        path = root / "report.md"
        path.write_text(
            f"# Design search {run.study_id}\n\n{run.study_file.description}\n\n"
            "**This store ran no trial.** The study's budget was already reached when it "
            f"started: by the other stores sharing the Optuna storage "
            f"`{safe_url(run.storage_url)}`, whose reports cover their trials. Every "
            "trial is in the Optuna study; raise `study.trials` to run more.\n")
        return path
    if front is None:
        front = pareto_front(run.frame, run.study_file)
    objectives = [o.metric for o in run.study_file.objectives]
    factor_columns = [f"cfg.{f.name}" for f in run.factors]
    keep = ["sample_index", "run_id", *factor_columns, *objectives,
            *[m for m in ("cutting_force_peak_n", "blow_energy_j", "a8_m_s2",
                          "time_to_limit_value_h", "regime", "orbit", "overrides")
              if m in front.columns and m not in objectives]]
    table = front[[c for c in keep if c in front.columns]]
    table.to_csv(root / "pareto.csv", index=False)
    table.to_parquet(root / "pareto.parquet", index=False)
    plot = _plot(run, front, root / "pareto.png")
    frame = run.frame
    failed = int((frame["status"] == "failed").sum())
    lines = [
        f"# Design search {run.study_id}", "",
        run.study_file.description, "",
        "**How to read this report.** Each trial is one design (a value of every factor), "
        "run to its steady state. The *Pareto front* holds the feasible designs that no "
        "other feasible design beats in every objective at once: moving along it trades "
        f"one objective for the other. The nominal design: {_nominal_name(run)}.", "",
        "- Objectives: " + "; ".join(
            f"{o.direction} {metric_info(o.metric).label} [{metric_info(o.metric).unit}]"
            for o in run.study_file.objectives),
        "- Constraints: " + ("; ".join(c.text for c in run.study_file.constraints)
                             or "none"),
        f"- Search: {run.study_file.search.sampler}, {len(frame)} trials "
        f"({failed} failed), seed {run.study_file.search.seed}, "
        f"{run.study_file.search.batch} trials per round; Optuna storage "
        f"`{safe_url(run.storage_url)}`",
        "- Factors: " + ", ".join(
            f"{column_label(c)} {fmt_g(f.low)}-{fmt_g(f.high)}"
            for c, f in zip(factor_columns, run.factors, strict=True)), "",
    ]
    if plot is not None:
        lines += [f"![Pareto front]({plot.name})", ""]
    if front.empty:
        lines += ["**No feasible design**: every trial broke a constraint or failed.", ""]
    else:
        nominal = _nominal_row(run)
        header = ["trial", *[column_label(c) for c in factor_columns],
                  *[axis_label(m) for m in objectives], "exposure (A(8))", "re-run check"]
        rows, gaps = [], {}
        for record in front.to_dict("records"):
            verdict = exposure_verdict(record, float(record.get("cfg.exposure.daily_hours",
                                                               math.nan)))
            check = ""
            if verification is not None:
                index = int(record["sample_index"])
                again = verification.get(index)
                if index not in verification:
                    check = "not re-run"
                elif again is None:
                    check = "**re-run failed**"
                else:
                    gap = rerun_gap(again, record, objectives)
                    gaps[index] = gap
                    check = (f"ok ({100 * gap:.3f} %)" if gap <= VERIFY_TOLERANCE
                             else f"**differs by {100 * gap:.2f} %**")
            rows.append([int(record["sample_index"]),
                         *[fmt_g(record[c]) for c in factor_columns],
                         *[fmt_g(record[m]) for m in objectives], verdict, check])
        lines += ["## The Pareto front", "", *md_table(header, rows), ""]
        if nominal is not None and nominal["status"] != "failed":
            lines += [f"Nominal design ({_nominal_name(run)}): " + ", ".join(
                f"{metric_info(m).label} {fmt_g(nominal[m])} {metric_info(m).unit}"
                for m in objectives) + "; " + exposure_verdict(
                nominal.to_dict(), float(nominal.get("cfg.exposure.daily_hours", math.nan))),
                ""]
        if verification is not None:
            good = sum(gap <= VERIFY_TOLERANCE for gap in gaps.values())
            lines += [f"Re-run check: every front design re-simulated from its stored "
                      f"overrides; {good} of {len(verification)} reproduce their objectives "
                      f"within {100 * VERIFY_TOLERANCE:g} %.", ""]
    storage = Path(run.storage_url).name if run.storage_url.startswith("sqlite") else \
        "the Optuna storage"
    lines += ["Files: `pareto.csv` / `pareto.parquet` (the front, with the overrides that "
              "re-run each design), `results.parquet` (every trial), "
              f"`{storage}` (the Optuna study: load it with `optuna.load_study`).", ""]
    path = root / "report.md"
    path.write_text("\n".join(lines))
    return path
