"""Markdown + PNG report of a Sobol' study: :func:`write_sobol_report`.

``report.md`` starts with a "how to read this report" paragraph, a header (study id,
``N`` base samples, seed, number of runs, failed-run count, imputation notes, the
factors with their words, symbols, units and ranges) and a verdict table (one line per
metric: converged, or "not converged: raise study.n to about X"). Every flag and mark
the report uses (the verdicts, ``†``, *CI includes 0*, *noisy*, PAWN's *noise level*,
...; :data:`~hammerstudy.report.sobol_verdict.FLAG_MEANINGS`) is explained once, in a
"Legend:" list under the first table that shows it; flags the report does not use are
not listed. Then, when the design's rows are given (``frame``), a **regime map** (share
of each regime and orbit, the factors that decide whether a run reaches the working
cycle, a scatter over the two strongest) and the **exposure** (A(8) and the EU verdict
classes). Per output metric:

* the verdict: an index outside [−0.05, 1.05], a CI half-width above 0.1 or an ``ST``
  still moving by more than its CI over ``N = 2^k`` (convergence curves) make the
  metric *not converged*, with the ``N`` at which the largest half-width would fall
  to 0.1 (:func:`~hammerstudy.study.sensitivity.suggest_n`, the ``1/√N`` scaling);
* a table ranked by ``ST`` with ``S1 ± CI`` and ``ST ± CI`` (``±`` is the half-width
  of the bootstrap confidence interval) and the flags of each factor. Estimates
  outside [0, 1] — sampling error around a true index in [0, 1] — are shown clipped
  to [0, 1] with a ``†`` footnote giving the raw value, and the bar chart clips them
  the same way; the CSV keeps the raw values;
* the interaction share ``1 − ΣS1`` (``S1`` clipped at 0) and a "most influential"
  line;
* with the rows, the **noise share** (:func:`~hammerstudy.report.noise.noise_share`):
  the part of the metric's variance that is measurement noise of the non-periodic rows
  (their ``<metric>_ci95``), which the estimators attribute to the factors and their
  interactions; in the verdict table (a percentage, *noisy* above 5 %, explained under
  the table) and in the metric's section;
* ``sobol_<metric>.png`` (S1 and ST bars with CI error bars), ``s2_<metric>.png``
  (second-order heatmap, when sampled) and ``convergence_<metric>.png`` (ST against
  N for the leading factors with CI bands, and the CI half-width against N with its
  ``1/√N`` extrapolation, when a convergence frame is given);
* the **conditional sensitivity** of the metric over the working rows only: the
  given-data PAWN index (:func:`~hammerstudy.study.given_data.analyze_pawn`) with
  its CI and noise level, beside the Saltelli ``ST`` of all rows. The method is
  explained once, in the first metric's conditional section; the others give their
  runs and noise level only.

Every plot is titled with the study's ``description`` (one line of at most 80
characters, :func:`~hammerstudy.report.common.short_description`; the report's
``title`` without one), the study id in small type below it, and shows Pa in kPa and
m in mm without offset text on its axes (:func:`~hammerstudy.report.common.plain_axes`).

``sobol_indices.csv`` is the long table ``metric, factor, S1, S1_conf, ST, ST_conf,
flags, factor_label`` (raw values; ``flags`` is a ``;``-separated list of
``S1_ci_includes_0``, ``S1_negative``, ``S1_out_of_range``, ``S1_wide_ci``,
``ST_ci_includes_0``, ...), ``sobol_verdicts.csv`` holds ``metric, converged,
suggested_n, max_half_width, reasons, noise_share, noisy, rows_with_ci`` (the share as
a fraction; NaN without the rows), ``sobol_s2.csv`` holds ``metric, factor,
other, S2, S2_conf`` when second-order indices were sampled and
``pawn_working.csv`` the conditional indices.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..sim.catalogue import metric_info
from ..study.given_data import PawnIndices, analyze_pawn
from ..study.sensitivity import SobolIndices
from .common import (
    REGIME_NAMES,
    check_metrics,
    column_label,
    factor_info,
    factor_lines,
    finite,
    fmt_num,
    labels_of,
    md,
    md_table,
    orbit_name,
    regime_guide,
    save_figure,
    select_rows,
    unique_slugs,
    working_mask,
)
from .exposure import exposure_lines, exposure_summary
from .noise import (
    NOISY,
    NoiseShare,
    fmt_share,
    missing_ci_line,
    noise_cell,
    noise_guide,
    noise_legend,
    noise_line,
    noise_shares,
)
from .regime_map import design_clusters, frame_factor_columns, regime_map_lines
from .sobol_figures import convergence_figure, s2_figure, sobol_bar_figure
from .sobol_verdict import (
    CLIPPED,
    CONVERGED,
    FLAG_MEANINGS,
    INDEX_RANGE,
    MAX_HALF_WIDTH,
    NO_VERDICT,
    NOT_AVAILABLE,
    NOT_CONVERGED,
    S2_UNCERTAIN,
    SobolVerdict,
    clip_index,
    display_index,
    flag_terms,
    human_flags,
    interaction_share,
    ranked_by_st,
    short_label_u,
    sobol_flags,
    sobol_verdict,
)

__all__ = [
    "write_sobol_report",
    "sobol_flags",
    "interaction_share",
    "clip_index",
    "SobolVerdict",
    "sobol_verdict",
    "sobol_bar_figure",
    "convergence_figure",
    "INDEX_RANGE",
    "MAX_HALF_WIDTH",
    "MIN_WORKING_ROWS",
    "FLAG_MEANINGS",
    "PAWN_HEAD",
]

#: Fewer working rows than this make the conditional (PAWN) indices a rough guide only.
MIN_WORKING_ROWS = 50
#: Below this many working rows no conditional indices are computed.
_MIN_PAWN_ROWS = 20

CLIP_NOTE = f"{CLIPPED} {FLAG_MEANINGS[CLIPPED]}"
#: The words that open the (one) explanation of the PAWN method in a report.
PAWN_HEAD = "PAWN (Pianosi & Wagener 2015, `SALib.analyze.pawn`)"
#: The PAWN table's words for its noise level, and for an index at or below it.
NOISE_LEVEL = "noise level"
WITHIN_NOISE = "within the noise"
#: The noise-share cell's words (:func:`~hammerstudy.report.noise.noise_cell`).
NO_CIS = "no CIs"
UNBOUNDED = "unbounded"


# --------------------------------------------------------------------------------------
# the legend: every flag explained once, under the first table that shows it
# --------------------------------------------------------------------------------------
class _Legend:
    """Collects the flags each table uses and explains the new ones under it."""

    def __init__(self) -> None:
        self.meanings: dict[str, str] = dict(FLAG_MEANINGS)
        self.explained: list[str] = []

    def define(self, term: str, meaning: str) -> None:
        """The meaning of a term whose words depend on the data (the first one given)."""
        self.meanings.setdefault(term, meaning)

    def lines(self, used: Iterable[str]) -> list[str]:
        """``["", "Legend:", "", "- *term*: meaning.", ...]`` for the terms of ``used``
        not explained yet (``[]`` when there are none)."""
        new = [t for t in dict.fromkeys(used) if t and t not in self.explained]
        if not new:
            return []
        self.explained += new
        return ["", "Legend:", "",
                *(f"- *{t}*: {self.meanings[t].rstrip('.')}." for t in new)]


def _noise_terms(ns: NoiseShare | None) -> list[str]:
    """The flag words of a noise-share cell."""
    if ns is None:
        return []
    terms = []
    if fmt_share(ns) == NOT_AVAILABLE:
        terms.append(NOT_AVAILABLE)
    if fmt_share(ns) == UNBOUNDED:
        terms.append(UNBOUNDED)
    if ns.flagged:
        terms.append(NOISY)
    elif not ns.has_ci_column:
        terms.append(NO_CIS)
    return terms


# --------------------------------------------------------------------------------------
# long tables
# --------------------------------------------------------------------------------------
def _sobol_long(results: Mapping[str, SobolIndices], units: Mapping[str, str]) -> pd.DataFrame:
    recs = []
    for metric, r in results.items():
        for fac, row in ranked_by_st(r.table).iterrows():
            flags = sobol_flags(row["S1"], row["S1_conf"], "S1") + sobol_flags(
                row["ST"], row["ST_conf"], "ST"
            )
            recs.append(
                {
                    "metric": metric,
                    "factor": fac,
                    "S1": float(row["S1"]),
                    "S1_conf": float(row["S1_conf"]),
                    "ST": float(row["ST"]),
                    "ST_conf": float(row["ST_conf"]),
                    "flags": ";".join(flags),
                    "factor_label": column_label(fac, units.get(fac)),
                }
            )
    return pd.DataFrame(
        recs,
        columns=["metric", "factor", "S1", "S1_conf", "ST", "ST_conf", "flags", "factor_label"],
    )


def _s2_long(results: Mapping[str, SobolIndices]) -> pd.DataFrame:
    recs = []
    for metric, r in results.items():
        if r.S2 is None or r.S2_conf is None:
            continue
        names = list(r.S2.index)
        for i, a in enumerate(names):
            for b in names[i + 1 :]:
                recs.append((metric, a, b, float(r.S2.loc[a, b]), float(r.S2_conf.loc[a, b])))
    return pd.DataFrame(recs, columns=["metric", "factor", "other", "S2", "S2_conf"])



# --------------------------------------------------------------------------------------
# text
# --------------------------------------------------------------------------------------
def _most_influential(t: pd.DataFrame, units: Mapping[str, str]) -> str:
    t = ranked_by_st(t)
    t = t[np.isfinite(t["ST"].to_numpy(dtype=float))]
    if t.empty:
        return "most influential: undefined (indices are NaN, e.g. a constant output)."
    names = list(t.index)
    top = names[0]
    row = t.iloc[0]
    name = short_label_u(top, units)
    text = (f"most influential: {name} (`{top}`, " if name != top else f"most influential: "
            f"`{top}` (")
    text += (f"ST = {fmt_num(clip_index(row['ST'])[0])} ± {fmt_num(row['ST_conf'])}, S1 = "
             f"{fmt_num(clip_index(row['S1'])[0])})")
    if len(names) > 1:
        rest = [f"{short_label_u(n, units)} ({fmt_num(clip_index(t.loc[n, 'ST'])[0])})"
                for n in names[1:]]
        text += "; then " + ", ".join(rest)
        second = t.iloc[1]
        if row["ST"] - abs(row["ST_conf"]) <= second["ST"] + abs(second["ST_conf"]):
            text += (f"; the ST CIs of {short_label_u(top, units)} and "
                     f"{short_label_u(names[1], units)} overlap, so their order is uncertain")
    return text + "."


def _s2_line(s2: pd.DataFrame, units: Mapping[str, str]) -> str:
    ok = s2[np.isfinite(s2["S2"]) & (s2["S2"] - s2["S2_conf"].abs() > 0)]
    ok = ok.sort_values("S2", ascending=False)
    if ok.empty:
        return "second order: no pair's S2 CI excludes 0."
    pairs = []
    for a, b, v, c in ok[["factor", "other", "S2", "S2_conf"]].itertuples(index=False):
        na, nb = short_label_u(a, units), short_label_u(b, units)
        if (na, nb) == (a, b):
            pairs.append(f"`{a}` × `{b}` ({fmt_num(v)} ± {fmt_num(c)})")
        else:
            pairs.append(f"{na} × {nb} (`{a}` × `{b}`, {fmt_num(v)} ± {fmt_num(c)})")
    return "second order: pairs with S2 CI above 0: " + ", ".join(pairs) + "."


#: The summary names this many factors per metric, by ST.
SUMMARY_FACTORS = 3


def _verdict_state(v: SobolVerdict) -> tuple[str, str]:
    """The verdict cell of a metric and the legend term it uses."""
    if v.converged:
        return CONVERGED, CONVERGED
    if v.converged is False:
        return NOT_CONVERGED.replace(" X", f" {v.suggested_n}"), NOT_CONVERGED
    return NO_VERDICT, NO_VERDICT


def _top_factors(r: SobolIndices, units: Mapping[str, str]) -> str:
    t = ranked_by_st(r.table)
    t = t[np.isfinite(t["ST"].to_numpy(dtype=float))]
    if t.empty:
        return NOT_AVAILABLE
    return ", ".join(f"{short_label_u(f, units)} {fmt_num(clip_index(t.loc[f, 'ST'])[0], 2)}"
                     for f in t.index[:SUMMARY_FACTORS])


def _share_text(frame: pd.DataFrame, column: str) -> str:
    counts = labels_of(frame, column).value_counts()
    names = (lambda k: REGIME_NAMES.get(k, k)) if column == "regime" else orbit_name
    return ", ".join(f"{names(k)} {100 * v / len(frame):.0f} %" for k, v in counts.items())


def summary_lines(results: Mapping[str, SobolIndices], verdicts: Mapping[str, SobolVerdict],
                  frame: pd.DataFrame | None, units: Mapping[str, str], n_rows: int,
                  n_failed: int) -> list[str]:
    """The report's first screen: per metric its verdict and top factors, the regime
    and orbit shares, and the exposure verdict; the details follow it."""
    rows = [(column_label(m), _verdict_state(verdicts[m])[0], _top_factors(r, units))
            for m, r in results.items()]
    lines = ["## Summary", "",
             f"{n_rows} runs, {n_failed} failed. The details follow this summary: how to "
             "read the report, the design and its factors, the verdict table, the regime "
             "map, the exposure section and one section per metric.", "",
             *md_table(("metric", "verdict", f"most influential factors (ST, top "
                                             f"{SUMMARY_FACTORS})"), rows)]
    if frame is not None and not frame.empty:
        if "regime" in frame.columns:
            lines += ["", f"Regimes: {_share_text(frame, 'regime')}."
                      + (f" Orbits: {_share_text(frame, 'orbit')}." if "orbit" in frame.columns
                         else "")]
        exposure = exposure_summary(frame)
        if exposure:
            lines += ["", *exposure]
    return [*lines, ""]


def reading_guide(has_frame: bool) -> list[str]:
    text = (
        "**How to read this report.** For each output metric the Sobol' indices split the "
        "output's variance over the factors of the design: **S1** (first order) is the share "
        "a factor explains alone, **ST** (total) the share it explains together with all its "
        "interactions (ST ≥ S1; a factor with ST ≈ 0 can be fixed anywhere in its range). "
        "Both lie in [0, 1]; **±** is the half-width of the bootstrap confidence interval "
        "(CI). The **Verdicts** table says for each metric whether its indices can be read "
        "at this N; a section per metric follows, with its indices, charts and verdict. "
        "Every flag and mark is explained once, in a *Legend* under the first table that "
        "shows it. Pressures are plotted in kPa and lengths in mm; the tables and CSV files "
        "keep the stored SI values."
    )
    if has_frame:
        text += (
            " The **regime map** shows which runs did not reach the working cycle and which "
            "factors decide that; the **conditional** indices rank the factors again over the "
            "working runs only (the method is explained in the first conditional section), "
            "so a factor that matters only through regime changes drops there. The "
            "**exposure** section gives the daily exposure A(8) of the working runs against "
            "the EU action and limit values, for the model and for a_hw scaled by the "
            "laboratory ratio, at the axis factor and at the ends of its range."
        )
        text += noise_guide("sobol")
    return [text, "", regime_guide()] if has_frame else [text]


# --------------------------------------------------------------------------------------
# conditional sensitivity (working rows, PAWN)
# --------------------------------------------------------------------------------------
def _conditional(
    frame: pd.DataFrame,
    metric: str,
    cols: Mapping[str, str],
    *,
    clusters: Any,
    num_resamples: int,
    conf_level: float,
    seed: int | None,
) -> tuple[PawnIndices | None, int, str]:
    """PAWN over the working rows; ``(result or None, working rows, note)``."""
    if metric not in frame.columns or not cols:
        return None, 0, ""
    ran = (frame["status"].astype(object).ne("failed") if "status" in frame.columns
           else pd.Series(True, index=frame.index))
    subset = (working_mask(frame) & ran).to_numpy(dtype=bool)
    y = pd.to_numeric(frame[metric], errors="coerce").to_numpy(dtype=float)
    X = frame[list(cols.values())].to_numpy(dtype=float)
    n = int((subset & np.isfinite(y) & np.all(np.isfinite(X), axis=1)).sum())
    if n < _MIN_PAWN_ROWS:
        return None, n, (f"Only {n} working runs with a finite value: too few for conditional "
                         f"indices (need {_MIN_PAWN_ROWS}; {MIN_WORKING_ROWS} for a usable "
                         "ranking).")
    res = analyze_pawn(X, y, names=list(cols), subset=subset, clusters=clusters, output=metric,
                       num_resamples=num_resamples, conf_level=conf_level, seed=seed)
    return res, n, ""


def _pawn_setup(pw: PawnIndices) -> tuple:
    return (pw.slides, pw.conf_level, pw.num_resamples, pw.num_permutations, pw.clustered)


def _blocks(pw: PawnIndices) -> str:
    return (", by whole design blocks, since the rows of a block share coordinates"
            if pw.clustered else "")


def _pawn_explanation(pw: PawnIndices) -> str:
    """What PAWN is and how it is computed here: said once per report."""
    return (
        f"{PAWN_HEAD}: the median over {pw.slides} slides of each factor's range of the "
        "Kolmogorov-Smirnov distance between the metric's distribution with the factor "
        "inside the slide and its distribution over all the rows used (0: no influence, 1: "
        "the slide decides the output). A given-data method, so it accepts the working runs "
        "as they are, without the weak regimes (the Saltelli design needs every row); ± is "
        f"the half-width of the {100 * pw.conf_level:.0f}% bootstrap CI ({pw.num_resamples} "
        f"resamples{_blocks(pw)}). PAWN is never 0 on a finite sample, so each table gives "
        f"the *{NOISE_LEVEL}* a factor without influence scores (see the legend). Beside it: "
        "the Saltelli ST of all runs, weak regimes included. The same holds for every "
        "metric's conditional section below.")


def _conditional_lines(
    pw: PawnIndices | None,
    n_working: int,
    note: str,
    r: SobolIndices,
    n_all: int,
    units: Mapping[str, str],
    legend: _Legend,
    explained: dict[str, Any],
    heading: str,
) -> list[str]:
    """The conditional section of one metric. The first metric with PAWN indices gets
    the method's explanation (``explained`` remembers where and with which setup);
    the others name their runs and noise level and point to it."""
    lines = ["", "### Conditional sensitivity: working runs only (PAWN)", ""]
    if pw is None:
        return [*lines, note] if note else []
    level = (f"noise level about {fmt_num(pw.noise, 2)} (median {fmt_num(pw.noise_median, 2)})"
             if finite(pw.noise) else "noise level n/a")
    if not explained:
        explained.update(setup=_pawn_setup(pw), heading=heading)
        lines.append(_pawn_explanation(pw))
        lines += ["", f"Here: the {pw.n_rows} working runs of {n_all}; {level}."]
    else:
        here = f"PAWN over the {pw.n_rows} working runs of {n_all}; {level}"
        if _pawn_setup(pw) != explained["setup"]:
            here += (f"; here with {pw.slides} slides, a {100 * pw.conf_level:.0f}% CI from "
                     f"{pw.num_resamples} resamples and {pw.num_permutations} permutations"
                     f"{_blocks(pw)}")
        lines.append(f"{here} (the method is explained under {explained['heading']}).")
    legend.define(NOISE_LEVEL,
                  f"what a factor without influence scores in PAWN over these runs: the "
                  f"{100 * pw.conf_level:.0f}% quantile of the index over "
                  f"{pw.num_permutations} permutations of the outputs{_blocks(pw)}; the line "
                  "above each table gives its value")
    legend.define(WITHIN_NOISE, f"a PAWN index at or below its {NOISE_LEVEL}: over the "
                  "working runs the factor cannot be told from one without influence")
    if pw.n_rows < MIN_WORKING_ROWS:
        lines += ["", f"**Only {pw.n_rows} working runs (fewer than {MIN_WORKING_ROWS}): the "
                      "conditional ranking is a rough guide at best.**"]
    for n_ in pw.notes:
        lines += ["", f"note: {n_}"]
    st = r.table
    rows = []
    used = [NOISE_LEVEL]
    for rank, (fac, row) in enumerate(pw.table.iterrows(), start=1):
        flag = ""
        noise = row["noise"] if finite(row.get("noise")) else pw.noise
        if finite(row["PAWN"]) and finite(noise) and row["PAWN"] <= noise:
            flag = WITHIN_NOISE
            used.append(WITHIN_NOISE)
        s = st.loc[fac] if fac in st.index else None
        st_text = NOT_AVAILABLE if s is None else display_index(s["ST"], s["ST_conf"], [], "")
        cells = (f"{fmt_num(row['PAWN'])} ± {fmt_num(row['PAWN_conf'])}", fmt_num(noise, 2),
                 st_text)
        if any(NOT_AVAILABLE in c for c in cells):
            used.append(NOT_AVAILABLE)
        if CLIPPED in st_text:
            used.append(CLIPPED)
        rows.append((rank, short_label_u(fac, units), f"`{fac}`", *cells, flag))
    lines += ["", *md_table(("rank", "factor", "key", f"PAWN ± CI ({pw.n_rows} working runs)",
                             NOISE_LEVEL, f"ST ± CI (Saltelli, {r.n_rows} runs)", "flag"),
                            rows)]
    lines += legend.lines(used)
    top_p = [f for f in pw.table.index if finite(pw.table.loc[f, "PAWN"])]
    top_s = [f for f in ranked_by_st(st).index if finite(st.loc[f, "ST"])]
    if top_p and top_s:
        if top_p[0] == top_s[0]:
            lines += ["", f"Both methods rank {short_label_u(top_p[0], units)} first."]
        else:
            lines += ["", f"Over the working runs {short_label_u(top_p[0], units)} leads; over "
                          f"all runs (Saltelli ST) {short_label_u(top_s[0], units)} does: the "
                          "difference is what the regime changes contribute (or noise, when "
                          "the CIs overlap)."]
    return lines


# --------------------------------------------------------------------------------------
# the report
# --------------------------------------------------------------------------------------
def write_sobol_report(
    out_dir: Path | str,
    results: Mapping[str, SobolIndices],
    *,
    convergence: Mapping[str, pd.DataFrame] | None = None,
    title: str = "Sobol' sensitivity study",
    study_id: str = "",
    n_base: int | None = None,
    seed: int | None = None,
    n_failed: int | None = None,
    factors: Iterable[Any] | None = None,
    extra_lines: Iterable[str] = (),
    metrics: Sequence[str] | None = None,
    frame: pd.DataFrame | None = None,
    conditional_resamples: int = 100,
    description: str = "",
) -> Path:
    """Write ``report.md``, the PNGs and the CSVs of a Sobol' study.

    ``results`` is the output of :func:`~hammerstudy.study.sensitivity.analyze_sobol`;
    ``convergence`` maps a metric to its
    :func:`~hammerstudy.study.sensitivity.convergence` frame (optional, per metric).
    ``n_base`` (default: from the results), ``seed`` and ``n_failed`` (failed runs of
    the design; default: the largest ``n_failed`` of the results) go in the header;
    ``factors`` (:class:`~hammerstudy.study.design.Factor` objects or mappings with
    ``name, low, high[, scale, units]``) are listed with their ranges, words and units.
    ``extra_lines`` are appended to the header as they are. ``metrics`` restricts the
    report to some outputs (unknown names are a one-line ``ValueError``).

    ``frame`` holds the design's rows (one per design row: the factor values in
    columns named like the factors or ``cfg.<factor>``, ``status``, ``regime``,
    ``orbit``, the metrics, the exposure metrics): with it the report has the regime
    map, the exposure section and, per metric in it, the conditional PAWN indices over
    the working rows (``conditional_resamples`` bootstrap resamples).

    ``description`` (the study file's) titles every plot, shortened to one line
    (the ``title`` when empty), and is written under the report's title unless the
    title holds it already. Returns the path of ``report.md``.
    """
    if not results:
        raise ValueError("write_sobol_report: no results to report")
    names = select_rows(metrics, list(results))
    results = {m: results[m] for m in names}
    for m, r in results.items():
        if not isinstance(r, SobolIndices):
            raise ValueError(f"results[{m!r}]: expected SobolIndices, got {type(r).__name__}")
    convergence = dict(convergence or {})
    if convergence:
        try:
            check_metrics(list(convergence), list(results))
        except ValueError as exc:
            raise ValueError(f"convergence: {exc}") from None
        need = {"n", "factor", "ST", "ST_conf"}
        for m, c in convergence.items():
            missing = need - set(c.columns)
            if missing:
                raise ValueError(f"convergence[{m!r}]: missing column(s) {sorted(missing)}")
    first = next(iter(results.values()))
    if n_base is None:
        n_base = first.n_base
    for m, r in results.items():
        if r.n_base != n_base:
            raise ValueError(
                f"n_base={n_base} but output {m!r} was analysed with N={r.n_base} base samples"
            )
    n_rows = max(r.n_rows for r in results.values())
    if n_failed is None:
        n_failed = max(r.n_failed for r in results.values())
    finfo = factor_info(factors)
    units = {d["name"]: d["units"] for d in finfo if d.get("units")}
    if frame is not None and not isinstance(frame, pd.DataFrame):
        raise ValueError(f"frame: expected a pandas DataFrame, got {type(frame).__name__}")
    factor_names = [d["name"] for d in finfo] or list(first.table.index)
    cols = frame_factor_columns(frame, factor_names) if frame is not None else {}
    clusters = (design_clusters(frame, n_rows // n_base if n_base else None)
                if frame is not None and len(frame) == n_rows else None)

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    slugs = unique_slugs(list(results))

    long = _sobol_long(results, units)
    long.to_csv(out / "sobol_indices.csv", index=False)
    s2 = _s2_long(results)
    if len(s2):
        s2.to_csv(out / "sobol_s2.csv", index=False)
    verdicts = {m: sobol_verdict(r, convergence.get(m), units=units) for m, r in results.items()}
    noises = noise_shares(frame, list(results))
    pd.DataFrame(
        [{"metric": m, "converged": v.converged, "suggested_n": v.suggested_n,
          "max_half_width": v.max_half_width, "reasons": "; ".join(v.reasons),
          "noise_share": ns.share if ns else np.nan,
          "noisy": ns.flagged if ns else None,
          "rows_with_ci": ns.rows_with_ci if ns else None}
         for (m, v), ns in zip(verdicts.items(), noises.values(), strict=True)]
    ).to_csv(out / "sobol_verdicts.csv", index=False)

    plot_title = {"description": description or title, "study_id": study_id}
    lines = [f"# {title}", ""]
    if description and " ".join(description.split()) not in " ".join(title.split()):
        lines += [" ".join(description.split()), ""]
    lines += summary_lines(results, verdicts, frame, units, n_rows, n_failed)
    lines += [*reading_guide(frame is not None), ""]
    head = [
        ("study", f"`{study_id}`" if study_id else "—"),
        (
            "method",
            "Sobol' indices, Saltelli (2002) design, Saltelli et al. (2010) S1 / "
            "Jansen (1999) ST estimators",
        ),
        ("N (base samples)", str(n_base)),
        ("seed", str(seed) if seed is not None else "not recorded"),
        ("runs", str(n_rows)),
        ("failed runs", str(n_failed)),
        (
            "confidence intervals",
            f"{100 * first.conf_level:.0f}% bootstrap ({first.num_resamples} resamples); "
            "± is the half-width",
        ),
    ]
    if frame is not None and "status" in frame.columns:
        weak = int(frame["status"].astype(object).eq("weak-regime").sum())
        head.insert(6, ("runs in weak regimes (kept in the analysis)", str(weak)))
    lines += md_table(("", ""), head)
    imputed = [(m, r) for m, r in results.items() if r.imputed]
    lines.append("")
    if imputed:
        lines.append(
            "**Imputation: failed/NaN runs were imputed before the analysis** — the "
            "indices below are not from the model alone:"
        )
        lines.append("")
        for m, r in imputed:
            for note in r.notes or [f"{r.n_failed} rows imputed ({r.imputed})"]:
                if "imput" in note:
                    lines.append(f"- {column_label(m)} (`{m}`): {note}")
    else:
        lines.append("Imputation: none (every analysed run succeeded).")
    other_notes = [(m, n) for m, r in results.items() for n in r.notes if "imput" not in n]
    for m, note in other_notes:
        lines.append(f"- note on {column_label(m)} (`{m}`): {note}")
    lines += factor_lines(finfo)
    for line in extra_lines:  # each its own paragraph
        lines += ["", line]

    # verdicts first: what can be trusted
    lines += ["", "## Verdicts", ""]
    legend = _Legend()
    legend.define(NOISY, noise_legend("sobol").partition("*: ")[2])
    legend.define(UNBOUNDED, "a run's CI is unbounded (a series too short for batch means), "
                  "so the noise share has no bound")
    no_ci = [m for m, ns in noises.items() if ns is not None and not ns.has_ci_column]
    if frame is not None and no_ci:
        legend.define(NO_CIS, missing_ci_line(no_ci, frame))
    used: list[str] = []
    vrows = []
    for m, r in results.items():
        v = verdicts[m]
        t = ranked_by_st(r.table)
        t = t[np.isfinite(t["ST"].to_numpy(dtype=float))]
        lead = (f"{short_label_u(t.index[0], units)} (ST {fmt_num(clip_index(t['ST'].iloc[0])[0])})"
                if len(t) else NOT_AVAILABLE)
        state, term = _verdict_state(v)
        used.append(term)
        width = fmt_num(v.max_half_width, 2)
        noise = (noise_cell(noises[m]),) if frame is not None else ()
        used += _noise_terms(noises[m]) if frame is not None else []
        if NOT_AVAILABLE in (width, lead):
            used.append(NOT_AVAILABLE)
        vrows.append((column_label(m), f"`{m}`", state, width, *noise, lead))
    noise_head = ("noise share",) if frame is not None else ()
    lines += md_table(("metric", "key", "verdict", "largest CI ±", *noise_head,
                       "most influential (ST)"), vrows)
    lines += legend.lines(used)

    if frame is not None:
        lines += regime_map_lines(out, frame, factor_names, units=units, clusters=clusters,
                                  seed=seed, conditional=True, **plot_title)
        lines += exposure_lines(frame)

    pawn_recs = []
    pawn_explained: dict[str, Any] = {}
    for m, r in results.items():
        slug = slugs[m]
        info = metric_info(m)
        heading = column_label(m)
        lines += ["", f"## {heading}", ""]
        if heading != m or info.description:
            lines += [f"`{m}`" + (f": {info.description}." if info.description else ""), ""]
        lines.append(verdicts[m].text)
        lines.append("")
        if noises[m] is not None:
            lines += [noise_line(noises[m]), ""]
        t = ranked_by_st(r.table)
        footnotes: list[str] = []
        rows = []
        used = []
        for rank, (fac, row) in enumerate(t.iterrows(), start=1):
            flags = sobol_flags(row["S1"], row["S1_conf"], "S1") + sobol_flags(
                row["ST"], row["ST_conf"], "ST"
            )
            fl = short_label_u(fac, units)
            cells = (display_index(row["S1"], row["S1_conf"], footnotes, f"{fl} S1"),
                     display_index(row["ST"], row["ST_conf"], footnotes, f"{fl} ST"))
            if any(CLIPPED in c for c in cells):
                used.append(CLIPPED)
            if any(NOT_AVAILABLE in c for c in cells):
                used.append(NOT_AVAILABLE)
            used += flag_terms(flags)
            rows.append((rank, column_label(fac, units.get(fac)), f"`{fac}`", *cells,
                         human_flags(flags)))
        lines += md_table(("rank", "factor", "key", "S1 ± CI", "ST ± CI", "flag"), rows)
        if footnotes:
            lines += ["", f"{CLIPPED} raw estimates: " + ", ".join(footnotes) + "."]
        lines += legend.lines(sorted(set(used), key=list(FLAG_MEANINGS).index))
        share = interaction_share(t["S1"])
        lines.append("")
        if finite(share):
            s = f"interaction share 1 − ΣS1 = {fmt_num(share)} (S1 clipped at 0)"
            if share < 0:
                s += "; negative because ΣS1 > 1 from estimation error — read as ≈ 0"
            lines.append(s + ".")
        else:
            lines.append("interaction share 1 − ΣS1: n/a (undefined indices).")
        lines += ["", _most_influential(t, units)]
        if r.imputed:
            lines += ["", f"**{r.n_failed} of {r.n_rows} rows imputed ({r.imputed}).**"]

        bar = save_figure(sobol_bar_figure(r, m, units=units, **plot_title),
                          out / f"sobol_{slug}.png")
        lines += ["", f"![{md(heading)}: S1 and ST]({bar.name})"]
        if footnotes:
            lines += ["", f"*Chart: bars clipped to [0, 1] like the table ({CLIPPED}).*"]
        if r.S2 is not None and r.S2_conf is not None:
            heat = save_figure(s2_figure(r, m, units, **plot_title), out / f"s2_{slug}.png")
            s2m = s2[s2["metric"] == m]
            lines += ["", _s2_line(s2m, units), "", f"![{md(heading)}: S2]({heat.name})"]
            shown = s2m[np.isfinite(s2m["S2"].to_numpy(dtype=float))]
            if len(r.S2.index) <= 10 and (shown["S2"].abs() <= shown["S2_conf"].abs()).any():
                lines += legend.lines([S2_UNCERTAIN])
        if m in convergence:
            conv = convergence[m]
            cp = save_figure(convergence_figure(conv, m, r.conf_level, units=units,
                                                **plot_title),
                             out / f"convergence_{slug}.png")
            ns = sorted(conv["n"].unique())
            lines += ["", f"Convergence over N = {', '.join(str(int(n)) for n in ns)} (the "
                          "first N base samples of the design):", "",
                      f"![{md(heading)}: convergence of ST]({cp.name})"]
        if frame is not None:
            pw, n_w, note = _conditional(frame, m, cols, clusters=clusters,
                                         num_resamples=conditional_resamples,
                                         conf_level=r.conf_level, seed=seed)
            lines += _conditional_lines(pw, n_w, note, r, len(frame), units, legend,
                                        pawn_explained, f"*{heading}*")
            if pw is not None:
                for fac, row in pw.table.iterrows():
                    pawn_recs.append({"metric": m, "factor": fac, "PAWN": row["PAWN"],
                                      "PAWN_conf": row["PAWN_conf"], "noise": pw.noise,
                                      "n_rows": pw.n_rows, "slides": pw.slides})

    data = ["`sobol_indices.csv`", "`sobol_verdicts.csv`"]
    if len(s2):
        data.append("`sobol_s2.csv`")
    if pawn_recs:
        pd.DataFrame(pawn_recs).to_csv(out / "pawn_working.csv", index=False)
        data.append("`pawn_working.csv`")
    lines += ["", "Data: " + ", ".join(data) + "."]
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path
