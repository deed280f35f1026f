"""Markdown + PNG report of a Sobol' study: :func:`write_sobol_report`.

``report.md`` starts with a "how to read this report" paragraph, a header (study id,
``N`` base samples, seed, number of runs, failed-run count, imputation notes, the
factors with their words, symbols, units and ranges) and a verdict table (one line per
metric: converged, or "not converged: raise study.n to about X"). Then, when the
design's rows are given (``frame``), a **regime map** (share of each regime and orbit,
the factors that decide whether a run reaches the working cycle, a scatter over the
two strongest) and the **exposure** (A(8) and the EU verdict classes). Per output
metric:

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
* ``sobol_<metric>.png`` (S1 and ST bars with CI error bars), ``s2_<metric>.png``
  (second-order heatmap, when sampled) and ``convergence_<metric>.png`` (ST against
  N for the leading factors with CI bands, and the CI half-width against N with its
  ``1/√N`` extrapolation, when a convergence frame is given);
* the **conditional sensitivity** of the metric over the working rows only: the
  given-data PAWN index (:func:`~hammerstudy.study.sensitivity.analyze_pawn`) with
  its CI and noise level, beside the Saltelli ``ST`` of all rows.

``sobol_indices.csv`` is the long table ``metric, factor, S1, S1_conf, ST, ST_conf,
flags, factor_label`` (raw values; ``flags`` is a ``;``-separated list of
``S1_ci_includes_0``, ``S1_negative``, ``S1_out_of_range``, ``S1_wide_ci``,
``ST_ci_includes_0``, ...), ``sobol_verdicts.csv`` holds ``metric, converged,
suggested_n, max_half_width, reasons``, ``sobol_s2.csv`` holds ``metric, factor,
other, S2, S2_conf`` when second-order indices were sampled and
``pawn_working.csv`` the conditional indices.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..sim.catalogue import metric_info
from ..study.sensitivity import PawnIndices, SobolIndices, analyze_pawn, suggest_n
from .common import (
    DIGITS,
    check_metrics,
    column_info,
    column_label,
    design_clusters,
    exposure_lines,
    factor_info,
    factor_lines,
    finite,
    fmt_num,
    frame_factor_columns,
    md,
    md_table,
    pyplot,
    regime_guide,
    regime_map_lines,
    save_figure,
    select_rows,
    unique_slugs,
    working_mask,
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
]

#: Estimates outside this range are flagged: estimator noise, not a property of the model.
INDEX_RANGE = (-0.05, 1.05)
#: CI half-widths above this are flagged: the index cannot be read to one decimal.
MAX_HALF_WIDTH = 0.1
#: Fewer working rows than this make the conditional (PAWN) indices a rough guide only.
MIN_WORKING_ROWS = 50
#: Below this many working rows no conditional indices are computed.
_MIN_PAWN_ROWS = 20

CLIP_NOTE = (
    "† raw estimate outside [0, 1], shown clipped (sampling error around a true index in "
    "[0, 1]); the charts clip the same way and `sobol_indices.csv` keeps the raw values"
)


# --------------------------------------------------------------------------------------
# flags and clipping
# --------------------------------------------------------------------------------------
def sobol_flags(value: float, conf: float, index: str) -> list[str]:
    """Machine flags of one index estimate: ``<index>_ci_includes_0``,
    ``<index>_ci_below_0``, ``<index>_negative``, ``<index>_out_of_range`` (outside
    :data:`INDEX_RANGE`), ``<index>_wide_ci`` (half-width above
    :data:`MAX_HALF_WIDTH`), ``<index>_undefined``."""
    if not finite(value):
        return [f"{index}_undefined"]
    flags = []
    if finite(conf):
        lo, hi = value - abs(conf), value + abs(conf)
        if lo <= 0.0 <= hi:
            flags.append(f"{index}_ci_includes_0")
        elif hi < 0.0:
            flags.append(f"{index}_ci_below_0")
    if value < 0.0:
        flags.append(f"{index}_negative")
    if not INDEX_RANGE[0] <= value <= INDEX_RANGE[1]:
        flags.append(f"{index}_out_of_range")
    if finite(conf) and abs(conf) > MAX_HALF_WIDTH:
        flags.append(f"{index}_wide_ci")
    return flags


def clip_index(value: float) -> tuple[float, bool]:
    """``(value clipped to [0, 1], whether it was clipped)``; NaN stays NaN. The tables
    and the charts show the clipped value."""
    if not finite(value):
        return math.nan, False
    v = float(value)
    shown = min(max(v, 0.0), 1.0)
    return shown, shown != v


def interaction_share(s1: Iterable[float]) -> float:
    """``1 − ΣS1`` with each ``S1`` clipped at 0 (NaN if any ``S1`` is undefined)."""
    s1 = np.asarray(list(s1), dtype=float)
    if s1.size == 0 or not np.all(np.isfinite(s1)):
        return math.nan
    return float(1.0 - np.clip(s1, 0.0, None).sum())


def _ranked(table: pd.DataFrame) -> pd.DataFrame:
    return table.sort_values("ST", ascending=False, kind="stable", na_position="last")


def _display_index(value: float, conf: float, footnotes: list[str], label: str) -> str:
    if not finite(value):
        return "n/a"
    shown, clipped = clip_index(value)
    text = fmt_num(shown)
    if clipped:
        footnotes.append(f"{label} = {float(value):.{DIGITS}f}")
        text += "†"
    return f"{text} ± {fmt_num(conf)}"


def _human_flags(flags: list[str]) -> str:
    parts = []
    lo, hi = INDEX_RANGE
    for ix in ("S1", "ST"):
        if f"{ix}_undefined" in flags:
            parts.append(f"{ix}: undefined")
        if f"{ix}_ci_includes_0" in flags:
            parts.append(f"{ix}: CI includes 0")
        if f"{ix}_ci_below_0" in flags:
            parts.append(f"{ix}: CI below 0 (estimator trouble)")
        if f"{ix}_out_of_range" in flags:
            parts.append(f"{ix}: outside [{lo:g}, {hi:g}]")
        if f"{ix}_wide_ci" in flags:
            parts.append(f"{ix}: CI ± > {MAX_HALF_WIDTH:g}")
    return "; ".join(parts)


# --------------------------------------------------------------------------------------
# verdict: converged, or which N it needs
# --------------------------------------------------------------------------------------
@dataclass
class SobolVerdict:
    """Whether the indices of one metric can be trusted at this ``N``.

    ``converged`` is False when an index lies outside :data:`INDEX_RANGE`, a CI
    half-width exceeds :data:`MAX_HALF_WIDTH`, or an ``ST`` moved by more than its CI
    between the last two ``N`` of the convergence curve; ``suggested_n`` is then the
    power of two at which the largest half-width would fall to 0.1 (``1/√N``
    scaling); ``None`` when converged or undefined. ``text`` is the report's line.
    """

    metric: str
    converged: bool | None
    n_base: int
    max_half_width: float
    suggested_n: int | None
    reasons: list[str] = field(default_factory=list)
    text: str = ""


def sobol_verdict(
    r: SobolIndices,
    conv: pd.DataFrame | None = None,
    *,
    units: Mapping[str, str] | None = None,
    target: float = MAX_HALF_WIDTH,
) -> SobolVerdict:
    """The verdict on the indices ``r`` (and, if given, their convergence frame)."""
    units = dict(units or {})
    t = r.table
    n = int(r.n_base)
    vals = t[["S1", "ST"]].to_numpy(dtype=float)
    if not np.isfinite(vals).any():
        return SobolVerdict(r.output, None, n, math.nan, None, [],
                            "no verdict: the indices are undefined (e.g. a constant output).")
    confs = t[["S1_conf", "ST_conf"]].abs()
    stacked = confs.stack()
    stacked = stacked[np.isfinite(stacked.to_numpy(dtype=float))]
    h = float(stacked.max()) if len(stacked) else math.nan
    where = ""
    if len(stacked):
        fac, col = stacked.idxmax()
        where = f"{col[:2]} of {short_label_u(fac, units)}"
    reasons = []
    if finite(h) and h > target:
        reasons.append(f"the largest CI half-width is ± {fmt_num(h, 2)} ({where}), above "
                       f"{target:g}")
    lo, hi = INDEX_RANGE
    outside = [f"{ix} of {short_label_u(f, units)} = {fmt_num(row[ix])}"
               for f, row in t.iterrows() for ix in ("S1", "ST")
               if finite(row[ix]) and not lo <= row[ix] <= hi]
    if outside:
        reasons.append(f"{len(outside)} estimate{'s' if len(outside) > 1 else ''} outside "
                       f"[{lo:g}, {hi:g}] ({', '.join(outside[:4])}"
                       + (", …" if len(outside) > 4 else "") + ")")
    moving_text = ""
    if conv is not None and len(conv):
        ns = sorted(conv["n"].unique())
        if len(ns) >= 2:
            a, b = ns[-2], ns[-1]
            prev = conv[conv["n"] == a].set_index("factor")
            last = conv[conv["n"] == b].set_index("factor")
            common = [f for f in last.index if f in prev.index]
            delta = (last.loc[common, "ST"] - prev.loc[common, "ST"]).abs()
            moving = [f for f in common if finite(delta[f])
                      and delta[f] > abs(last.loc[f, "ST_conf"])]
            if moving:
                reasons.append(
                    f"ST still moves by more than its CI from N = {a} to N = {b} ("
                    + ", ".join(f"{short_label_u(f, units)}: {fmt_num(delta[f], 2)}"
                                for f in moving[:4]) + (", …" if len(moving) > 4 else "") + ")")
            else:
                moving_text = (f", and no ST moved by more than its CI from N = {a} to "
                               f"N = {b}")
    if reasons:
        x = suggest_n(n, h, target)
        text = (f"**not converged: raise study.n to about {x}** (now N = {n}): "
                + "; ".join(reasons) + f". CI half-widths shrink as 1/√N, so ± {target:g} "
                f"needs N ≈ {x}.")
        if x > 64 * n:
            text += (" An extrapolation this far is rough: CIs this wide usually come from a "
                     "few outlying runs (see the regime map and the conditional indices), "
                     "and they shrink faster once those are resolved.")
        return SobolVerdict(r.output, False, n, h, x, reasons, text)
    text = (f"**converged** at N = {n}: every CI half-width ≤ {target:g} (largest "
            f"± {fmt_num(h, 2)}), every estimate within [{lo:g}, {hi:g}]")
    if moving_text:
        text += moving_text + "."
    else:
        text += "; no convergence curve was computed, so the stability with N is not checked."
    return SobolVerdict(r.output, True, n, h, None, [], text)


def short_label_u(name: str, units: Mapping[str, str]) -> str:
    info = column_info(name, units.get(name))
    return info.name


# --------------------------------------------------------------------------------------
# long tables
# --------------------------------------------------------------------------------------
def _sobol_long(results: Mapping[str, SobolIndices], units: Mapping[str, str]) -> pd.DataFrame:
    recs = []
    for metric, r in results.items():
        for fac, row in _ranked(r.table).iterrows():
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
# figures
# --------------------------------------------------------------------------------------
def _clipped_bars(values: pd.Series, confs: pd.Series) -> tuple[np.ndarray, np.ndarray, list]:
    shown, err, clipped = [], [[], []], []
    for v, c in zip(values, confs, strict=True):
        s, cl = clip_index(v)
        c = abs(float(c)) if finite(c) else 0.0
        if not finite(s):
            s, c = 0.0, 0.0
        shown.append(s)
        clipped.append(cl)
        err[0].append(s - max(s - c, 0.0))
        err[1].append(min(s + c, 1.0) - s)
    return np.asarray(shown), np.asarray(err), clipped


def sobol_bar_figure(r: SobolIndices, metric: str, *, units: Mapping[str, str] | None = None):
    """S1 and ST bars per factor (largest ST at the top) with CI error bars, clipped to
    [0, 1] exactly as the table shows them (``†`` marks a clipped estimate); returns
    the figure."""
    plt = pyplot()
    units = dict(units or {})
    t = _ranked(r.table).iloc[::-1]  # largest ST at the top
    names = [column_label(str(n), units.get(str(n))) for n in t.index]
    y = np.arange(len(names))
    h = 0.38
    fig, ax = plt.subplots(figsize=(8.5, 1.4 + 0.55 * len(names)))
    any_clipped = False
    for col, off, label, colour in (("S1", h / 2, "S1 (first order: alone)", "tab:blue"),
                                    ("ST", -h / 2, "ST (total: with interactions)",
                                     "tab:orange")):
        shown, err, clipped = _clipped_bars(t[col], t[f"{col}_conf"])
        ax.barh(y + off, shown, h, xerr=err, capsize=3, label=label, color=colour,
                error_kw={"elinewidth": 1.0})
        for yi, s, cl in zip(y + off, shown, clipped, strict=True):
            if cl:
                any_clipped = True
                ax.text(s + 0.01, yi, "†", va="center", ha="left", fontsize=10,
                        color="crimson")
    ax.set_xlim(0.0, 1.05)
    ax.set_yticks(y, names)
    ax.set_xlabel(f"Sobol' index: share of the variance of {metric_info(metric).label} "
                  f"(error bars: {100 * r.conf_level:.0f}% bootstrap CI, cut at 0 and 1)")
    ax.set_title(f"{column_label(metric)}: Sobol' indices (N = {r.n_base}, {r.n_rows} runs)",
                 fontsize=11)
    ax.grid(True, axis="x", alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    if any_clipped:
        fig.text(0.01, 0.005, "† estimate outside [0, 1] drawn clipped, as in the table; raw "
                 "value in sobol_indices.csv", fontsize=7, color="crimson", ha="left",
                 va="bottom")
    return fig


def _s2_figure(r: SobolIndices, metric: str, units: Mapping[str, str]):
    plt = pyplot()
    assert r.S2 is not None and r.S2_conf is not None
    names = [column_label(str(n), units.get(str(n))) for n in r.S2.index]
    D = len(names)
    m = np.asarray(r.S2, dtype=float).copy()
    c = np.asarray(r.S2_conf, dtype=float)
    mask = ~np.triu(np.ones((D, D), dtype=bool), k=1)
    m[mask] = np.nan
    vmax = np.nanmax(np.abs(m)) if np.any(np.isfinite(m)) else 1.0
    vmax = max(float(vmax), 0.05)
    size = 3.5 + 0.9 * D
    fig, ax = plt.subplots(figsize=(size + 1.2, size))
    im = ax.imshow(np.ma.masked_invalid(m), cmap="RdBu_r", vmin=-vmax, vmax=vmax)
    ax.set_xticks(range(D), names, rotation=45, ha="right")
    ax.set_yticks(range(D), names)
    if D <= 10:
        for i in range(D):
            for j in range(i + 1, D):
                if not np.isfinite(m[i, j]):
                    continue
                ci0 = abs(m[i, j]) <= abs(c[i, j]) if np.isfinite(c[i, j]) else False
                ax.text(
                    j,
                    i,
                    f"{m[i, j]:.2f}\n±{c[i, j]:.2f}",
                    ha="center",
                    va="center",
                    fontsize=8,
                    color=("0.45" if ci0 else "k")
                    if abs(m[i, j]) < 0.6 * vmax
                    else ("0.85" if ci0 else "w"),
                    fontstyle="italic" if ci0 else "normal",
                )
    fig.colorbar(im, ax=ax, label="S2, second-order index (grey italics: CI includes 0)")
    ax.set_title(f"{column_label(metric)}: second-order indices S2 (pair interactions)",
                 fontsize=10)
    return fig


def convergence_figure(
    conv: pd.DataFrame,
    metric: str,
    conf_level: float,
    *,
    units: Mapping[str, str] | None = None,
    top: int = 3,
    target: float = MAX_HALF_WIDTH,
):
    """Left: ST against N, the ``top`` leading factors (by the last ST) as thick lines
    with CI bands, the others as thin grey lines. Right: the largest CI half-width of
    S1 and ST against N, with its ``1/√N`` extrapolation to ``target``. Returns the
    figure."""
    plt = pyplot()
    units = dict(units or {})
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(12.5, 4.8),
                                  gridspec_kw={"width_ratios": [1.5, 1.0]})
    last = conv[conv["n"] == conv["n"].max()].sort_values("ST", ascending=False)
    order = list(dict.fromkeys([*last["factor"], *conv["factor"]]))
    ns = sorted(conv["n"].unique())
    for k, fac in enumerate(order):
        g = conv[conv["factor"] == fac].sort_values("n")
        if k < top:
            colour = f"C{k % 10}"
            ax.plot(g["n"], g["ST"], "o-", color=colour, ms=4, lw=2,
                    label=column_label(str(fac), units.get(str(fac))))
            ax.fill_between(g["n"], g["ST"] - g["ST_conf"].abs(), g["ST"] + g["ST_conf"].abs(),
                            color=colour, alpha=0.18, lw=0)
        else:
            ax.plot(g["n"], g["ST"], "-", color="0.6", lw=0.8,
                    label="other factors (no band)" if k == top else None)
    ax.set_xscale("log", base=2)
    ax.set_xticks(ns, [str(int(n)) for n in ns])
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xlabel("N, base samples (the first N of the design)")
    ax.set_ylabel(f"ST of {metric_info(metric).label}")
    ax.set_title(f"{column_label(metric)}: ST against N (bands: {100 * conf_level:.0f}% CI, "
                 f"top {min(top, len(order))})", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, loc="best")

    w = conv.assign(S1_h=conv["S1_conf"].abs(), ST_h=conv["ST_conf"].abs())
    hw = w.groupby("n")[["S1_h", "ST_h"]].max()
    ax2.plot(hw.index, hw["ST_h"], "o-", color="tab:orange", label="largest ST ±")
    ax2.plot(hw.index, hw["S1_h"], "s-", color="tab:blue", label="largest S1 ±")
    h_last = float(np.nanmax(hw.iloc[-1].to_numpy(dtype=float)))
    n_last = int(hw.index[-1])
    xs = [n_last]
    if finite(h_last) and h_last > target:
        n_need = suggest_n(n_last, h_last, target)
        xs = [n_last, n_need]
        grid = np.geomspace(n_last, n_need, 20)
        ax2.plot(grid, h_last * np.sqrt(n_last / grid), "k--", lw=1,
                 label=f"1/√N from N = {n_last} → N ≈ {n_need}")
        ax2.plot([n_need], [h_last * math.sqrt(n_last / n_need)], "k*", ms=10)
    ax2.axhline(target, color="crimson", lw=1, ls=":", label=f"target ± {target:g}")
    ax2.set_xscale("log", base=2)
    ax2.set_yscale("log")
    ticks = sorted(set([*ns, *xs]))
    ax2.set_xticks(ticks, [str(int(n)) for n in ticks])
    ax2.set_xlabel("N, base samples")
    ax2.set_ylabel("CI half-width (largest over the factors)")
    ax2.set_title("CI half-width against N", fontsize=10)
    ax2.grid(True, which="both", alpha=0.3)
    ax2.legend(fontsize=7, loc="best")
    return fig


# --------------------------------------------------------------------------------------
# text
# --------------------------------------------------------------------------------------
def _most_influential(t: pd.DataFrame, units: Mapping[str, str]) -> str:
    t = _ranked(t)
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


def reading_guide(has_frame: bool) -> list[str]:
    lo, hi = INDEX_RANGE
    text = (
        "**How to read this report.** For each output metric the Sobol' indices split the "
        "output's variance over the factors of the design: **S1** (first order) is the share "
        "a factor explains alone, **ST** (total) the share it explains together with all its "
        "interactions (ST ≥ S1; a factor with ST ≈ 0 can be fixed anywhere in its range). "
        "Both lie in [0, 1]; **±** is the half-width of the bootstrap confidence interval "
        "(CI). An estimate outside [0, 1] is sampling error and is shown clipped with **†**, "
        "in the tables and the bar charts alike (raw values in `sobol_indices.csv`). "
        f"**Flags:** *CI includes 0*: not distinguishable from zero at this N; *CI ± > "
        f"{MAX_HALF_WIDTH:g}*: too few runs to read the index to one decimal; *outside "
        f"[{lo:g}, {hi:g}]*: an estimate the noise put outside the possible range. A metric "
        f"with any of these, or whose ST still moves with N, is **not converged: raise "
        f"study.n to about X**, X being the N at which its widest CI would shrink to "
        f"± {MAX_HALF_WIDTH:g} (CIs shrink as 1/√N); read its ranking as provisional."
    )
    if has_frame:
        text += (
            " The **regime map** shows which runs did not reach the working cycle and which "
            "factors decide that; the **conditional** indices (PAWN, a given-data method) "
            "rank the factors again over the working runs only, so a factor that matters "
            "only through regime changes drops there. The **exposure** section gives the "
            "daily exposure A(8) against the EU action and limit values."
        )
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


def _conditional_lines(
    pw: PawnIndices | None,
    n_working: int,
    note: str,
    r: SobolIndices,
    n_all: int,
    units: Mapping[str, str],
) -> list[str]:
    lines = ["", "### Conditional sensitivity: working runs only (PAWN)", ""]
    if pw is None:
        return [*lines, note] if note else []
    blocks = (", by whole design blocks, since the rows of a block share coordinates"
              if pw.clustered else "")
    lines.append(
        f"PAWN (Pianosi & Wagener 2015, `SALib.analyze.pawn`): the median over {pw.slides} "
        "slides of each factor's range of the Kolmogorov-Smirnov distance between the "
        "metric's distribution with the factor inside the slide and its distribution over "
        f"all the rows used (0: no influence, 1: the slide decides the output). A given-data "
        f"method, so it accepts the {pw.n_rows} working runs of {n_all} as they are; ± is "
        f"the half-width of the {100 * pw.conf_level:.0f}% bootstrap CI ({pw.num_resamples} "
        f"resamples{blocks}). PAWN is never 0 on a finite sample: the *noise level* is what a "
        f"factor without influence scores here ({100 * pw.conf_level:.0f}% quantile over "
        f"{pw.num_permutations} permutations of the outputs{blocks}; about "
        f"{fmt_num(pw.noise, 2)}, median {fmt_num(pw.noise_median, 2)}), and an index at or "
        "below it is *within the noise*. Beside it: the Saltelli ST of all runs, weak "
        "regimes included.")
    if pw.n_rows < MIN_WORKING_ROWS:
        lines += ["", f"**Only {pw.n_rows} working runs (fewer than {MIN_WORKING_ROWS}): the "
                      "conditional ranking is a rough guide at best.**"]
    for n_ in pw.notes:
        lines += ["", f"note: {n_}"]
    st = r.table
    rows = []
    for rank, (fac, row) in enumerate(pw.table.iterrows(), start=1):
        flag = ""
        noise = row["noise"] if finite(row.get("noise")) else pw.noise
        if finite(row["PAWN"]) and finite(noise) and row["PAWN"] <= noise:
            flag = "within the noise"
        s = st.loc[fac] if fac in st.index else None
        st_text = "n/a" if s is None else _display_index(s["ST"], s["ST_conf"], [], "")
        rows.append((rank, short_label_u(fac, units), f"`{fac}`",
                     f"{fmt_num(row['PAWN'])} ± {fmt_num(row['PAWN_conf'])}",
                     fmt_num(noise, 2), st_text, flag))
    lines += ["", *md_table(("rank", "factor", "key", f"PAWN ± CI ({pw.n_rows} working runs)",
                             "noise level", f"ST ± CI (Saltelli, {r.n_rows} runs)", "flag"),
                            rows)]
    top_p = [f for f in pw.table.index if finite(pw.table.loc[f, "PAWN"])]
    top_s = [f for f in _ranked(st).index if finite(st.loc[f, "ST"])]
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
    Returns the path of ``report.md``.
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
    pd.DataFrame(
        [{"metric": m, "converged": v.converged, "suggested_n": v.suggested_n,
          "max_half_width": v.max_half_width, "reasons": "; ".join(v.reasons)}
         for m, v in verdicts.items()]
    ).to_csv(out / "sobol_verdicts.csv", index=False)

    lines = [f"# {title}", "", *reading_guide(frame is not None), ""]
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
    vrows = []
    for m, r in results.items():
        v = verdicts[m]
        t = _ranked(r.table)
        t = t[np.isfinite(t["ST"].to_numpy(dtype=float))]
        lead = (f"{short_label_u(t.index[0], units)} (ST {fmt_num(clip_index(t['ST'].iloc[0])[0])})"
                if len(t) else "n/a")
        state = ("converged" if v.converged else
                 f"not converged: raise study.n to about {v.suggested_n}"
                 if v.converged is False else "no verdict")
        vrows.append((column_label(m), f"`{m}`", state, fmt_num(v.max_half_width, 2), lead))
    lines += md_table(("metric", "key", "verdict", "largest CI ±", "most influential (ST)"),
                      vrows)

    if frame is not None:
        lines += regime_map_lines(out, frame, factor_names, units=units, clusters=clusters,
                                  seed=seed, conditional=True)
        lines += exposure_lines(frame)

    pawn_recs = []
    for m, r in results.items():
        slug = slugs[m]
        info = metric_info(m)
        heading = column_label(m)
        lines += ["", f"## {heading}", ""]
        if heading != m or info.description:
            lines += [f"`{m}`" + (f": {info.description}." if info.description else ""), ""]
        lines.append(verdicts[m].text)
        lines.append("")
        t = _ranked(r.table)
        footnotes: list[str] = []
        rows = []
        for rank, (fac, row) in enumerate(t.iterrows(), start=1):
            flags = sobol_flags(row["S1"], row["S1_conf"], "S1") + sobol_flags(
                row["ST"], row["ST_conf"], "ST"
            )
            fl = short_label_u(fac, units)
            rows.append(
                (
                    rank,
                    column_label(fac, units.get(fac)),
                    f"`{fac}`",
                    _display_index(row["S1"], row["S1_conf"], footnotes, f"{fl} S1"),
                    _display_index(row["ST"], row["ST_conf"], footnotes, f"{fl} ST"),
                    _human_flags(flags),
                )
            )
        lines += md_table(("rank", "factor", "key", "S1 ± CI", "ST ± CI", "flag"), rows)
        if footnotes:
            lines += ["", CLIP_NOTE + ": " + ", ".join(footnotes) + "."]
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

        bar = save_figure(sobol_bar_figure(r, m, units=units), out / f"sobol_{slug}.png")
        lines += ["", f"![{md(heading)}: S1 and ST]({bar.name})"]
        if footnotes:
            lines += ["", "*Chart: bars clipped to [0, 1] like the table (†).*"]
        if r.S2 is not None and r.S2_conf is not None:
            heat = save_figure(_s2_figure(r, m, units), out / f"s2_{slug}.png")
            lines += ["", _s2_line(s2[s2["metric"] == m], units), "",
                      f"![{md(heading)}: S2]({heat.name})"]
        if m in convergence:
            conv = convergence[m]
            cp = save_figure(convergence_figure(conv, m, r.conf_level, units=units),
                             out / f"convergence_{slug}.png")
            ns = sorted(conv["n"].unique())
            lines += ["", f"Convergence over N = {', '.join(str(int(n)) for n in ns)} (the "
                          "first N base samples of the design):", "",
                      f"![{md(heading)}: convergence of ST]({cp.name})"]
        if frame is not None:
            pw, n_w, note = _conditional(frame, m, cols, clusters=clusters,
                                         num_resamples=conditional_resamples,
                                         conf_level=r.conf_level, seed=seed)
            lines += _conditional_lines(pw, n_w, note, r, len(frame), units)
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
