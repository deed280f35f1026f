"""What the live dashboard shows of a study, as plain JSON-ready dicts: recomputed from
the rows stored so far, with the report layer's own analyses, so a panel means what the
study's ``report.md`` means.

* :func:`overview` (every store, cheap: each poll): the kind, description, rows stored
  of planned, failures, the state with rate and ETA (:mod:`hammerstudy.study.watch`),
  the share of each regime and orbit label with its Wilson interval
  (:func:`~hammerstudy.study.uncertainty_analysis.category_probabilities`), the
  borderline orbits when the rows carry ``orbit_borderline``, and one line per file
  that could not be read.
* :func:`analyses` (costly: the app calls it rarely, see ``app/dashboard.py``): the
  panels of the study's kind, :data:`ANALYSES` — for ``sobol`` the indices with their
  bootstrap CIs over the complete Saltelli blocks stored
  (:func:`~hammerstudy.study.sensitivity.analyze_sobol`, the table of
  ``sobol_indices.csv``) with each metric's verdict
  (:func:`~hammerstudy.report.sobol_verdict.sobol_verdict`), for ``morris`` the
  screening over the complete trajectories, for ``optimize`` the Pareto front
  (:func:`~hammerstudy.study.search.pareto_front`) with the designs another may
  dominate within the noise, for ``uncertainty`` the probabilities of exceeding the EU
  values (:func:`~hammerstudy.study.uncertainty_analysis.exceedance`), for ``compare``
  those of each variant and the paired differences of every two
  (:func:`comparison_panel`); and for every
  store with factors the regime map (the two factors that separate the working runs
  best, :func:`~hammerstudy.study.given_data.regime_sensitivity`).
* :func:`rows_page`: the rows table, filtered, sorted and cut into pages on the server
  (a study of 10 000 rows is not sent to the browser whole).

A new kind of study adds one entry to :data:`ANALYSES`; the generic panels (progress,
shares, regime map, rows) need nothing. Nothing here writes a file.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
import pandas as pd

from ..sim.catalogue import metric_info
from ..study.store import STATUSES
from ..study.watch import StoreSnapshot, StudyPlan, StudyProgress
from .common import (
    MARKED_ORBITS,
    ORBIT_STYLE,
    REGIME_STYLE,
    borderline_mask,
    column_label,
    labels_of,
    orbit_name,
    regime_style,
    working_mask,
)

__all__ = ["overview", "analyses", "rows_page", "live_columns", "ANALYSES", "BORDERLINE",
           "EVIDENCE",
           "jsonable", "css_colour", "ROW_PAGE", "KEY_METRICS", "MAP_ROWS",
           "VARIANT"]

#: The row columns of the orbit check's borderline verdict and its evidence (core columns
#: of the store since the sim layer gives them; older stores have neither, and every
#: panel works without).
BORDERLINE = "orbit_borderline"
EVIDENCE = "orbit_evidence"
#: Rows per page of the rows table.
ROW_PAGE = 50
#: The metrics the rows table shows, when the rows have them.
KEY_METRICS = ("handle_acc_hw_rms_m_s2", "a8_m_s2", "blow_energy_j", "cutting_force_peak_n",
               "p_uc_max_pa")
#: At most this many points on the regime map (a random, seeded choice beyond it).
MAP_ROWS = 5000


def jsonable(value: Any) -> Any:
    """``value`` with NaN/inf as None, numpy scalars as Python ones, timestamps as ISO
    text: what ``json.dumps`` writes as valid JSON."""
    if isinstance(value, Mapping):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [jsonable(v) for v in value]
    if value is None or value is pd.NA or value is pd.NaT:
        return None
    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        number = float(value)
        return number if math.isfinite(number) else None
    if isinstance(value, pd.Timestamp):
        return value.isoformat()
    if hasattr(value, "isoformat"):
        return value.isoformat()
    return value if isinstance(value, str) else str(value)


def css_colour(colour: str) -> str:
    """A matplotlib colour of the report layer's styles (``tab:blue``, ``0.5``) as CSS."""
    from matplotlib.colors import to_hex

    return to_hex(colour)


# --------------------------------------------------------------------------- overview


def _shares(frame: pd.DataFrame, column: str, conf_level: float) -> list[dict]:
    from ..study.uncertainty_analysis import category_probabilities

    if frame.empty or column not in frame.columns:
        return []
    table = category_probabilities(labels_of(frame, column).tolist(), conf_level)
    out = []
    for label, row in table.iterrows():
        if column == "regime":
            colour, _, name = regime_style(label)
        else:
            colour = ORBIT_STYLE.get(str(label), ("tab:blue" if label == "periodic" else "0.5",))[0]
            name = orbit_name(label)
        out.append({"label": str(label), "name": name, "rows": int(row["rows"]),
                    "p": row["p"], "low": row["low"], "high": row["high"],
                    "colour": css_colour(colour)})
    return out


def _borderline(frame: pd.DataFrame) -> dict | None:
    if BORDERLINE not in frame.columns:
        return None
    marked = borderline_mask(frame)
    return {"rows": int(marked.sum()), "of": len(frame),
            "by_orbit": {str(k): int(v) for k, v in
                         labels_of(frame[marked], "orbit").value_counts().items()}}


def overview(path: str, kind_of_store: str, snapshot: StoreSnapshot, plan: StudyPlan,
             progress: StudyProgress, *, shares: bool = True) -> dict:
    """The cheap part of a study page, and without the ``shares`` of each label a line
    of the store list."""
    frame = snapshot.frame
    conf = float(plan.settings.get("conf_level", 0.95) or 0.95)
    counts = frame["status"].value_counts().to_dict() if len(frame) else {}
    study_ids = sorted({str(s) for s in frame["study_id"].dropna()}) if len(frame) else []
    return jsonable({
        "path": path,
        "store_kind": kind_of_store,
        "kind": plan.kind or kind_of_store,
        "study_ids": study_ids,
        "description": plan.description,
        "note": plan.note,
        "stored": progress.stored,
        "planned": progress.planned,
        "failed": progress.failed,
        "statuses": {s: int(counts.get(s, 0)) for s in STATUSES},
        "state": progress.state,
        "started": progress.started,
        "last_row": progress.last_row,
        "rate_per_s": progress.rate_per_s,
        "eta_s": progress.eta_s,
        "problems": snapshot.problems,
        "files": snapshot.files,
        "git_revision": snapshot.provenance.get("git_revision"),
        "version": snapshot.provenance.get("version"),
        "regimes": _shares(frame, "regime", conf) if shares else None,
        "orbits": _shares(frame, "orbit", conf) if shares else None,
        "borderline": _borderline(frame),
        "conf_level": conf,
    })


def live_columns(plan: StudyPlan) -> Callable[[str], bool] | None:
    """The columns the study page needs of every row, when the plan tells: the labels,
    the group choices, the factors, the rows table's metrics and those the kind's
    analysis reads (its outputs, A(8), the objectives and constraints), each with its
    ``_ci95``. None (every column) without factors: a sweep's rows table shows the
    config values that vary, which only all of them tell. A run's page reads its row
    whole (:meth:`~hammerstudy.study.watch.LiveStore.full_rows`)."""
    if not plan.factors:
        return None
    from .design import DEFAULT_OUTPUT, EXTRA_OUTPUTS
    from .uncertainty import EXPOSURE_METRIC

    metrics = {*KEY_METRICS, DEFAULT_OUTPUT, *EXTRA_OUTPUTS, EXPOSURE_METRIC}
    study_file = plan.study_file
    if study_file is not None:
        metrics.update(study_file.outputs)
        metrics.update(o.metric for o in study_file.objectives)
        metrics.update(c.left for c in study_file.constraints)
    metrics |= {f"{m}_ci95" for m in metrics}
    keep = {f"cfg.{f}" for f in plan.factors} | metrics | {BORDERLINE, EVIDENCE, "variant"}

    def wanted(name: str) -> bool:
        return name in keep or name.startswith("group.")

    return wanted


# --------------------------------------------------------------------------- analyses


#: A column that splits a store's rows into variants, each with its own sample indices
#: (a comparison study's ``variant``).
VARIANT = "variant"


def _ordered(frame: pd.DataFrame) -> pd.DataFrame:
    """The rows in design order, one per sample (per variant and sample, when the rows
    carry :data:`VARIANT`)."""
    key = [VARIANT, "sample_index"] if VARIANT in frame.columns else ["sample_index"]
    return frame.sort_values(key, kind="stable").drop_duplicates(key, keep="last")


def _complete_blocks(frame: pd.DataFrame, block: int, planned: int | None) -> pd.DataFrame:
    """The rows of the design blocks (Saltelli blocks, Morris trajectories) stored whole,
    in design order."""
    rows = _ordered(frame)
    if planned is not None:
        rows = rows[rows["sample_index"] < planned]
    index = rows["sample_index"].to_numpy(dtype=int)
    sizes = pd.Series(index // block).value_counts()
    whole = set(sizes[sizes == block].index)
    return rows[np.isin(index // block, list(whole))]


def _outputs(plan: StudyPlan, frame: pd.DataFrame) -> list[str]:
    from .design import DEFAULT_OUTPUT, EXTRA_OUTPUTS

    outputs = list(plan.study_file.outputs) if plan.study_file is not None else []
    outputs = outputs or [DEFAULT_OUTPUT]
    outputs += [m for m in EXTRA_OUTPUTS if m not in outputs and m in frame.columns]
    return [m for m in outputs if m in frame.columns]


def _factor_units(plan: StudyPlan) -> dict[str, str]:
    from .common import column_info

    return {f: column_info(f).unit for f in plan.factors}


def _problem(plan: StudyPlan, **extra: Any) -> dict[str, Any]:
    k = len(plan.factors)
    return {"num_vars": k, "names": list(plan.factors), "bounds": [[0.0, 1.0]] * k, **extra}


def sobol_panel(frame: pd.DataFrame, plan: StudyPlan) -> dict | None:
    """Sobol' indices over the complete Saltelli blocks stored so far, per metric with its
    verdict; the rows are those of ``sobol_indices.csv``."""
    from ..study.sensitivity import analyze_sobol
    from .sobol import _sobol_long
    from .sobol_verdict import sobol_verdict

    if not plan.factors or not plan.block:
        return None
    s = plan.settings
    second = bool(s.get("second_order", False))
    rows = _complete_blocks(frame, plan.block, plan.planned)
    n_blocks = len(rows) // plan.block
    out: dict[str, Any] = {"kind": "sobol", "blocks": n_blocks,
                           "planned_blocks": (plan.planned or 0) // plan.block,
                           "metrics": [], "table": [], "skipped": []}
    if n_blocks < 2:
        out["wait"] = f"{n_blocks} of the Saltelli blocks of {plan.block} rows complete: " \
                      "the indices need 2"
        return out
    units = _factor_units(plan)
    results = {}
    for metric in _outputs(plan, rows):
        values = rows[metric].to_numpy(dtype=float)
        blocks = values.reshape(n_blocks, plan.block)
        whole = np.isfinite(blocks).all(axis=1)
        if whole.sum() < 2:
            out["skipped"].append(f"{metric}: fewer than 2 blocks without a failed row")
            continue
        try:
            results.update(analyze_sobol(
                _problem(plan, calc_second_order=second), {metric: blocks[whole].ravel()},
                num_resamples=int(s.get("num_resamples", 1000)),
                conf_level=float(s.get("conf_level", 0.95)), seed=s.get("seed", 0)))
        except ValueError as error:
            out["skipped"].append(f"{metric}: {str(error).splitlines()[0]}")
            continue
        if not whole.all():
            out["skipped"].append(f"{metric}: {int((~whole).sum())} blocks with a failed "
                                  "row left out")
    if results:
        long = _sobol_long(results, units)
        out["table"] = long.to_dict("records")
        for metric, r in results.items():
            verdict = sobol_verdict(r, None, units=units)
            out["metrics"].append({"metric": metric, "label": metric_info(metric).axis_label,
                                   "n_base": r.n_base, "converged": verdict.converged,
                                   "suggested_n": verdict.suggested_n,
                                   "max_half_width": verdict.max_half_width,
                                   "reasons": list(verdict.reasons)})
    return out


def morris_panel(frame: pd.DataFrame, plan: StudyPlan) -> dict | None:
    """Morris screening over the complete trajectories stored so far."""
    from ..study.sensitivity import analyze_morris

    if not plan.factors or not plan.block:
        return None
    s = plan.settings
    rows = _complete_blocks(frame, plan.block, plan.planned)
    n = len(rows) // plan.block
    out: dict[str, Any] = {"kind": "morris", "trajectories": n,
                           "planned_trajectories": (plan.planned or 0) // plan.block,
                           "metrics": [], "table": [], "skipped": []}
    if n < 2:
        out["wait"] = f"{n} complete trajectories: the screening needs 2"
        return out
    samples = rows[[f"cfg.{f}" for f in plan.factors]].to_numpy(dtype=float)
    for metric in _outputs(plan, rows):
        values = rows[metric].to_numpy(dtype=float)
        if not np.isfinite(values).all():
            out["skipped"].append(f"{metric}: a failed row in the trajectories")
            continue
        table = analyze_morris(_problem(plan, levels=int(s.get("levels", 4))), samples,
                               {metric: values}, num_resamples=int(s.get("num_resamples", 1000)),
                               conf_level=float(s.get("conf_level", 0.95)),
                               seed=s.get("seed", 0))[metric]
        out["metrics"].append({"metric": metric, "label": metric_info(metric).axis_label})
        for factor, r in table.iterrows():
            out["table"].append({"metric": metric, "factor": factor,
                                 "factor_label": column_label(factor), **r.to_dict()})
    return out


def pareto_panel(frame: pd.DataFrame, plan: StudyPlan) -> dict | None:
    """Every trial on the first two objectives, the Pareto front of those stored so
    far, and the front designs another may dominate within the noise."""
    from ..study.search import pareto_front
    from .search import within_noise_of

    study_file = plan.study_file
    if study_file is None or len(study_file.objectives) < 1 or frame.empty:
        return None
    objectives = list(study_file.objectives)
    metrics = [o.metric for o in objectives]
    if any(m not in frame.columns for m in metrics):
        return {"kind": "pareto", "wait": "no trial has every objective yet"}
    front = pareto_front(frame, study_file)
    noisy = within_noise_of(front, objectives) if len(front) else {}
    ran = frame[frame["status"] != "failed"]

    def points(rows: pd.DataFrame) -> list[dict]:
        cols = ["sample_index", "run_id", *metrics,
                *[f"{m}_ci95" for m in metrics if f"{m}_ci95" in rows.columns]]
        return rows[cols].to_dict("records")

    return {"kind": "pareto", "objectives": [
                {"metric": o.metric, "direction": o.direction,
                 "label": metric_info(o.metric).axis_label} for o in objectives],
            "trials": points(ran), "front": points(front),
            "within_noise": {str(k): v for k, v in noisy.items()}}


def exceedance_panel(frame: pd.DataFrame, plan: StudyPlan) -> dict | None:
    """P(A(8) > the EU action and limit values) over the rows stored so far, with
    Wilson intervals and the bounds when undecided rows could go either way."""
    from ..study.uncertainty_analysis import exceedance
    from .uncertainty import EXPOSURE_METRIC, THRESHOLDS

    if EXPOSURE_METRIC not in frame.columns or frame.empty:
        return None
    conf = float(plan.settings.get("conf_level", 0.95) or 0.95)
    rows = _ordered(frame)
    groups = ([(str(v), g) for v, g in rows.groupby(VARIANT, sort=True)]
              if VARIANT in rows.columns else [("", rows)])
    events = []
    for variant, group in groups:
        ok = group["status"].ne("failed").to_numpy()
        a8 = np.where(ok, group[EXPOSURE_METRIC].to_numpy(dtype=float), np.nan)
        ci_col = f"{EXPOSURE_METRIC}_ci95"
        ci = group[ci_col].to_numpy(dtype=float) if ci_col in group.columns else None
        for name, threshold in THRESHOLDS.items():
            e = exceedance(a8, ci, threshold, conf_level=conf)
            events.append({"variant": variant,
                           "event": f"A(8) > {threshold:g} m/s² (EU {name})",
                           "threshold": threshold, "exceeding": e.exceeding, "ran": e.ran,
                           "total": e.total, "p": e.p, "low": e.low, "high": e.high,
                           "undecided": e.undecided, "bound_low": e.bound_low,
                           "bound_high": e.bound_high, "rows_needed": e.rows_needed})
    return {"kind": "exceedance", "conf_level": conf, "events": events,
            "by_variant": VARIANT in rows.columns}


def _variant_names(frame: pd.DataFrame, plan: StudyPlan) -> list[str]:
    """The variants in the study file's order (else in the rows' order)."""
    own = getattr(plan.study_file, "own", None) or {}
    named = [v.name for v in own.get("variants", ())]
    seen = [str(v) for v in dict.fromkeys(frame[VARIANT].dropna())]
    return [v for v in named if v in seen] + [v for v in seen if v not in named]


def _interval(d: Any) -> dict[str, float]:
    return {"estimate": d.estimate, "low": d.low, "high": d.high}


def comparison_panel(frame: pd.DataFrame, plan: StudyPlan) -> dict | None:
    """The paired differences of a comparison study over the pairs stored so far (the
    report's, :func:`~hammerstudy.report.compare.pair_differences`): per two variants
    and metric the paired mean difference beside the one two separate studies would
    give and the share of samples where the later variant gives less; per EU value the
    paired difference of the exceedance probabilities beside the unpaired one."""
    from ..study.compare import variant_values
    from ..study.comparison_analysis import (
        independent_proportion_difference,
        paired_proportion_difference,
    )
    from .compare import pair_differences
    from .uncertainty import EXPOSURE_METRIC, THRESHOLDS

    if VARIANT not in frame.columns or frame.empty:
        return None
    rows = _ordered(frame)
    names = _variant_names(rows, plan)
    if len(names) < 2:
        return None
    conf = float(plan.settings.get("conf_level", 0.95) or 0.95)
    n = int(rows["sample_index"].max()) + 1
    metrics = list(dict.fromkeys([EXPOSURE_METRIC, *_outputs(plan, rows)]))
    metrics = [m for m in metrics if m in rows.columns]
    values = {m: variant_values(rows, n, names, m) for m in metrics}
    differences, events = [], []
    for i, j in itertools.combinations(range(len(names)), 2):
        for m in metrics:
            item = pair_differences(values[m], names[i], names[j], m, conf)
            less = item["less"]
            differences.append({
                "reference": names[i], "other": names[j], "metric": m,
                "label": column_label(m), "pairs": item["pairs"],
                "paired": _interval(item["paired"]), "unpaired": _interval(item["unpaired"]),
                "share_less": {"p": less.p, "low": less.low, "high": less.high,
                               "ties": less.ties}})
        if EXPOSURE_METRIC in values:
            a, b = values[EXPOSURE_METRIC][names[i]], values[EXPOSURE_METRIC][names[j]]
            for name, t in THRESHOLDS.items():
                p = paired_proportion_difference(a, b, t, conf)
                events.append({"reference": names[i], "other": names[j],
                               "event": f"A(8) > {t:g} m/s² (EU {name})", "pairs": p.rows,
                               "paired": _interval(p),
                               "unpaired": _interval(independent_proportion_difference(
                                   a, b, t, conf))})
    return {"kind": "comparison", "conf_level": conf, "variants": names,
            "differences": differences, "events": events}


def regime_map_panel(frame: pd.DataFrame, plan: StudyPlan) -> dict | None:
    """The runs over the two factors that separate the working runs from the others
    best (the KS distances of the report's regime sensitivity), coloured by regime,
    the runs without a period and the borderline orbits marked."""
    from ..study.given_data import regime_sensitivity

    factors = [f for f in plan.factors if f"cfg.{f}" in frame.columns]
    if len(factors) < 2 or frame.empty:
        return None
    ran = frame["status"].ne("failed").to_numpy(dtype=bool)
    working = working_mask(frame).to_numpy(dtype=bool)
    X = frame[[f"cfg.{f}" for f in factors]].to_numpy(dtype=float)
    top = factors[:2]
    ranked = None
    if (working & ran).sum() >= 2 and (~working & ran).sum() >= 2:
        rs = regime_sensitivity(X, working, names=factors, valid=ran, num_permutations=0)
        ranked = [{"factor": f, "ks": r["ks"]} for f, r in rs.iterrows()]
        top = [f for f in rs.index if np.isfinite(rs.loc[f, "ks"])][:2] or top
    rows = frame
    if len(rows) > MAP_ROWS:
        rows = rows.sample(MAP_ROWS, random_state=0)
    regimes = labels_of(rows, "regime")
    orbits = labels_of(rows, "orbit")
    borderline = borderline_mask(rows) if BORDERLINE in rows else None
    return {"kind": "regime_map",
            "x": {"factor": top[0], "label": column_label(top[0])},
            "y": {"factor": top[1], "label": column_label(top[1])},
            "ranked": ranked, "shown": len(rows), "of": len(frame),
            "points": {"x": rows[f"cfg.{top[0]}"].tolist(), "y": rows[f"cfg.{top[1]}"].tolist(),
                       "regime": regimes.tolist(), "orbit": orbits.tolist(),
                       "run_id": rows["run_id"].tolist(),
                       "borderline": borderline.tolist() if borderline is not None else None},
            "regime_colours": {k: css_colour(v[0]) for k, v in REGIME_STYLE.items()},
            "orbit_colours": {k: css_colour(ORBIT_STYLE[k][0]) for k in MARKED_ORBITS}}


#: The panels of each kind of study, besides the generic ones. A new kind adds its entry.
ANALYSES: dict[str, tuple[Callable[[pd.DataFrame, StudyPlan], dict | None], ...]] = {
    "sobol": (sobol_panel,),
    "morris": (morris_panel,),
    "optimize": (pareto_panel,),
    "uncertainty": (exceedance_panel,),
    # rows with ``variant`` and ``sample_index``: the probabilities of each variant, and
    # the paired differences of every two
    "compare": (exceedance_panel, comparison_panel),
}


def analyses(snapshot: StoreSnapshot, plan: StudyPlan) -> dict:
    """The costly panels of a study page: its kind's (:data:`ANALYSES`) and the regime
    map; a panel that fails says why in one line instead of failing the page."""
    frame = snapshot.frame
    panels = []
    for make in (*ANALYSES.get(plan.kind, ()), regime_map_panel):
        try:
            panel = make(frame, plan)
        except (ValueError, KeyError, TypeError, ZeroDivisionError) as error:
            panel = {"kind": make.__name__.removesuffix("_panel"),
                     "error": str(error).splitlines()[0] if str(error) else type(error).__name__}
        if panel is not None:
            panels.append(panel)
    return jsonable({"rows": len(frame), "panels": panels})


# --------------------------------------------------------------------------- rows


def row_columns(frame: pd.DataFrame, plan: StudyPlan) -> list[str]:
    """The columns of the rows table: labels, the factors (else the config values that
    vary, at most six), the key metrics, the run id."""
    head = [c for c in ("sample_index", VARIANT, "status", "regime", "orbit", BORDERLINE)
            if c in frame.columns]
    factors = [f"cfg.{f}" for f in plan.factors if f"cfg.{f}" in frame.columns]
    if not factors and len(frame) > 1:
        varying = [c for c in frame.columns if c.startswith("cfg.")
                   and frame[c].astype(object).nunique(dropna=True) > 1]
        factors = varying[:6]
    metrics = [m for m in KEY_METRICS if m in frame.columns]
    return [*head, *factors, *metrics, "wall_time_s", "run_id", "error"]


def rows_page(snapshot: StoreSnapshot, plan: StudyPlan, *, sort: str = "sample_index",
              descending: bool = False, filters: Mapping[str, str] | None = None,
              page: int = 0, size: int = ROW_PAGE) -> dict:
    """One page of the rows table: ``filters`` keeps the rows whose column equals the
    value (``status``, ``regime``, ``orbit``, ``variant``) or whose run id starts with
    ``run_id``; ``sort`` is one of the table's columns. Unknown columns are ignored (the
    query comes from a browser)."""
    frame = snapshot.frame
    columns = row_columns(frame, plan)
    view = frame
    for key, value in (filters or {}).items():
        if not value or key not in view.columns:
            continue
        if key == "run_id":
            view = view[view["run_id"].astype(str).str.startswith(value.lower())]
        elif key in ("status", "regime", "orbit", "variant", BORDERLINE):
            view = view[labels_of(view, key).astype(str) == value] if key in (
                "regime", "orbit") else view[view[key].astype(str) == value]
    if sort in columns:
        view = view.sort_values(sort, ascending=not descending, kind="stable",
                                na_position="last")
    size = max(1, min(int(size), 500))
    pages = max(1, math.ceil(len(view) / size))
    page = min(max(0, int(page)), pages - 1)
    cut = view.iloc[page * size:(page + 1) * size]
    header = []
    for c in columns:
        if c.startswith("cfg."):
            header.append({"column": c, "label": column_label(c[4:])})
        elif c in KEY_METRICS:
            header.append({"column": c, "label": metric_info(c).axis_label})
        else:
            header.append({"column": c, "label": c.replace("_", " ")})
    return jsonable({"columns": header, "rows": cut[columns].to_dict("records"),
                     "total": len(view), "of": len(frame), "page": page, "pages": pages,
                     "sort": sort if sort in columns else None, "descending": descending})
