"""Labels and metrics on a tolerance ladder, against the tightest rung.

    python benchmarks/bench_convergence.py                        # 12 points per study file
    python benchmarks/bench_convergence.py --points 2 --studies design_sensitivity   # a quick look
    python benchmarks/bench_convergence.py --rungs 1e-5,1e-7,1e-10 --mean-tolerance 0.05

1. Every shipped study file with factors (``studies/*.yaml``; ``--studies``
   picks some) is loaded with :func:`~hammerstudy.study.study_file.load_study_file`, its
   ``overrides`` composed into a case (``hs.default_case``, as ``prepare_study`` does)
   and its factors made absolute with :func:`~hammerstudy.study.study_file.
   design_factors`; a file that does not load or compose (``chapter4.yaml`` is a table
   of cases, not a design) is skipped with its reason. ``--points`` seeded uniform
   points (log-uniform for log factors) of each are drawn with
   :func:`hammerstudy.study.robustness.random_rows` (``--seed``).
2. Every point runs at every rung of ``--rungs``: ``sim.rtol = r``,
   ``sim.orbit_tolerance = max(100 r, 1e-8)`` (``--orbit-tolerance-per-rtol``,
   ``--orbit-tolerance-floor``; the map's noise scales with rtol: ~1e-4 at 1e-5, ~2e-6
   at 1e-7, ~1e-8 at 1e-9) and ``sim.mean_tolerance`` =
   ``--mean-tolerance``, everything else as configured. The points x rungs run on
   ``--jobs`` loky workers (:func:`hammerstudy.study.runner.run_design`, point-major,
   so that a change of the machine's load hits every rung alike), through the
   module-level :func:`run_point` (it takes the study file's overrides, the factor
   values and the ``sim.*`` values, so it pickles). A run that raises or times out is a
   row with its reason.
3. Each row is compared with the same point at the tightest rung (the smallest rtol)
   by :func:`agreement`: **labels** agree when (regime, orbit) are equal (``periodic``
   and ``neutral`` differ, ``chaotic`` and ``quasi_periodic`` differ); **metrics** (the
   study file's ``outputs``, else a_hw and the cutting-force peak) agree when, for
   every one, ``|delta| <= 0.5 % |ref|`` where both rows are periodic or neutral
   (exact over one period), and ``|delta| <= hypot(ci95, ci95_ref) + 0.5 % |ref|``
   otherwise (long-run means agree within their combined 95 % interval).

Printed per rung: rows, failures, the shares of label and of metric agreement (and, for
information, of label agreement with chaotic = quasi_periodic and with the next tighter
rung), the largest metric difference of the rows periodic and working at both rungs with
the same period, the mean wall time per row (and per orbit label), simulated time and
RHS calls; the shares per study file; then the
**recommended default**: the cheapest rung (fewest RHS calls per row, which do not
depend on the machine's load) with >= 95 % on both shares. Then the rows whose labels
(or period) differ from the tightest rung's, with their factor values, and the rows
whose metrics do not agree. ``--out`` gets one CSV row per point and rung (with the
orbit residual, Floquet modulus, Lyapunov exponent and note of each run).

Nothing is asserted; ``tests/test_convergence_ladder.py`` runs a short version.
"""

from __future__ import annotations

import _common

_common.pin_threads()

import argparse  # noqa: E402
import math  # noqa: E402
import os  # noqa: E402
import platform  # noqa: E402
import time  # noqa: E402
from collections.abc import Mapping, Sequence  # noqa: E402
from pathlib import Path  # noqa: E402

import pandas as pd  # noqa: E402

#: Metrics compared where a study file lists no ``outputs``.
DEFAULT_METRICS = ("handle_acc_hw_rms_m_s2", "cutting_force_peak_n")
#: Orbit labels whose metrics are exact over one period (every ``_ci95`` is 0).
PERIODIC = ("periodic", "neutral")
#: The labels of a stationary motion without a period, told apart by the sign of the
#: largest Lyapunov exponent.
APERIODIC = ("chaotic", "quasi_periodic")
#: Relative metric tolerance (and the slack added to a confidence interval).
REL_TOL = 0.005
#: Share of rows a rung must agree on, labels and metrics, to be recommended.
SHARE_TARGET = 0.95
#: ``sim.orbit_tolerance`` of a rung: this many times its rtol, at least the floor.
ORBIT_TOLERANCE_PER_RTOL = 100.0
ORBIT_TOLERANCE_FLOOR = 1e-8
DEFAULT_RUNGS = "1e-5,1e-6,1e-7,1e-8,1e-10"
DEFAULT_OUT = "benchmarks/results/convergence.csv"
#: Values of every row kept for the CSV (with their ``_ci95``), to tell why a label flips.
DIAGNOSTICS = ("orbit_residual", "max_floquet_modulus", "lyapunov_exponent_1_s")
#: Columns every frame of runs has (NaN in a failed row).
RECORD_COLUMNS = ("status", "error", "kind", "regime", "orbit", "period_revs", "wall_s",
                  "simulated_s", "rhs_calls")
#: Labels counted apart in the wall time per orbit label.
ORBIT_ORDER = ("periodic", "neutral", "unstable", "chaotic", "quasi_periodic",
               "not_converged")


# ------------------------------------------------------------------------------------
# one run
# ------------------------------------------------------------------------------------
def orbit_tolerance_of(rtol: float, per_rtol: float = ORBIT_TOLERANCE_PER_RTOL,
                       floor: float = ORBIT_TOLERANCE_FLOOR) -> float:
    """``sim.orbit_tolerance`` of the rung ``rtol``: ``per_rtol`` rtol (100), at least
    ``floor`` (1e-8)."""
    return max(per_rtol * rtol, floor)


def rung_settings(rtol: float, mean_tolerance: float,
                  per_rtol: float = ORBIT_TOLERANCE_PER_RTOL,
                  floor: float = ORBIT_TOLERANCE_FLOOR) -> dict[str, float]:
    """The ``sim.*`` values of one rung."""
    return {"sim.rtol": float(rtol),
            "sim.orbit_tolerance": orbit_tolerance_of(rtol, per_rtol, floor),
            "sim.mean_tolerance": float(mean_tolerance)}


#: Composed cases by overrides, in each worker (see :func:`worker_function`).
_CASES: dict[tuple[str, ...], object] = {}


def _base_case(overrides: tuple[str, ...]):
    if overrides not in _CASES:
        import hammerstudy as hs

        _CASES[overrides] = hs.default_case(list(overrides))
    return _CASES[overrides]


def run_point(index: int, task: Mapping) -> dict:
    """One point at one rung, in a worker: ``task`` holds the study file's
    ``overrides``, the factor ``values``, the ``settings`` (``sim.*``) and the
    ``metrics`` to return (with their ``_ci95``). Returns scalars only (a result's
    series is not kept)."""
    from hammerstudy.sim.run import simulate_case
    from hammerstudy.study.study_file import typed_row

    case = _base_case(tuple(task["overrides"]))
    run_case = case.with_values({**typed_row(case, dict(task["values"])),
                                 **dict(task["settings"])})
    start = time.perf_counter()
    result = simulate_case(run_case)
    wall = time.perf_counter() - start
    stats = {k: float(v) for k, v in result.stats.items()}
    out = {"regime": result.regime, "orbit": result.orbit,
           "period_revs": int(result.period_revs), "wall_s": wall,
           "simulated_s": stats.get("simulated_s", math.nan),
           "rhs_calls": sum(v for k, v in stats.items() if k.endswith("_rhs_calls")),
           **{f"stat.{k}": v for k, v in stats.items()}}
    for metric in (*task["metrics"], *DIAGNOSTICS):
        out[metric] = float(result.metrics.get(metric, math.nan))
        out[f"{metric}_ci95"] = float(result.metrics.get(f"{metric}_ci95", math.nan))
    out["note"] = str(result.info.get("note") or "")
    return out


# ------------------------------------------------------------------------------------
# agreement with the reference rung
# ------------------------------------------------------------------------------------
def _ok(row: Mapping) -> bool:
    return row.get("status", "ok") == "ok"


def labels_agree(row: Mapping, ref: Mapping, merge_aperiodic: bool = False) -> bool:
    """(regime, orbit) equal; a failed row agrees with nothing. ``merge_aperiodic``
    (for information only) counts ``chaotic`` and ``quasi_periodic`` as one label."""
    if not (_ok(row) and _ok(ref)):
        return False

    def orbit(r):
        o = r["orbit"]
        return "aperiodic" if merge_aperiodic and o in APERIODIC else o

    return row["regime"] == ref["regime"] and orbit(row) == orbit(ref)


def _ci(row: Mapping, metric: str) -> float:
    value = float(row.get(f"{metric}_ci95", 0.0))
    return 0.0 if math.isnan(value) else value


def metric_ratios(row: Mapping, ref: Mapping, metrics: Sequence[str],
                  rel_tol: float = REL_TOL) -> dict[str, float]:
    """``|delta| / allowed`` per metric (<= 1: agrees): allowed ``rel_tol |ref|`` where
    both rows are periodic or neutral, else ``hypot(ci95, ci95_ref) + rel_tol |ref|``.
    A metric missing (NaN) in both rows is left out; in one of them it is ``inf``."""
    periodic = row.get("orbit") in PERIODIC and ref.get("orbit") in PERIODIC
    ratios = {}
    for metric in metrics:
        a, b = float(row.get(metric, math.nan)), float(ref.get(metric, math.nan))
        if math.isnan(a) and math.isnan(b):
            continue
        if math.isnan(a) or math.isnan(b):
            ratios[metric] = math.inf
            continue
        allowed = rel_tol * abs(b)
        if not periodic:
            allowed += math.hypot(_ci(row, metric), _ci(ref, metric))
        delta = abs(a - b)
        ratios[metric] = 0.0 if delta == 0.0 else (delta / allowed if allowed > 0
                                                   else math.inf)
    return ratios


def agreement(row: Mapping, ref: Mapping, metrics: Sequence[str],
              rel_tol: float = REL_TOL) -> dict:
    """How ``row`` compares with the same point at the reference rung ``ref``:
    ``labels`` and ``metrics`` (bool), the metric furthest out (``worst_metric``, its
    ``worst_ratio`` = ``|delta| / allowed``) and the largest relative difference
    ``max_rel_diff`` over ``metrics``. A failed row (``status`` not ``ok``) agrees on
    neither."""
    if not (_ok(row) and _ok(ref)):
        return {"labels": False, "metrics": False, "worst_metric": "",
                "worst_ratio": math.nan, "max_rel_diff": math.nan}
    ratios = metric_ratios(row, ref, metrics, rel_tol)
    worst = max(ratios, key=ratios.get) if ratios else ""
    return {"labels": labels_agree(row, ref),
            "metrics": all(r <= 1.0 for r in ratios.values()),
            "worst_metric": worst, "worst_ratio": ratios.get(worst, 0.0),
            "max_rel_diff": max((_rel_diff(row, ref, m) for m in ratios), default=0.0)}


def _rel_diff(row: Mapping, ref: Mapping, metric: str) -> float:
    a, b = float(row.get(metric, math.nan)), float(ref.get(metric, math.nan))
    if math.isnan(a) or math.isnan(b):
        return math.inf
    if b == 0.0:
        return 0.0 if a == 0.0 else math.inf
    return abs(a / b - 1.0)


def compare(frame: pd.DataFrame, metrics_of: Mapping[str, Sequence[str]],
            rel_tol: float = REL_TOL) -> pd.DataFrame:
    """``frame`` (one row per study, point and rung) with the agreement of every row
    with the same point at the smallest rtol: columns ``ref_status``, ``ref_regime``,
    ``ref_orbit``, ``ref_period_revs``, ``labels_agree``, ``labels_agree_merged``
    (chaotic = quasi_periodic), ``labels_agree_next`` (with the next tighter rung; NaN
    at the tightest), ``metrics_agree``, ``worst_metric``, ``worst_ratio``,
    ``max_rel_diff``."""
    reference = frame["rtol"].min()
    refs = {(r["study"], r["point"]): r for r in frame[frame["rtol"] == reference]
            .to_dict("records")}
    by_rung = {(r["study"], r["point"], r["rtol"]): r for r in frame.to_dict("records")}
    rungs = sorted(frame["rtol"].unique(), reverse=True)
    tighter = dict(zip(rungs[:-1], rungs[1:], strict=True))
    extra = []
    for row in frame.to_dict("records"):
        ref = refs[(row["study"], row["point"])]
        following = by_rung.get((row["study"], row["point"], tighter.get(row["rtol"])))
        found = agreement(row, ref, metrics_of[row["study"]], rel_tol)
        extra.append({"ref_status": ref["status"], "ref_regime": ref.get("regime"),
                      "ref_orbit": ref.get("orbit"),
                      "ref_period_revs": ref.get("period_revs"),
                      "labels_agree": found["labels"],
                      "labels_agree_merged": labels_agree(row, ref, merge_aperiodic=True),
                      "labels_agree_next": (math.nan if following is None
                                            else labels_agree(row, following)),
                      "metrics_agree": found["metrics"],
                      "worst_metric": found["worst_metric"],
                      "worst_ratio": found["worst_ratio"],
                      "max_rel_diff": found["max_rel_diff"]})
    return pd.concat([frame.reset_index(drop=True), pd.DataFrame(extra)], axis=1)


def rung_summary(compared: pd.DataFrame) -> pd.DataFrame:
    """Per rung (rtol): rows (with a successful reference), failures, the shares of
    label and metric agreement (and of label agreement with chaotic = quasi_periodic,
    and with the next tighter rung),
    the largest relative metric difference of the rows periodic and working at both
    rungs with the same period, the rows periodic and working at both with another
    period (and their largest difference), and the mean wall, simulated time and RHS
    calls of its successful rows."""
    out = []
    for rtol, g in compared.groupby("rtol", sort=False):
        counted = g[g["ref_status"] == "ok"]
        ok = g[g["status"] == "ok"]
        both = counted[(counted["status"] == "ok") & counted["orbit"].isin(PERIODIC)
                       & counted["ref_orbit"].isin(PERIODIC)
                       & (counted["regime"] == "working")
                       & (counted["ref_regime"] == "working")]
        other_k = both[both["period_revs"] != both["ref_period_revs"]]
        both = both[both["period_revs"] == both["ref_period_revs"]]
        out.append({
            "rtol": rtol,
            "orbit_tolerance": g["orbit_tolerance"].iloc[0] if "orbit_tolerance" in g
            else math.nan,
            "rows": len(counted),
            "failed": int((g["status"] != "ok").sum()),
            "label_share": counted["labels_agree"].mean() if len(counted) else math.nan,
            "metric_share": counted["metrics_agree"].mean() if len(counted) else math.nan,
            "label_share_merged": counted["labels_agree_merged"].mean() if len(counted)
            else math.nan,
            "label_share_next": pd.to_numeric(g["labels_agree_next"]).mean(),
            "other_period": len(other_k),
            "other_period_max_rel": other_k["max_rel_diff"].max() if len(other_k)
            else math.nan,
            "periodic_working": len(both),
            "periodic_working_max_rel": both["max_rel_diff"].max() if len(both) else math.nan,
            "wall_s": ok["wall_s"].mean(), "simulated_s": ok["simulated_s"].mean(),
            "rhs_calls": ok["rhs_calls"].mean()})
    return pd.DataFrame(out).sort_values("rtol", ascending=False).reset_index(drop=True)


def recommend(summary: pd.DataFrame, target: float = SHARE_TARGET,
              label_column: str = "label_share"):
    """The summary row of the cheapest rung (fewest mean RHS calls) with both shares >=
    ``target``, among the rungs looser than the reference; ``None`` if none is.
    ``label_column="label_share_merged"`` gives the rung the relaxed label rule would
    choose (for information)."""
    reference = summary["rtol"].min()
    fit = summary[(summary["rtol"] > reference) & (summary[label_column] >= target)
                  & (summary["metric_share"] >= target)]
    if fit.empty:
        return None
    return fit.sort_values("rhs_calls").iloc[0]


# ------------------------------------------------------------------------------------
# the study files and the tasks
# ------------------------------------------------------------------------------------
def study_points(names: Sequence[str] | None, points: int, seed: int):
    """``[(name, overrides, factors, metrics, rows)]`` of the study files that load and
    compose, and ``[(name, reason)]`` of those skipped."""
    import hammerstudy as hs
    from hammerstudy.app.compose import config_dirs
    from hammerstudy.study.robustness import random_rows
    from hammerstudy.study.study_file import (
        available_study_files,
        design_factors,
        load_study_file,
    )

    names = list(names) if names else available_study_files()
    studies, skipped = [], []
    for name in names:
        try:
            study_file = load_study_file(name, config_dirs())
            case = hs.default_case(list(study_file.overrides))
            factors = design_factors(study_file, case)
        except ValueError as error:
            skipped.append((name, " ".join(str(error).split())))
            continue
        metrics = tuple(study_file.outputs) or DEFAULT_METRICS
        studies.append((study_file.name, tuple(study_file.overrides), factors, metrics,
                        random_rows(factors, points, seed)))
    return studies, skipped


def worker_function():
    """:func:`run_point` as the workers should get it. Run as a script, this file is
    ``__main__``, whose functions the workers would get as pickled copies (with an
    empty case cache each time): the same function of the module ``bench_convergence``
    (importable, as the script's folder is on ``sys.path``, which loky hands to its
    workers) is pickled by name instead. Imported from a file path (the test), the
    module is not importable by name and is pickled by value."""
    if run_point.__module__ != "__main__":
        return run_point
    import importlib

    return importlib.import_module(Path(__file__).stem).run_point


def ladder_tasks(studies, rungs: Sequence[float], mean_tolerance: float,
                 per_rtol: float = ORBIT_TOLERANCE_PER_RTOL,
                 floor: float = ORBIT_TOLERANCE_FLOOR):
    """``(tasks, keys)``: one :func:`run_point` task per point and rung, point-major,
    and its ``(study, point, rtol)``."""
    tasks, keys = [], []
    for name, overrides, _, metrics, rows in studies:
        for point, values in enumerate(rows):
            for rtol in rungs:
                tasks.append({"overrides": list(overrides), "values": dict(values),
                              "settings": rung_settings(rtol, mean_tolerance, per_rtol,
                                                        floor),
                              "metrics": list(metrics)})
                keys.append((name, point, float(rtol)))
    return tasks, keys


def run_ladder(studies, rungs: Sequence[float], mean_tolerance: float, jobs: int,
               progress: bool = True, per_rtol: float = ORBIT_TOLERANCE_PER_RTOL,
               floor: float = ORBIT_TOLERANCE_FLOOR) -> pd.DataFrame:
    """Every point of ``studies`` at every rung on ``jobs`` workers: one frame row per
    (study, point, rtol), with the factor values as ``x.<key>`` columns."""
    from hammerstudy.study.runner import run_design

    tasks, keys = ladder_tasks(studies, rungs, mean_tolerance, per_rtol, floor)
    records = run_design(tasks, worker_function(), n_jobs=jobs, batch_size=1,
                         progress=progress, desc="convergence")
    values = {(name, point): rows[point] for name, _, _, _, rows in studies
              for point in range(len(rows))}
    out = []
    for record in records:
        name, point, rtol = keys[record["sample_index"]]
        out.append({"study": name, "point": point, "rtol": rtol,
                    "orbit_tolerance": orbit_tolerance_of(rtol, per_rtol, floor),
                    "mean_tolerance": mean_tolerance,
                    **{k: v for k, v in record.items() if k != "sample_index"},
                    **{f"x.{k}": v for k, v in values[(name, point)].items()}})
    frame = pd.DataFrame(out)
    for column in RECORD_COLUMNS:  # present even where every run failed
        if column not in frame:
            frame[column] = math.nan
    return frame


def warm_up(studies, jobs: int) -> None:
    """Load numba's cache in every worker (a nominal-ish point at the default rtol), so
    that no measured row pays for it."""
    from hammerstudy.study.runner import run_design

    name, overrides, _, metrics, rows = studies[0]
    task = {"overrides": list(overrides), "values": dict(rows[0]),
            "settings": {}, "metrics": list(metrics)}
    run_design([task] * (2 * jobs), worker_function(), n_jobs=jobs, batch_size=1,
               progress=False)


# ------------------------------------------------------------------------------------
# printing
# ------------------------------------------------------------------------------------
def _pct(share: float) -> str:
    return "-" if share is None or (isinstance(share, float) and math.isnan(share)) \
        else f"{100.0 * share:.1f}"


def _label(row: Mapping) -> str:
    if row.get("status") != "ok":
        return f"failed ({row.get('kind')})"
    k = f" k={int(row['period_revs'])}" if row["orbit"] in PERIODIC else ""
    return f"{row['regime']}/{row['orbit']}{k}"


def print_summary(summary: pd.DataFrame, compared: pd.DataFrame) -> None:
    reference = summary["rtol"].min()
    rows = []
    for _, s in summary.iterrows():
        mark = " (ref)" if s["rtol"] == reference else ""
        pw = "-" if s["periodic_working"] == 0 else \
            f"{100 * s['periodic_working_max_rel']:.3f} ({int(s['periodic_working'])})"
        ok = "-" if s["other_period"] == 0 else \
            f"{int(s['other_period'])} ({100 * s['other_period_max_rel']:.2f})"
        rows.append([f"{s['rtol']:g}{mark}", f"{s['orbit_tolerance']:g}", f"{int(s['rows'])}",
                     f"{int(s['failed'])}", _pct(s["label_share"]), _pct(s["metric_share"]),
                     _pct(s["label_share_merged"]), _pct(s["label_share_next"]), pw, ok,
                     f"{s['wall_s']:.3f}", f"{s['simulated_s']:.2f}",
                     f"{s['rhs_calls'] / 1e3:.1f}"])
    print("Per rung, against the tightest rung (labels: (regime, orbit) equal; metrics: "
          f"within {100 * REL_TOL:g} % (periodic) or the combined CI + {100 * REL_TOL:g} %)")
    _common.table(["rtol", "orbit tol.", "rows", "failed", "labels %", "metrics %",
                   "labels % (chaotic=qp)", "labels % vs next",
                   "periodic working: max |d| % (rows)",
                   "other k (max |d| %)", "wall s/row", "simulated s", "kRHS/row"], rows)
    print("  rows: points whose reference run succeeded (a failed rung row counts as a "
          "disagreement); labels % (chaotic=qp): the label share with chaotic and "
          "quasi_periodic counted as one, for information; labels % vs next: label share "
          "against the next tighter rung (not the reference); periodic working: rows periodic "
          "(or neutral) and working at both rungs with the same period k, their largest "
          "relative difference over the study's metrics; other k: such rows whose period "
          "differs; wall s/row in the worker, simulated s and kRHS (thousands of RHS calls) "
          "per successful row")

    kinds = [k for k in ORBIT_ORDER if k in set(compared["orbit"].dropna())]
    rows = []
    for rtol in summary["rtol"]:
        g = compared[(compared["rtol"] == rtol) & (compared["status"] == "ok")]
        cells = []
        for kind in kinds:
            h = g[g["orbit"] == kind]
            cells.append("-" if h.empty else f"{h['wall_s'].mean():.3f} ({len(h)})")
        rows.append([f"{rtol:g}", *cells])
    print("\nMean wall s per row by orbit label (rows)")
    _common.table(["rtol", *kinds], rows)


def print_by_study(compared: pd.DataFrame, rungs: Sequence[float]) -> None:
    rows = []
    for name, g in compared.groupby("study", sort=False):
        cells = []
        for rtol in sorted(rungs, reverse=True):
            h = g[(g["rtol"] == rtol) & (g["ref_status"] == "ok")]
            cells.append("-" if h.empty else
                         f"{_pct(h['labels_agree'].mean())}/{_pct(h['metrics_agree'].mean())}")
        rows.append([name, f"{g['point'].nunique()}", *cells])
    print("\nBy study file: labels agree % / metrics agree %")
    _common.table(["study", "points", *(f"{r:g}" for r in sorted(rungs, reverse=True))],
                  rows)


def _factors_text(row: Mapping) -> str:
    return ", ".join(f"{k[2:].split('.', 1)[1]}={v:.4g}" for k, v in row.items()
                     if k.startswith("x.") and isinstance(v, float) and not math.isnan(v))


def print_flips(compared: pd.DataFrame, rungs: Sequence[float], limit: int = 40) -> None:
    """Points whose labels differ at some rung from the tightest rung's."""
    order = sorted(rungs, reverse=True)
    flips = []
    for (name, point), g in compared.groupby(["study", "point"], sort=False):
        same_k = (~g["orbit"].isin(PERIODIC) | (g["period_revs"] == g["ref_period_revs"]))
        if (g["labels_agree"] & same_k).all() or (g["ref_status"] != "ok").all():
            continue
        by = {r["rtol"]: r for r in g.to_dict("records")}
        flips.append((name, point, by))
    print(f"\nPoints whose labels (or period) differ from the tightest rung's at some rung: "
          f"{len(flips)} of {compared.groupby(['study', 'point']).ngroups}")
    for name, point, by in flips[:limit]:
        any_row = next(iter(by.values()))
        print(f"  {name} #{point}: {_factors_text(any_row)}")
        print("    " + "; ".join(f"{r:g}: {_label(by[r])}" for r in order if r in by))
    if len(flips) > limit:
        print(f"  ... {len(flips) - limit} more in the CSV")


def print_metric_misses(compared: pd.DataFrame, limit: int = 40) -> None:
    reference = compared["rtol"].min()
    misses = compared[(compared["rtol"] != reference) & (compared["ref_status"] == "ok")
                      & (compared["status"] == "ok") & ~compared["metrics_agree"]]
    print(f"\nRows whose metrics do not agree with the tightest rung's: {len(misses)}")
    for row in misses.head(limit).to_dict("records"):
        m = row["worst_metric"]
        ref = compared[(compared["study"] == row["study"]) & (compared["point"] == row["point"])
                       & (compared["rtol"] == reference)].iloc[0]
        print(f"  {row['study']} #{row['point']} rtol {row['rtol']:g}: {_label(row)} vs "
              f"{_label(ref)}; {m} {row[m]:.5g} ± {_ci(row, m):.3g} vs {ref[m]:.5g} ± "
              f"{_ci(ref, m):.3g} (|d|/allowed {row['worst_ratio']:.2f})")
    if len(misses) > limit:
        print(f"  ... {len(misses) - limit} more in the CSV")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=12,
                        help="seeded random points per study file (12)")
    parser.add_argument("--rungs", default=DEFAULT_RUNGS,
                        help=f"sim.rtol values, comma-separated ({DEFAULT_RUNGS})")
    parser.add_argument("--mean-tolerance", type=float, default=0.1,
                        help="sim.mean_tolerance of every rung (0.1)")
    parser.add_argument("--orbit-tolerance-per-rtol", type=float,
                        default=ORBIT_TOLERANCE_PER_RTOL,
                        help="sim.orbit_tolerance of a rung = this x its rtol (100) ...")
    parser.add_argument("--orbit-tolerance-floor", type=float, default=ORBIT_TOLERANCE_FLOOR,
                        help="... and at least this (1e-8)")
    parser.add_argument("--studies", default="",
                        help="study files, comma-separated (all shipped ones with factors)")
    parser.add_argument("--jobs", type=int, default=2, help="worker processes (2)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the sample (0)")
    parser.add_argument("--out", default=DEFAULT_OUT, help=f"per-row CSV ({DEFAULT_OUT})")
    args = parser.parse_args()
    rungs = sorted({float(r) for r in args.rungs.split(",") if r.strip()}, reverse=True)
    if len(rungs) < 2:
        parser.error("--rungs: give at least two rtol values")
    names = [n.strip() for n in args.studies.split(",") if n.strip()] or None

    print(f"hammerstudy convergence benchmark: {args.points} points per study file "
          f"(seed {args.seed}), rungs sim.rtol = {', '.join(f'{r:g}' for r in rungs)} "
          f"(sim.orbit_tolerance = max({args.orbit_tolerance_per_rtol:g} rtol, "
          f"{args.orbit_tolerance_floor:g})), sim.mean_tolerance = {args.mean_tolerance:g}, "
          f"{args.jobs} workers")
    for line in _common.machine_lines():
        print("  " + line)
    print(f"  platform.processor() {platform.processor() or '(empty)'!r}, "
          f"os.cpu_count() {os.cpu_count()}")

    studies, skipped = study_points(names, args.points, args.seed)
    for name, reason in skipped:
        print(f"  skipped {name}: {reason}")
    if not studies:
        raise SystemExit("no study file to run")
    for name, overrides, factors, metrics, _ in studies:
        print(f"  {name}: {len(factors)} factors ({', '.join(f.name for f in factors)}); "
              f"metrics {', '.join(metrics)}" + (f"; overrides {list(overrides)}"
                                                 if overrides else ""))
    total = sum(len(s[4]) for s in studies) * len(rungs)
    print(f"  {total} runs ({sum(len(s[4]) for s in studies)} points x {len(rungs)} rungs)\n")

    warm_up(studies, args.jobs)
    start = time.perf_counter()
    frame = run_ladder(studies, rungs, args.mean_tolerance, args.jobs,
                       per_rtol=args.orbit_tolerance_per_rtol,
                       floor=args.orbit_tolerance_floor)
    elapsed = time.perf_counter() - start
    compared = compare(frame, {s[0]: s[3] for s in studies})
    summary = rung_summary(compared)

    failed = compared[compared["status"] != "ok"]
    if len(failed):
        print(f"{len(failed)} of {len(compared)} runs failed:")
        for row in failed.to_dict("records"):
            print(f"  {row['study']} #{row['point']} rtol {row['rtol']:g}: {row['kind']}: "
                  f"{row['error']}")
        print()
    print_summary(summary, compared)
    print_by_study(compared, rungs)
    best = recommend(summary)
    reference = summary["rtol"].min()
    print()
    if best is None:
        loose = summary[summary["rtol"] > reference]
        top = loose.sort_values(["label_share", "rhs_calls"],
                                ascending=[False, True]).iloc[0]
        metric_ok = loose[loose["metric_share"] >= SHARE_TARGET]["rtol"]
        print(f"Recommended default: none: no rung looser than {reference:g} has >= "
              f"{100 * SHARE_TARGET:g} % on both shares (labels at best "
              f"{_pct(top['label_share'])} %, at {top['rtol']:g}; metrics >= "
              f"{100 * SHARE_TARGET:g} % at "
              f"{', '.join(f'{r:g}' for r in metric_ok) or 'no rung'})")
        print(f"  labels against the next tighter rung: {_pct(loose['label_share_next'].min())}"
              f"-{_pct(loose['label_share_next'].max())} %: where neighbouring rungs disagree "
              "as often as the loosest and the tightest do, a tighter rtol does not make the "
              "labels converge")
    else:
        print(f"Recommended default: sim.rtol={best['rtol']:g} "
              f"sim.orbit_tolerance={best['orbit_tolerance']:g} "
              f"(sim.mean_tolerance={args.mean_tolerance:g}): the cheapest rung "
              f"({best['rhs_calls'] / 1e3:.1f} kRHS, {best['wall_s']:.3f} s per row) with "
              f">= {100 * SHARE_TARGET:g} % on both (labels {_pct(best['label_share'])} %, "
              f"metrics {_pct(best['metric_share'])} %) against sim.rtol={reference:g}")
    relaxed = recommend(summary, label_column="label_share_merged")
    if relaxed is not None and (best is None or relaxed["rtol"] != best["rtol"]):
        print(f"  (counting chaotic and quasi_periodic as one label, it would be "
              f"sim.rtol={relaxed['rtol']:g}: labels {_pct(relaxed['label_share_merged'])} "
              f"%, metrics {_pct(relaxed['metric_share'])} %)")
    print_flips(compared, rungs)
    print_metric_misses(compared)

    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    compared.to_csv(out, index=False)
    print(f"\n{len(compared)} rows written to {out}; {elapsed:.0f} s elapsed for the "
          f"ladder on {args.jobs} workers ({elapsed / len(compared):.2f} s per run)")
    print(f"  date {time.strftime('%Y-%m-%d %H:%M:%S %Z')}; load average (1, 5, 15 min) "
          f"at end: {_common.load_average()}")


if __name__ == "__main__":
    main()
