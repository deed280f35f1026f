"""The report of a Sobol' study estimated by a polynomial chaos expansion
(``study.estimator=pce``): per metric its S1 and ST with the bootstrap intervals of the
whole fit, the expansion's corrected leave-one-out error and cross-validated R² beside
them, whether it can be trusted (and if not, the Saltelli ``study.n`` to run instead),
and the conditional indices of the working rows' own expansion.

The numbers come from :func:`hammerstudy.study.chaos_sobol.chaos_sobol`; this module
only writes them (``report.md``, a bar chart per metric, ``sobol_indices.csv``,
``pce_fit.csv``).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..sim.catalogue import metric_info
from ..study.chaos import HYPERBOLIC_Q
from ..study.chaos_sobol import (
    JUMP_CONCENTRATION,
    MAX_JUMP_SHARE,
    MAX_NOT_WORKING_SHARE,
    MIN_CV_R2,
    ChaosSobolIndices,
)
from ..study.design import sobol_block_size
from .common import (
    column_label,
    factor_info,
    factor_lines,
    fmt_num,
    md,
    md_table,
    save_figure,
    unique_slugs,
)
from .exposure import exposure_lines
from .regime_map import regime_map_lines
from .sobol_figures import sobol_bar_figure
from .sobol_verdict import ranked_by_st, short_label_u

__all__ = ["write_pce_sobol_report", "trust_cell", "recommendation"]

TRUSTED = "trusted"
NOT_TRUSTED = "not trusted"


def trust_cell(r: ChaosSobolIndices) -> str:
    """``trusted`` or ``not trusted (<codes>)``."""
    if r.trusted:
        return TRUSTED
    return f"{NOT_TRUSTED} ({', '.join(dict.fromkeys(f.code for f in r.flags))})"


def recommendation(r: ChaosSobolIndices, n_factors: int) -> str:
    """The sentence that says what to run instead of an untrusted expansion."""
    if r.trusted or r.saltelli_n is None:
        return ""
    runs = r.saltelli_n * sobol_block_size(n_factors, False)
    return (f"Run Saltelli's estimator instead: `study=sobol study.estimator=jansen "
            f"study.n={r.saltelli_n}` ({runs} runs), the N at which its intervals would be "
            "about as narrow as a converged verdict asks (estimated on a stand-in of this "
            "metric: the expansion plus its out-of-fold residuals).")


def _interval(value: float, low: float, high: float) -> str:
    return f"{fmt_num(value)} [{fmt_num(low)}, {fmt_num(high)}]"


def _index_rows(r: ChaosSobolIndices, units: Mapping[str, str]) -> list[tuple]:
    rows = []
    bounds = r.bounds
    for rank, (fac, row) in enumerate(ranked_by_st(r.table).iterrows(), start=1):
        b = bounds.loc[fac]
        rows.append((rank, column_label(fac, units.get(fac)), f"`{fac}`",
                     _interval(row["S1"], b["S1_low"], b["S1_high"]),
                     _interval(row["ST"], b["ST_low"], b["ST_high"])))
    return rows


def _fit_line(r: ChaosSobolIndices) -> str:
    e = r.expansion
    if e is None:
        return "No expansion was fitted."
    return (f"Expansion: total degree {e.degree} (hyperbolic q = {e.q:g}), {len(e.coefficients)} "
            f"of {e.candidate_terms} candidate terms kept by LARS, fitted to {r.rows_used} "
            f"rows; corrected leave-one-out error {fmt_num(r.loo_error, 4)} (of the metric's "
            f"variance); {r.cv_folds}-fold cross-validated R² (Q², the whole fit repeated "
            f"without each fold) {fmt_num(r.cv_r2, 3)}.")


def _top(r: ChaosSobolIndices, units: Mapping[str, str], k: int = 3) -> str:
    t = ranked_by_st(r.table)
    t = t[np.isfinite(t["ST"].to_numpy(dtype=float))]
    return ", ".join(f"{short_label_u(f, units)} ({fmt_num(t.loc[f, 'ST'], 2)})"
                     for f in t.index[:k]) or "n/a"


def _long(results: Mapping[str, ChaosSobolIndices], units: Mapping[str, str]) -> pd.DataFrame:
    """One row per metric, rows (``all`` or ``working``) and factor: the Saltelli
    report's columns (``S1, S1_conf, ST, ST_conf``) and each interval's bounds."""
    records = []
    for m, r in results.items():
        for subset, res in (("all", r), ("working", r.conditional)):
            if res is None:
                continue
            for fac, row in ranked_by_st(res.table).iterrows():
                b = res.bounds.loc[fac]
                records.append({"metric": m, "rows": subset, "factor": fac,
                                **{k: float(row[k]) for k in ("S1", "S1_conf", "ST", "ST_conf")},
                                **{k: float(b[k]) for k in ("S1_low", "S1_high", "ST_low",
                                                            "ST_high")},
                                "factor_label": column_label(fac, units.get(fac))})
    return pd.DataFrame(records)


def _fits(results: Mapping[str, ChaosSobolIndices]) -> pd.DataFrame:
    records = []
    for m, r in results.items():
        for subset, res in (("all", r), ("working", r.conditional)):
            if res is None:
                continue
            e = res.expansion
            records.append({
                "metric": m, "rows": subset, "rows_used": res.rows_used,
                "degree": e.degree if e else np.nan,
                "terms": len(e.coefficients) if e else np.nan,
                "candidate_terms": e.candidate_terms if e else np.nan,
                "loo_error": res.loo_error, "cv_r2": res.cv_r2,
                "not_working_share": res.not_working_share, "trusted": res.trusted,
                "flags": "; ".join(f.code for f in res.flags),
                "saltelli_n": res.saltelli_n})
    return pd.DataFrame(records)


def _guide(num_resamples: int, conf_level: float) -> list[str]:
    return [
        "**How to read this report.** The indices come from a sparse polynomial chaos "
        "expansion of each metric (Sudret 2008; Blatman & Sudret 2011): the metric is "
        "fitted, over a scrambled Sobol' sample of the factors, by orthonormal "
        "polynomials of the factors' distributions (Legendre for a uniform factor), the "
        f"candidate terms cut by a hyperbolic truncation (q = {HYPERBOLIC_Q:g}), least-angle "
        "regression (LARS) choosing the terms and the corrected leave-one-out error the "
        "step of its path and the degree. **S1** (first order: the share a factor explains "
        "alone) and **ST** (total: with every interaction) are sums of the squared "
        "coefficients. The brackets are the "
        f"{100 * conf_level:.0f}% percentile interval of a bootstrap of the whole fit "
        f"({num_resamples} refits, LARS included, to the expansion's values plus resampled "
        "out-of-fold residuals). A bootstrap says how much the indices move with the "
        "rows, not how far the expansion is from the model: the **leave-one-out error** "
        "and the **cross-validated R²** (Q²) beside them say that.",
        "",
        f"An expansion is **not trusted** when its cross-validated R² is below {MIN_CV_R2:g} "
        f"(`low-cv-r2`), when more than {100 * MAX_NOT_WORKING_SHARE:.0f} % of the rows are "
        "not in the working cycle (`not-working`: a smooth expansion averages a regime "
        "change away), or when it misses the rows of one regime or orbit (`regime-jump`: "
        f"their residuals hold more than {100 * MAX_JUMP_SHARE:g} % of the metric's "
        f"variance, at least {JUMP_CONCENTRATION:g} times the other rows' per row: a jump it "
        "cannot follow). Then the report says so, names the Saltelli `study.n` that would "
        "answer instead, and gives beside the indices of all rows the **conditional** "
        "indices of an expansion of the working rows alone (the tool in its working "
        "cycle, over the same factor ranges).",
    ]


def write_pce_sobol_report(
    out_dir: Path | str,
    results: Mapping[str, ChaosSobolIndices],
    *,
    title: str,
    study_id: str = "",
    seed: int | None = None,
    n_failed: int = 0,
    factors: Iterable[Any] | None = None,
    extra_lines: Iterable[str] = (),
    frame: pd.DataFrame | None = None,
    description: str = "",
) -> Path:
    """Write ``report.md``, a bar chart per metric, ``sobol_indices.csv`` and
    ``pce_fit.csv`` of a ``study.estimator=pce`` Sobol' study (module docstring);
    ``frame`` (the design's rows) adds the regime map and the exposure section.
    Returns the path of ``report.md``."""
    if not results:
        raise ValueError("write_pce_sobol_report: no results to report")
    for m, r in results.items():
        if not isinstance(r, ChaosSobolIndices):
            raise ValueError(f"results[{m!r}]: expected ChaosSobolIndices, got "
                             f"{type(r).__name__}")
    first = next(iter(results.values()))
    finfo = factor_info(factors)
    units = {d["name"]: d["units"] for d in finfo if d.get("units")}
    factor_names = [d["name"] for d in finfo] or list(first.table.index)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    slugs = unique_slugs(list(results))
    _long(results, units).to_csv(out / "sobol_indices.csv", index=False)
    _fits(results).to_csv(out / "pce_fit.csv", index=False)
    plot_title = {"description": description or title, "study_id": study_id}

    lines = [f"# {title}", ""]
    if description and " ".join(description.split()) not in " ".join(title.split()):
        lines += [" ".join(description.split()), ""]
    untrusted = [m for m, r in results.items() if not r.trusted]
    if untrusted:
        lines += [f"**{len(untrusted)} of {len(results)} metrics' expansions are not trusted** "
                  f"({', '.join(column_label(m) for m in untrusted)}): read their indices "
                  "with the reasons and the recommendation in their sections.", ""]
    else:
        lines += [f"Every metric's expansion passed its checks ({len(results)} metrics).", ""]
    lines += [*_guide(first.num_resamples, first.conf_level), ""]
    head = [
        ("study", f"`{study_id}`" if study_id else "—"),
        ("method", "Sobol' indices from a sparse polynomial chaos expansion "
                   "(`study.estimator=pce`; OpenTURNS FunctionalChaosAlgorithm, LARS, "
                   "corrected leave-one-out)"),
        ("N (rows: scrambled Sobol' points)", str(first.n_base)),
        ("seed", str(seed) if seed is not None else "not recorded"),
        ("runs", str(first.n_rows)),
        ("failed runs", str(n_failed)),
        ("confidence intervals", f"{100 * first.conf_level:.0f}% percentile bootstrap of the "
                                 f"whole fit ({first.num_resamples} refits)"),
    ]
    if frame is not None and "status" in frame.columns:
        weak = int(frame["status"].astype(object).eq("weak-regime").sum())
        head.insert(6, ("runs in weak regimes (in the fit of all rows)", str(weak)))
    lines += md_table(("", ""), head)
    lines += factor_lines(finfo)
    for line in extra_lines:
        lines += ["", line]

    lines += ["", "## Verdicts", ""]
    rows = []
    for m, r in results.items():
        rows.append((column_label(m), f"`{m}`", trust_cell(r), fmt_num(r.cv_r2, 3),
                     fmt_num(r.loo_error, 4), _top(r, units),
                     str(r.saltelli_n) if r.saltelli_n else "—"))
    lines += md_table(("metric", "key", "expansion", "Q² (CV R²)", "LOO error",
                       "top three (ST)", "Saltelli study.n instead"), rows)

    if frame is not None:
        lines += regime_map_lines(out, frame, factor_names, units=units, seed=seed,
                                  conditional=True, **plot_title)
        lines += exposure_lines(frame)

    for m, r in results.items():
        heading = column_label(m)
        info = metric_info(m)
        lines += ["", f"## {heading}", ""]
        if heading != m or info.description:
            lines += [f"`{m}`" + (f": {info.description}." if info.description else ""), ""]
        if r.trusted:
            lines.append("The expansion is **trusted**: it passed every check.")
        else:
            lines.append("**The expansion is not trusted:** "
                         + "; ".join(f.text for f in r.flags) + ".")
            lines += ["", recommendation(r, len(factor_names))]
        lines += ["", _fit_line(r), ""]
        for note in r.notes:
            lines += [f"note: {note}", ""]
        lines += md_table(("rank", "factor", "key", "S1 [CI]", "ST [CI]"), _index_rows(r, units))
        bar = save_figure(sobol_bar_figure(r, m, units=units, **plot_title),
                          out / f"sobol_{slugs[m]}.png")
        lines += ["", f"![{md(heading)}: S1 and ST]({bar.name})"]
        c = r.conditional
        if c is not None:
            state = ("trusted" if c.trusted
                     else "not trusted: " + "; ".join(f.text for f in c.flags))
            lines += ["", "### Conditional indices: the working rows' own expansion", "",
                      f"Over the {c.rows_used} working rows of {r.n_rows} ({state}). "
                      + _fit_line(c), ""]
            lines += md_table(("rank", "factor", "key", "S1 [CI] (working)",
                               "ST [CI] (working)"), _index_rows(c, units))
    lines += ["", "Data: `sobol_indices.csv` (indices, `rows` = all or working), "
                  "`pce_fit.csv` (each expansion's degree, terms, errors and checks)."]
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path
