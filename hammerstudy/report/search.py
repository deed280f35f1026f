"""Report of a ``study=optimize`` search: the Pareto front, the best designs with their
exposure verdicts, and the check that every front design reproduces when re-run.

Writes ``report.md``, ``pareto.csv`` / ``reports/pareto.parquet`` (the front's rows:
factors, objectives, constraints, exposure, overrides that re-run each; the Parquet copy
in ``reports/``, away from the store's row files ``results.parquet`` and ``parts/``, so
that a reader of the rows does not count the front twice) and ``pareto.png`` (the first
two objectives, every trial, the front and the nominal design marked).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import pandas as pd

from ..sim.catalogue import axis_label, metric_info
from ..study.search import SearchRun, pareto_front, safe_url
from ..study.store import REPORTS_DIR
from .common import column_label, fmt_g, fmt_pm, md_table, pyplot, save_figure, short_description
from .exposure import fmt_factor, validation_line, verdict_cell

__all__ = ["write_search_report", "VERIFY_TOLERANCE", "VERIFY_OVERRIDES", "rerun_agrees",
           "within_noise_of", "constraint_margins", "hypervolume_2d", "hypervolume_history",
           "convergence_line"]

#: A front design re-run from its stored overrides at the converged tolerance
#: (:data:`VERIFY_OVERRIDES`) must reproduce its objectives to this, or, where either
#: run is a long-run mean, to within their combined confidence intervals.
VERIFY_TOLERANCE = 0.005
#: The converged tolerance of the re-run check: an independent solution, not the same
#: computation again (which reproduces bit for bit and tells nothing).
VERIFY_OVERRIDES = ("sim.rtol=1e-10", "sim.orbit_tolerance=1e-7")
#: Orbit labels of a row measured as one period (exact metrics, no interval).
PERIODIC_ORBITS = ("periodic", "neutral")


def _ci(record: Mapping, metric: str) -> float:
    value = record.get(f"{metric}_ci95", 0.0)
    try:
        value = float(value)
    except (TypeError, ValueError):
        return 0.0
    return value if math.isfinite(value) else 0.0


def within_noise_of(front: pd.DataFrame, objectives: Sequence) -> dict[int, int]:
    """Front designs that another front design may dominate within the noise: for
    every objective, the other's value is at least as good as this one's once both are
    moved by their 95 % half-widths (``<metric>_ci95``; 0 for a periodic row, so two
    periodic front designs never qualify). Maps the trial to the first such trial."""
    records = front.to_dict("records")
    out: dict[int, int] = {}
    for a in records:
        for b in records:
            if a["sample_index"] == b["sample_index"]:
                continue
            could = True
            for objective in objectives:
                m, sign = objective.metric, 1.0 if objective.direction == "minimize" else -1.0
                best_b = sign * float(b[m]) - _ci(b, m)
                worst_a = sign * float(a[m]) + _ci(a, m)
                if best_b > worst_a:
                    could = False
                    break
            if could and any(_ci(r, o.metric) > 0 for r in (a, b) for o in objectives):
                out[int(a["sample_index"])] = int(b["sample_index"])
                break
    return out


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
    if "orbit" in front.columns:
        moving = front[~front["orbit"].isin(PERIODIC_ORBITS)]
        if not moving.empty:
            ax.errorbar(moving[x], moving[y],
                        xerr=[_ci(r, x) for r in moving.to_dict("records")],
                        yerr=[_ci(r, y) for r in moving.to_dict("records")],
                        fmt="o", mfc="none", mec="black", ecolor="black", markersize=11,
                        label=f"front designs without a period, 95 % intervals "
                              f"({len(moving)})")
    nominal = _nominal_row(run)
    if nominal is not None and nominal["status"] != "failed":
        ax.plot(nominal[x], nominal[y], "*", color="black", markersize=14,
                label=f"nominal design ({_nominal_name(run)})")
    _exposure_limits(ax, run, (x, y))
    arrows = {"minimize": "lower is better", "maximize": "higher is better"}
    ax.set_xlabel(f"{axis_label(x)} ({arrows[objectives[0].direction]})")
    ax.set_ylabel(f"{axis_label(y)} ({arrows[objectives[1].direction]})")
    ax.set_title(_plot_title(run, len(frame), len(front)), fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    return save_figure(fig, path)


def _plot_title(run: SearchRun, trials: int, front: int) -> str:
    """What the Pareto plot shows: the two objectives, the trials and the front, the
    study (and its description, shortened, on a second line)."""
    x, y = (o.metric for o in run.study_file.objectives[:2])
    text = (f"Pareto front of {metric_info(x).label} and {metric_info(y).label}: "
            f"{front} of {trials} trials (study {run.study_id})")
    description = short_description(run.study_file.description)
    return f"{text}\n{description}" if description else text


def constraint_margins(record: Mapping, constraints: Sequence) -> str:
    """Each numeric constraint's slack at a design, in the metric's units (> 0: inside,
    how far from the bound): ``cutting force peak >= 3756: +212 N``."""
    parts = []
    for c in constraints:
        if isinstance(c.right, str):
            continue
        value = record.get(c.left)
        if not isinstance(value, int | float) or not math.isfinite(value):
            parts.append(f"{c.text}: n/a")
            continue
        slack = value - c.right if c.op in (">=", ">") else c.right - value
        unit = metric_info(c.left).unit
        parts.append(f"{c.text}: {slack:+.4g}{' ' + unit if unit else ''}")
    return "; ".join(parts)


def hypervolume_2d(points, reference) -> float:
    """The area dominated by ``points`` (minimised in both coordinates) up to
    ``reference`` (Zitzler & Thiele 1998, the two-objective sweep)."""
    pts = sorted((float(x), float(y)) for x, y in points
                 if x < reference[0] and y < reference[1])
    area, best_y = 0.0, reference[1]
    for x, y in pts:
        if y < best_y:
            area += (reference[0] - x) * (best_y - y)
            best_y = y
    return area


#: The search counts as converged when the front's hypervolume grew by less than this
#: over the last HV_BATCHES rounds of trials.
HV_TOLERANCE = 0.01
HV_BATCHES = 3


def hypervolume_history(run: SearchRun) -> list[tuple[int, float]]:
    """(trials, hypervolume of the feasible front of the first ``trials``) after every
    round of ``search.batch`` trials, for the first two objectives, relative to a
    reference point 10 % beyond the worst feasible values (each objective as minimised,
    scaled by its feasible range)."""
    spec, objectives = run.study_file, run.study_file.objectives
    if len(objectives) < 2 or run.frame.empty:
        return []
    frame = run.frame[run.frame["status"] != "failed"].sort_values("sample_index")
    feasible = frame[[all(c.holds(r) for c in spec.constraints)
                      for r in frame.to_dict("records")]]
    if feasible.empty:
        return []
    signs = [1.0 if o.direction == "minimize" else -1.0 for o in objectives[:2]]
    values = feasible[[o.metric for o in objectives[:2]]].to_numpy(float) * signs
    low, high = values.min(axis=0), values.max(axis=0)
    span = [h - lo if h > lo else 1.0 for lo, h in zip(low, high, strict=True)]
    scaled = (values - low) / span
    reference = (1.1, 1.1)
    index = feasible["sample_index"].to_numpy()
    batch = max(spec.search.batch, 1)
    out = []
    for trials in range(batch, int(frame["sample_index"].max()) + batch + 1, batch):
        out.append((trials, hypervolume_2d(scaled[index < trials], reference)))
    return out


def convergence_line(history: list[tuple[int, float]]) -> str:
    """Whether the search has converged, from the hypervolume over its last rounds."""
    if len(history) <= HV_BATCHES:
        return (f"Convergence: not judged ({len(history)} rounds of trials; the hypervolume "
                f"needs more than {HV_BATCHES}).")
    (_, before), (trials, last) = history[-1 - HV_BATCHES], history[-1]
    growth = (last - before) / last if last > 0 else math.inf
    verdict = ("converged" if growth < HV_TOLERANCE else
               "**not converged: raise study.trials**")
    return (f"Convergence: the front's hypervolume (first two objectives, scaled) grew by "
            f"{100 * growth:.2f} % over the last {HV_BATCHES} rounds of trials (to trial "
            f"{trials}): {verdict} (threshold {100 * HV_TOLERANCE:g} %).")


def _exposure_limits(ax, run: SearchRun, axes_metrics: tuple[str, str]) -> None:
    """The EU action and limit values (2002/44/EC) on an a_hw or A(8) axis, where they
    fall inside it: A(8) directly, a_hw at the study's daily exposure and axis factor
    (A(8) = k a_hw sqrt(T / 8 h), ISO 5349-1 Eq. 2; k = 1 for a store without it)."""
    from ..metrics.exposure import (
        EU_ACTION_VALUE_M_S2,
        EU_LIMIT_VALUE_M_S2,
        REFERENCE_DURATION_H,
    )

    hours = run.frame.get("cfg.exposure.daily_hours")
    hours = float(hours.iloc[0]) if hours is not None and len(hours) else math.nan
    factor = run.frame.get("cfg.exposure.axis_factor")
    factor = float(factor.iloc[0]) if factor is not None and len(factor) else 1.0
    for axis, metric in zip("xy", axes_metrics, strict=True):
        if metric == "a8_m_s2":
            scale = 1.0
        elif metric == "handle_acc_hw_rms_m_s2" and math.isfinite(hours) and hours > 0:
            scale = math.sqrt(REFERENCE_DURATION_H / hours) / factor
        else:
            continue
        low, high = ax.get_xlim() if axis == "x" else ax.get_ylim()
        for value, name, style in ((EU_ACTION_VALUE_M_S2, "EU action value", ":"),
                                   (EU_LIMIT_VALUE_M_S2, "EU limit value", "--")):
            at = value * scale
            if low <= at <= high:
                line = ax.axvline if axis == "x" else ax.axhline
                line(at, color="tab:orange", linestyle=style, linewidth=1.2,
                     label=f"{name} (A(8) {value:g} m/s²" + (
                         f" at {hours:g} h/day, axis factor {fmt_factor(factor)})"
                         if metric != "a8_m_s2" else ")"))


def rerun_gap(again: Mapping[str, float], stored: Mapping[str, float],
              metrics: Sequence[str]) -> float:
    """The largest relative difference between re-run and stored objective values
    (relative to the stored value, or absolute where it is 0)."""
    return max(abs(again[m] - stored[m]) / (abs(stored[m]) or 1.0) for m in metrics)


def rerun_agrees(again: Mapping[str, float], stored: Mapping[str, float],
                 metrics: Sequence[str]) -> bool:
    """Whether the re-run reproduces every objective: within :data:`VERIFY_TOLERANCE`,
    or within the two runs' combined 95 % half-widths where either is a long-run
    mean."""
    for m in metrics:
        allowed = max(VERIFY_TOLERANCE * (abs(stored[m]) or 1.0),
                      math.hypot(_ci(again, m), _ci(stored, m)))
        if not abs(again[m] - stored[m]) <= allowed:
            return False
    return True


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
                          "time_to_limit_value_h", "regime", "orbit", "orbit_borderline",
                          "orbit_evidence", "overrides")
              if m in front.columns and m not in objectives]]
    table = front[[c for c in keep if c in front.columns]]
    table.to_csv(root / "pareto.csv", index=False)
    (root / REPORTS_DIR).mkdir(parents=True, exist_ok=True)
    table.to_parquet(root / REPORTS_DIR / "pareto.parquet", index=False)
    (root / "pareto.parquet").unlink(missing_ok=True)  # where it was before reports/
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
                  *[axis_label(m) for m in objectives], "orbit", "regime",
                  "constraint margins", "exposure verdict (A(8))", "re-run check"]
        rows, gaps, agree = [], {}, {}
        noisy = within_noise_of(front, run.study_file.objectives)
        for record in front.to_dict("records"):
            verdict = verdict_cell(record)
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
                    agree[index] = rerun_agrees(again, record, objectives)
                    check = (f"ok ({100 * gap:.3f} %)" if agree[index]
                             else f"**differs by {100 * gap:.2f} %**")
            orbit = str(record.get("orbit", ""))
            if record.get("orbit_borderline") is True:
                orbit += " (borderline)"
            if int(record["sample_index"]) in noisy:
                orbit += f" (within noise of trial {noisy[int(record['sample_index'])]})"

            def value(m: str, record=record) -> str:
                return fmt_pm(record[m], _ci(record, m))

            rows.append([int(record["sample_index"]),
                         *[fmt_g(record[c]) for c in factor_columns],
                         *[value(m) for m in objectives], orbit,
                         str(record.get("regime", "")),
                         constraint_margins(record, run.study_file.constraints), verdict,
                         check])
        lines += ["## The Pareto front", "", *md_table(header, rows), "",
                  "The exposure verdict of each design: A(8) at its daily hours and axis "
                  "factor (`exposure.daily_hours`, `exposure.axis_factor`), its "
                  "laboratory-scaled reading, and the verdict at the ends of the axis "
                  "factor's range (1.0 to 1.7, ISO 5349-1) where it differs. "
                  + validation_line(), ""]
        if nominal is not None and nominal["status"] != "failed":
            lines += [f"Nominal design ({_nominal_name(run)}): " + ", ".join(
                f"{metric_info(m).label} {fmt_pm(nominal[m], _ci(nominal.to_dict(), m))} "
                f"{metric_info(m).unit}" for m in objectives) + "; "
                + verdict_cell(nominal.to_dict()), ""]
        border = [r for r in front.to_dict("records") if r.get("orbit_borderline") is True]
        if border:
            lines += [f"{len(border)} front design(s) have a borderline orbit label: the "
                      "statistic that decided it lies within its error of a threshold, or "
                      "the search met another attractor (`orbit_evidence` in "
                      "`reports/pareto.parquet`).", ""]
        moving = [r for r in front.to_dict("records")
                  if str(r.get("orbit", "periodic")) not in PERIODIC_ORBITS]
        if moving:
            lines += [f"{len(moving)} front design(s) have no stable period (orbit column): "
                      "their objectives are long-run means, given ± their 95 % half-width, "
                      "and ringed in the plot. A design marked *within noise* could be "
                      "dominated by the trial named once the intervals are taken into "
                      "account: its place on the front is not established.", ""]
        lines += [convergence_line(hypervolume_history(run)), ""]
        if verification is not None:
            good = sum(agree.values())
            lines += [f"Re-run check: every front design re-simulated from its stored "
                      f"overrides at the converged tolerance ({', '.join(VERIFY_OVERRIDES)});"
                      f" {good} of {len(verification)} reproduce their objectives within "
                      f"{100 * VERIFY_TOLERANCE:g} % (periodic) or within the two runs' "
                      "combined 95 % intervals (long-run means).", ""]
    storage = Path(run.storage_url).name if run.storage_url.startswith("sqlite") else \
        "the Optuna storage"
    lines += [f"Files: `pareto.csv` / `{REPORTS_DIR}/pareto.parquet` (the front, with the "
              "overrides that re-run each design), `results.parquet` (every trial), "
              f"`{storage}` (the Optuna study: load it with `optuna.load_study`).", ""]
    path = root / "report.md"
    path.write_text("\n".join(lines))
    return path
