"""Markdown + PNG report of a grid or a sweep: :func:`write_grid_report`.

``grid_<metric>__<factor>.png``: each metric against each swept factor, one colour
per variant (the option of one or more ``group.<g>`` columns, named in words:
"6-DOF bent arm, 75 N push"). Axes, legends and table headers carry each quantity's
name and unit (:func:`~hammerstudy.report.common.column_label`; the axes in display
units, kPa and mm, without offset text: :func:`~hammerstudy.report.common.display_label`),
and every plot is titled with the study's description. The lines (and bands) are the
**working runs only**: runs in a weak regime (status ``weak-regime``, or a regime other
than ``working``) are never averaged into them; they are drawn apart, with their
regime's own marker and colour, no line through them and a legend entry ("sealed",
...), and a level with no working run leaves a gap in its line. With several swept
factors the other factors are shown as follows (``others="auto"``): when they take at
most ``max_lines`` combinations, one line per combination (line style/marker per
combination); beyond that, the mean over the other factors with a min–max band, so
the plot stays readable. ``others="lines"`` or ``"band"`` forces one mode. Rows whose
``status`` is not ``"ok"`` or ``"weak-regime"`` (failed runs), and rows whose metric is
NaN/inf, are skipped and counted in the report.

The report opens with a "how to read this report" paragraph and has a regimes section
(share of each regime and orbit) and an exposure section
(:mod:`hammerstudy.report.exposure`): the share of working runs below the EU action
value, above it and above the limit value per variant and reading, and one verdict line
per level and variant.
``grid_summary.csv`` holds ``metric, factor, level, variant, n, mean, min, max`` over
every plotted run of the level, and ``n_working, mean_working`` over its working runs
(what the lines and the tables show; NaN without one) and ``n_weak``.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from .common import (
    META_COLUMNS,
    PLOTTED_STATUSES,
    REGIME_STYLE,
    column_info,
    column_label,
    display_label,
    display_scale,
    display_unit,
    fmt_g,
    fmt_value,
    md,
    md_table,
    named,
    plain_axes,
    pyplot,
    regime_guide,
    regime_share_lines,
    regime_style,
    save_figure,
    select_rows,
    short_label,
    title_figure,
    unique_slugs,
    variant_groups,
    variant_label,
)
from .exposure import exposure_lines, exposure_rows, line_with_lab
from .regime_map import regime_map_figure

__all__ = ["write_grid_report", "grid_figure", "weak_regime_mask", "MAX_VERDICT_LINES"]

_STYLES = ("-", "--", ":", "-.")
_MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*")
#: At most this many exposure verdict lines, one per level combination and variant;
#: beyond, one per level of the first factor and variant (the worst over the others).
MAX_VERDICT_LINES = 40


def _numeric_metrics(frame: pd.DataFrame, exclude: set[str]) -> list[str]:
    out = []
    for c in frame.columns:
        if c in exclude or c in META_COLUMNS or str(c).startswith("_"):
            continue
        col = frame[c]
        if pd.api.types.is_bool_dtype(col):
            continue
        if pd.api.types.is_numeric_dtype(col):
            out.append(c)
            continue
        conv = pd.to_numeric(col, errors="coerce")
        if conv.notna().any() and conv.notna().sum() == col.notna().sum():
            out.append(c)
    return out


def weak_regime_mask(data: pd.DataFrame) -> pd.Series:
    """True for the rows in a weak regime: status ``weak-regime``, or a ``regime``
    other than ``working``. The lines and tables average the other (working) rows
    only."""
    weak = pd.Series(False, index=data.index)
    if "status" in data.columns:
        weak |= data["status"].astype(object).eq("weak-regime")
    if "regime" in data.columns:
        regime = data["regime"].astype(object)
        weak |= regime.notna() & regime.ne("working")
    return weak


def _is_numeric_axis(values: pd.Series) -> bool:
    return pd.api.types.is_numeric_dtype(values) and not pd.api.types.is_bool_dtype(values)


def _fmt_level(v: Any) -> str:
    if isinstance(v, float | np.floating):
        return f"{float(v):.4g}"
    return str(v)


def _level_text(column: str, value: Any, display: bool = False) -> str:
    """A level in words with its unit: ``"1300 bpm"``, ``"4-DOF ISO 10068"``; with
    ``display``, in the plots' display unit (``"4 mm"`` for 0.004 m)."""
    if str(column).startswith("group."):
        return variant_label(column, value)
    unit = column_info(column).unit
    if display and isinstance(value, int | float | np.number) and not isinstance(
            value, bool | np.bool_):
        shown, scale = display_unit(unit)
        return fmt_value(float(value) * scale, shown)
    return fmt_value(value, unit)


def _combo_text(columns: Sequence[str], combo: Sequence[Any], display: bool = False) -> str:
    return ", ".join(f"{short_label(c)} = {_level_text(c, v, display)}"
                     for c, v in zip(columns, combo, strict=True))


def _variant_names(vcols: Sequence[str], key: tuple) -> str:
    return ", ".join(variant_label(c, v) for c, v in zip(vcols, key, strict=True))


def grid_figure(
    data: pd.DataFrame,
    metric: str,
    factor: str,
    others: Sequence[str] = (),
    variant: str | Sequence[str] | None = None,
    mode: str = "lines",
    *,
    description: str = "",
    study_id: str = "",
):
    """``metric`` against ``factor``: one colour per variant (the options of the
    ``variant`` column(s), in words), per combination of ``others`` a line (``mode
    ="lines"``) or the mean with a min–max band (``"band"``), both over the working
    runs only (:func:`weak_regime_mask`: a level without a working run leaves a gap);
    the runs in a weak regime drawn apart, marked by regime, with no line through them.
    The axes are in display units (kPa, mm) without offset text, and the study's
    ``description`` titles the figure when given. ``data`` holds the plotted rows.
    Returns the figure."""
    plt = pyplot()
    vcols = [variant] if isinstance(variant, str) else list(variant or [])
    others = list(others)
    data = data.copy()
    if vcols:
        data["_variant"] = list(
            data[vcols].astype(object).where(data[vcols].notna(), "none").itertuples(
                index=False, name=None))
    fig, ax = plt.subplots(figsize=(8.0, 5.0))
    numeric = _is_numeric_axis(data[factor])
    sx = display_scale(factor) if numeric else 1.0
    sy = display_scale(metric)
    if numeric:
        levels = sorted(data[factor].unique())
        xmap = None
    else:
        levels = list(dict.fromkeys(data[factor]))
        xmap = {v: i for i, v in enumerate(levels)}

    def xs(values) -> Any:
        return np.asarray(values, dtype=float) * sx if numeric else [xmap[v] for v in values]

    weak_rows = weak_regime_mask(data)
    variants = list(dict.fromkeys(data["_variant"])) if vcols else [None]
    combos = (
        list(data[others].drop_duplicates().itertuples(index=False, name=None)) if others else [()]
    )
    for vi, var in enumerate(variants):
        color = f"C{vi % 10}"
        sub = data if var is None else data[data["_variant"] == var]
        vlabel = "" if var is None else _variant_names(vcols, var)
        if mode == "lines":
            for ci, combo in enumerate(combos):
                sel = sub
                for col, val in zip(others, combo, strict=True):
                    sel = sel[sel[col] == val]
                if sel.empty:
                    continue
                # the mean of the working runs at every level of this line (NaN: a gap)
                at = sorted(sel[factor].unique()) if numeric else [
                    v for v in levels if v in set(sel[factor])]
                g = sel[~weak_rows[sel.index]].groupby(factor, sort=True)[metric].mean()
                g = g.reindex(at)
                if not np.isfinite(g.to_numpy(dtype=float)).any():
                    continue
                clabel = _combo_text(others, combo, display=True) if others else ""
                label = ", ".join(s for s in (vlabel, clabel) if s) or short_label(metric)
                ax.plot(
                    xs(g.index),
                    g.to_numpy(dtype=float) * sy,
                    color=color,
                    ls=_STYLES[ci % len(_STYLES)],
                    marker=_MARKERS[ci % len(_MARKERS)],
                    ms=4,
                    label=label,
                )
        else:
            at = sorted(sub[factor].unique()) if numeric else [
                v for v in levels if v in set(sub[factor])]
            g = sub[~weak_rows[sub.index]].groupby(factor, sort=True)[metric].agg(
                ["mean", "min", "max"]).reindex(at)
            if not np.isfinite(g["mean"].to_numpy(dtype=float)).any():
                continue
            x = xs(g.index)
            label = (vlabel + " " if vlabel else "") + "(mean over the other factors)"
            ax.plot(x, g["mean"].to_numpy(dtype=float) * sy, "o-", color=color, ms=4,
                    label=label.strip())
            ax.fill_between(x, g["min"].to_numpy(dtype=float) * sy,
                            g["max"].to_numpy(dtype=float) * sy, color=color, alpha=0.18, lw=0)
    weak = data[weak_rows]
    if len(weak):
        regimes = (weak["regime"].astype(object).fillna("weak regime") if "regime" in weak
                   else pd.Series("weak regime", index=weak.index))
        order = [k for k in REGIME_STYLE if k in set(regimes)] + sorted(
            set(regimes) - set(REGIME_STYLE))
        for k in order:
            sel = weak[regimes == k]
            colour, marker, name = regime_style(k)
            hollow = marker in ("o", "s", "^", "v", "D")
            ax.scatter(xs(sel[factor]), sel[metric].to_numpy(dtype=float) * sy,
                       marker=marker, s=60, linewidths=1.5, zorder=4,
                       c="none" if hollow else colour, edgecolors=colour,
                       label=f"{name} regime ({len(sel)} runs)")
    if numeric:
        vals = np.asarray(levels, dtype=float)
        if len(vals) > 2 and np.all(vals > 0) and vals.max() / vals.min() >= 100:
            ax.set_xscale("log")
    else:
        ax.set_xticks(range(len(levels)), [_level_text(factor, v) for v in levels],
                      rotation=30, ha="right")
    ax.set_xlabel(display_label(factor))
    ax.set_ylabel(display_label(metric))
    title = f"{display_label(metric)} against {short_label(factor)}"
    if others and mode == "band":
        title += "\n(band: min–max over " + ", ".join(short_label(o) for o in others) + ")"
    ax.set_title(title, fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    handles, _ = ax.get_legend_handles_labels()
    legend_title = ("lines: mean of the working runs only\nmarkers: weak-regime runs, "
                    "not averaged in" if len(weak) else None)
    if handles and (len(handles) > 1 or vcols or others or legend_title):
        kw = {"title": legend_title, "title_fontsize": 7} if legend_title else {}
        if len(handles) > 4:
            ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), **kw)
        else:
            ax.legend(fontsize=7, loc="best", **kw)
    title_figure(fig, description, study_id)
    plain_axes(ax)
    return fig


def _reading_guide() -> list[str]:
    return [
        "**How to read this report.** Each plot shows one metric against one swept factor, "
        "with its unit on both axes: one colour per variant (hand-arm model, glove, ...), and "
        "when several factors were swept, one line style per combination of the others (or "
        "their mean with a min–max band). The lines, bands and tables are the working runs "
        "only: runs that did not reach the working cycle are drawn apart with their "
        "regime's marker (see the legend) and never averaged in, since their metrics, "
        "real as they are, describe a tool that is not chipping normally; a level without "
        "a working run leaves a gap in its line. Pressures are plotted in kPa and lengths "
        "in mm (the tables keep the stored SI values). Failed runs have no metrics; they "
        "are counted in the header and left out. The tables give the plotted values; "
        "the exposure section compares the daily exposure A(8) of the working runs with "
        "the EU action and limit values (the model and the laboratory-scaled a_hw, at the "
        "axis factor and at the ends of its range), one verdict line per level and variant.",
        "",
        regime_guide(),
    ]


def _verdict_lines(
    data: pd.DataFrame, factors: Sequence[str], vcols: Sequence[str]
) -> list[str]:
    """One exposure verdict line per level combination and variant (or per level of the
    first factor and variant, the worst run over the others, when there are too many):
    the median (or worst) working run's, with its laboratory-scaled reading; a
    combination without a working run has no verdict (the tool is not chipping)."""
    ex = exposure_rows(data)
    if ex is None or ex.empty:
        return []
    rows = data.loc[ex.index]
    keys = list(factors) + list(vcols)
    n_groups = len(rows[keys].drop_duplicates())
    worst = n_groups > MAX_VERDICT_LINES
    if worst:
        keys = [factors[0], *vcols]
    lines = ["", "Verdict per level and variant" + (
        f" (worst working run over the other factors; {n_groups} combinations are too "
        "many to list):" if worst else ":"), ""]
    grouped = rows.groupby(keys, sort=True, dropna=False)
    for key, g in grouped:
        key = key if isinstance(key, tuple) else (key,)
        where = _combo_text(keys[: len(keys) - len(vcols)], key[: len(keys) - len(vcols)])
        if vcols:
            where += " · " + _variant_names(vcols, tuple(key[len(keys) - len(vcols):]))
        e = ex.loc[g.index]
        working = e[e["working"]].sort_values("a8", kind="stable")
        if working.empty:
            lines.append(f"- {where}: {e['line'].iloc[0]}")
            continue
        pick = working.iloc[-1] if worst else working.iloc[(len(working) - 1) // 2]
        note = ""
        if len(working) < len(e):
            note = f" ({len(e) - len(working)} of {len(e)} runs not chipping)"
        lines.append(f"- {where}: {line_with_lab(pick)}{note}")
    return lines


#: A grid's regime map draws one panel per variant, up to this many.
MAX_MAP_PANELS = 6


def _regime_map_lines(out: Path, frame: pd.DataFrame, factors: Sequence[str],
                      vcols: Sequence[str], description: str = "",
                      study_id: str = "") -> list[str]:
    """The grid's regime map: every run (failed ones as grey crosses) over the first two
    numeric swept factors, coloured by regime, one panel per variant; ``[]`` when the
    grid has fewer than two numeric factors (the line plots mark the regimes then)."""
    numeric = [f for f in factors if _is_numeric_axis(frame[f])]
    if len(numeric) < 2 or "regime" not in frame.columns:
        return []
    x, y = numeric[:2]
    panels = (variant_groups(frame, vcols) if vcols
              else [("all runs", pd.Series(True, index=frame.index))])
    if len(panels) > MAX_MAP_PANELS:
        return ["", f"No regime map: {len(panels)} variants, more panels than "
                    f"{MAX_MAP_PANELS}; the line plots mark each run's regime."]
    fig, axes = pyplot().subplots(1, len(panels), figsize=(7.5 * len(panels), 5.0),
                                  squeeze=False)
    for ax, (name, mask) in zip(axes[0], panels, strict=True):
        regime_map_figure(frame[mask], x, y, ax=ax, title=f"Regime of each run: {name}")
    title_figure(fig, description, study_id)
    fig.tight_layout()
    path = save_figure(fig, out / "regime_map.png")
    lines = ["", f"![regime of each run over {short_label(x)} and {short_label(y)}]"
                 f"({path.name})"]
    rest = [f for f in factors if f not in (x, y)]
    if rest:
        lines += ["", "Runs that differ only in " + ", ".join(named(f) for f in rest)
                  + " share a point of the map; the line plots separate them."]
    return lines


def write_grid_report(
    out_dir: Path | str,
    frame: pd.DataFrame,
    *,
    factors: Sequence[str],
    metrics: Sequence[str] | None,
    variant: str | Sequence[str] | None = None,
    title: str = "Grid study",
    study_id: str = "",
    others: str = "auto",
    max_lines: int = 4,
    extra_lines: Iterable[str] = (),
    description: str = "",
) -> Path:
    """Line plots of each metric against each swept factor, one colour per variant.

    ``frame`` has one row per run: the swept values in the ``factors`` columns (e.g.
    ``"cfg.tool.speed_bpm"``; an option column such as ``"group.hav"`` is a categorical
    axis), the metrics, optionally ``variant`` column(s) to group lines by (e.g.
    ``"group.hav"`` or ``["group.hav", "group.glove"]``), a ``status`` column (rows
    whose status is not ``"ok"`` or ``"weak-regime"`` are failed runs and are skipped
    and counted; NaN/inf metric values are skipped per metric and counted too) and
    ``regime`` / ``orbit`` columns. ``metrics=None`` takes every numeric column.

    With more than one swept factor the others are shown per ``others``: ``"lines"``
    (one line per combination of the other factors), ``"band"`` (mean over them with a
    min–max band) or ``"auto"`` (lines when there are at most ``max_lines``
    combinations, else band). Writes ``grid_<metric>__<factor>.png``,
    ``regime_map.png`` (with two numeric swept factors or more), ``grid_summary.csv``
    and ``report.md``; returns the path of ``report.md``. ``description`` (the study
    file's) titles every plot, cut to one line (the ``title`` when empty), and is
    written under the report's title unless the title holds it already.
    """
    if not isinstance(frame, pd.DataFrame):
        raise ValueError(f"frame: expected a pandas DataFrame, got {type(frame).__name__}")
    if others not in ("auto", "lines", "band"):
        raise ValueError(f"others must be 'auto', 'lines' or 'band', got {others!r}")
    if isinstance(max_lines, bool) or not isinstance(max_lines, int) or max_lines < 1:
        raise ValueError(f"max_lines must be a positive integer, got {max_lines!r}")
    factors = [factors] if isinstance(factors, str) else list(factors)
    if not factors:
        raise ValueError("factors: name at least one swept-factor column")
    cols = [str(c) for c in frame.columns]
    for f in factors:
        if f not in frame.columns:
            raise ValueError(
                f"unknown factor column {f!r} in grid report: columns are {', '.join(cols)}"
            )
    if len(set(factors)) != len(factors):
        raise ValueError(f"factors: duplicate column in {factors}")
    vcols = [variant] if isinstance(variant, str) else list(variant or [])
    for v in vcols:
        if v not in frame.columns:
            raise ValueError(
                f"unknown variant column {v!r} in grid report: columns are {', '.join(cols)}"
            )
        if v in factors:
            raise ValueError(f"variant column {v!r} is also a swept factor")
    available = _numeric_metrics(frame, set(factors) | set(vcols))
    metrics = select_rows(metrics, available)

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    data = frame.copy()
    if "status" in data.columns:
        status = data["status"].astype(object).where(data["status"].notna(), "ok")
        # weak-regime runs have metrics (the tool ran, but not its settled working cycle)
        failed_mask = ~status.astype(str).isin(PLOTTED_STATUSES)
        status_counts = status[failed_mask].astype(str).value_counts()
    else:
        failed_mask = pd.Series(False, index=data.index)
        status_counts = pd.Series(dtype=int)
    n_total = len(data)
    n_failed = int(failed_mask.sum())
    n_weak = int((data["status"] == "weak-regime").sum()) if "status" in data.columns else 0
    data = data[~failed_mask]
    if vcols:
        data["_variant"] = list(
            data[vcols].astype(object).where(data[vcols].notna(), "none").itertuples(
                index=False, name=None))
    for m in metrics:
        data[m] = pd.to_numeric(data[m], errors="coerce").astype(float)

    fslug = unique_slugs(factors)
    mslug = unique_slugs(metrics)
    summary = []
    plot_title = {"description": description or title, "study_id": study_id}
    lines = [f"# {title}", ""]
    if description and " ".join(description.split()) not in " ".join(title.split()):
        lines += [" ".join(description.split()), ""]
    lines += [*_reading_guide(), ""]
    head = [
        ("study", f"`{study_id}`" if study_id else "—"),
        ("runs", str(n_total)),
        (
            "failed runs (skipped)",
            str(n_failed)
            + (
                " (" + ", ".join(f"{k}: {v}" for k, v in status_counts.items()) + ")"
                if n_failed
                else ""
            ),
        ),
        ("runs in weak regimes (plotted, marked)", str(n_weak)),
        ("swept factors", ", ".join(named(f) for f in factors)),
        ("variant", ", ".join(named(v) for v in vcols) if vcols else "—"),
    ]
    lines += md_table(("", ""), head)
    lines.append("")
    for f in factors:
        lv = (
            sorted(frame[f].dropna().unique())
            if _is_numeric_axis(frame[f])
            else list(dict.fromkeys(frame[f].dropna()))
        )
        shown = ", ".join(_level_text(f, v) if not _is_numeric_axis(frame[f]) else _fmt_level(v)
                          for v in lv[:12]) + (" …" if len(lv) > 12 else "")
        lines.append(f"- {named(f)}: {len(lv)} levels ({shown})")
    for v in vcols:
        vs = list(dict.fromkeys(frame[v].astype(object).where(frame[v].notna(), "none")))
        lines.append(f"- variants of {named(v)}: "
                     + ", ".join(f"{variant_label(v, x)} (`{x}`)" if variant_label(v, x) != str(x)
                                 else f"`{x}`" for x in vs))
    if len(factors) > 1:
        lines += [
            "",
            f"Other swept factors: one line per combination when there are at most "
            f"{max_lines} combinations, else the mean over them with a min–max band "
            f"(mode: {others}).",
        ]
    for line in extra_lines:  # each its own paragraph
        lines += ["", line]
    if "regime" in frame.columns or "orbit" in frame.columns:
        lines += ["", "## Regimes", "", "The regime and orbit label of every run (failed runs "
                  "have none):", *regime_share_lines(frame)]
        lines += _regime_map_lines(out, frame, factors, vcols, **plot_title)
    if vcols:
        ex_lines = exposure_lines(frame, [("all runs", pd.Series(True, index=frame.index)),
                                          *variant_groups(frame, vcols)])
    else:
        ex_lines = exposure_lines(frame)
    if ex_lines:
        lines += ex_lines + _verdict_lines(data, factors, vcols)

    for m in metrics:
        ok = data[np.isfinite(data[m].to_numpy(dtype=float))]
        n_bad = len(data) - len(ok)
        mlabel = column_label(m)
        lines += ["", f"## {mlabel}", ""]
        if mlabel != m:
            desc = column_info(m).description
            lines += [f"`{m}`" + (f": {desc}." if desc else ""), ""]
        lines.append(
            f"{len(ok)} runs plotted"
            + (f"; {n_bad} successful run(s) with NaN/inf `{m}` skipped" if n_bad else "")
            + (f"; {n_failed} failed run(s) skipped" if n_failed else "")
            + "."
        )
        if ok.empty:
            lines.append("")
            lines.append("No finite values: nothing to plot.")
            continue
        for f in factors:
            rest = [g for g in factors if g != f]
            n_combos = len(ok[rest].drop_duplicates()) if rest else 1
            mode = others
            if mode == "auto":
                mode = "lines" if n_combos <= max_lines else "band"
            if not rest:
                mode = "lines"
            fig = grid_figure(ok, m, f, rest, vcols or None, mode, **plot_title)
            p = save_figure(fig, out / f"grid_{mslug[m]}__{fslug[f]}.png")
            lines += ["", f"### {mlabel} against {short_label(f)}", ""]
            if rest:
                how = (
                    "one line per combination of "
                    if mode == "lines"
                    else "mean over, with min–max band across, "
                )
                lines.append(
                    f"Plot: {how}"
                    + ", ".join(named(g) for g in rest)
                    + f" ({n_combos} combinations)."
                )
                lines.append("")
            lines.append(f"![{md(mlabel)} against {md(short_label(f))}]({p.name})")
            working = ~weak_regime_mask(ok)
            agg = (ok.assign(_working=working, _working_value=ok[m].where(working))
                   .groupby([f, "_variant"] if vcols else [f], sort=True)
                   .agg(count=(m, "count"), mean=(m, "mean"), min=(m, "min"), max=(m, "max"),
                        n_working=("_working", "sum"), mean_working=("_working_value", "mean"))
                   .reset_index())
            for _, row in agg.iterrows():
                summary.append(
                    {
                        "metric": m,
                        "factor": f,
                        "level": row[f],
                        "variant": "+".join(map(str, row["_variant"])) if vcols else None,
                        "n": int(row["count"]),
                        "mean": row["mean"],
                        "min": row["min"],
                        "max": row["max"],
                        "n_working": int(row["n_working"]),
                        "mean_working": row["mean_working"],
                        "n_weak": int(row["count"] - row["n_working"]),
                    }
                )
            piv = (
                agg.pivot(index=f, columns="_variant", values="mean_working")
                if vcols
                else agg.set_index(f)[["mean_working"]].rename(columns={"mean_working": m})
            )
            if len(piv) <= 25 and len(piv.columns) <= 8:
                what = "mean over the other factors" if rest else "mean of repeats"
                if not working.all():
                    what += (" of the working runs only; the weak-regime runs are drawn apart "
                             "in the plot and not averaged in, and *no working run* marks a "
                             "level that has none")
                lines += [
                    "",
                    f"Table: {mlabel} by {short_label(f)}"
                    + (" and variant" if vcols else "") + f" ({what}):",
                    "",
                ]
                header = [column_label(f), *(
                    [_variant_names(vcols, c) for c in piv.columns] if vcols else [mlabel])]
                lines += md_table(
                    header,
                    [
                        [_level_text(f, ix) if not _is_numeric_axis(ok[f]) else _fmt_level(ix),
                         *[fmt_g(v) if np.isfinite(v) else "no working run" for v in r]]
                        for ix, r in zip(piv.index, piv.to_numpy(), strict=True)
                    ],
                )
    pd.DataFrame(
        summary, columns=["metric", "factor", "level", "variant", "n", "mean", "min", "max",
                          "n_working", "mean_working", "n_weak"]
    ).to_csv(out / "grid_summary.csv", index=False)
    lines += ["", "Data: `grid_summary.csv`."]
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path
