"""Markdown + PNG report of a grid or a sweep: :func:`write_grid_report`.

``grid_<metric>__<factor>.png``: each metric against each swept factor, one colour
per variant. With several swept factors the other factors are shown as follows
(``others="auto"``): when they take at most ``max_lines`` combinations, one line per
combination (line style/marker per combination); beyond that, the mean over the
other factors with a min–max band, so the plot stays readable. ``others="lines"`` or
``"band"`` forces one mode. Rows whose ``status`` is not ``"ok"`` or ``"weak-regime"``
(failed runs), and rows whose metric is NaN/inf, are skipped and counted in the
report. ``grid_summary.csv`` holds ``metric, factor, level, variant, n, mean, min, max``.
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
    fmt_g,
    md_table,
    pyplot,
    save_figure,
    select_rows,
    unique_slugs,
)

__all__ = ["write_grid_report"]

_STYLES = ("-", "--", ":", "-.")
_MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*")


def _numeric_metrics(frame: pd.DataFrame, exclude: set[str]) -> list[str]:
    out = []
    for c in frame.columns:
        if c in exclude or c in META_COLUMNS:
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


def _is_numeric_axis(values: pd.Series) -> bool:
    return pd.api.types.is_numeric_dtype(values) and not pd.api.types.is_bool_dtype(values)


def _fmt_level(v: Any) -> str:
    if isinstance(v, float | np.floating):
        return f"{float(v):.4g}"
    return str(v)


def _plot_grid(
    data: pd.DataFrame,
    metric: str,
    factor: str,
    others: list[str],
    variant: str | None,
    mode: str,
    path: Path,
) -> Path:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7.5, 4.8))
    numeric = _is_numeric_axis(data[factor])
    if numeric:
        levels = sorted(data[factor].unique())
        xmap = None
    else:
        levels = list(dict.fromkeys(data[factor]))
        xmap = {v: i for i, v in enumerate(levels)}
    variants = list(dict.fromkeys(data["_variant"])) if variant else [None]
    combos = (
        list(data[others].drop_duplicates().itertuples(index=False, name=None)) if others else [()]
    )
    for vi, var in enumerate(variants):
        color = f"C{vi % 10}"
        sub = data if var is None else data[data["_variant"] == var]
        vlabel = "" if var is None else f"{variant}={var}"
        if mode == "lines":
            for ci, combo in enumerate(combos):
                sel = sub
                for col, val in zip(others, combo, strict=True):
                    sel = sel[sel[col] == val]
                if sel.empty:
                    continue
                g = sel.groupby(factor, sort=True)[metric].mean()
                x = g.index.to_numpy() if numeric else [xmap[v] for v in g.index]
                clabel = ", ".join(
                    f"{c}={_fmt_level(v)}" for c, v in zip(others, combo, strict=True)
                )
                label = ", ".join(s for s in (vlabel, clabel) if s) or metric
                ax.plot(
                    x,
                    g.to_numpy(),
                    color=color,
                    ls=_STYLES[ci % len(_STYLES)],
                    marker=_MARKERS[ci % len(_MARKERS)],
                    ms=4,
                    label=label,
                )
        else:
            g = sub.groupby(factor, sort=True)[metric].agg(["mean", "min", "max"])
            x = g.index.to_numpy() if numeric else [xmap[v] for v in g.index]
            label = (vlabel + " " if vlabel else "") + "(mean over other factors)"
            ax.plot(x, g["mean"], "o-", color=color, ms=4, label=label.strip())
            ax.fill_between(x, g["min"], g["max"], color=color, alpha=0.18, lw=0)
    if numeric:
        vals = np.asarray(levels, dtype=float)
        if len(vals) > 2 and np.all(vals > 0) and vals.max() / vals.min() >= 100:
            ax.set_xscale("log")
    else:
        ax.set_xticks(range(len(levels)), [str(v) for v in levels], rotation=30, ha="right")
    ax.set_xlabel(factor)
    ax.set_ylabel(metric)
    title = f"{metric} vs {factor}"
    if others and mode == "band":
        title += " (band: min–max over " + ", ".join(others) + ")"
    ax.set_title(title, fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    handles, _ = ax.get_legend_handles_labels()
    if handles and (len(handles) > 1 or variant or others):
        if len(handles) > 4:
            ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
        else:
            ax.legend(fontsize=7, loc="best")
    return save_figure(fig, path)


def write_grid_report(
    out_dir: Path | str,
    frame: pd.DataFrame,
    *,
    factors: Sequence[str],
    metrics: Sequence[str] | None,
    variant: str | None = None,
    title: str = "Grid study",
    study_id: str = "",
    others: str = "auto",
    max_lines: int = 4,
    extra_lines: Iterable[str] = (),
) -> Path:
    """Line plots of each metric against each swept factor, one colour per variant.

    ``frame`` has one row per run: the swept values in the ``factors`` columns (e.g.
    ``"cfg.tool.speed_bpm"``), the metrics, optionally a ``variant`` column to group
    lines by (e.g. ``"group.hav"``) and a ``status`` column (rows whose status is not
    ``"ok"`` are failed runs and are skipped and counted; NaN/inf metric values are
    skipped per metric and counted too). ``metrics=None`` takes every numeric column.

    With more than one swept factor the others are shown per ``others``: ``"lines"``
    (one line per combination of the other factors), ``"band"`` (mean over them with a
    min–max band) or ``"auto"`` (lines when there are at most ``max_lines``
    combinations, else band). Writes ``grid_<metric>__<factor>.png``,
    ``grid_summary.csv`` and ``report.md``; returns the path of ``report.md``.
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
    if variant is not None:
        if variant not in frame.columns:
            raise ValueError(
                f"unknown variant column {variant!r} in grid report: columns are {', '.join(cols)}"
            )
        if variant in factors:
            raise ValueError(f"variant column {variant!r} is also a swept factor")
    available = _numeric_metrics(frame, set(factors) | ({variant} if variant else set()))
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
    data["_variant"] = (
        data[variant].astype(object).where(data[variant].notna(), "(none)") if variant else None
    )
    for m in metrics:
        data[m] = pd.to_numeric(data[m], errors="coerce").astype(float)

    fslug = unique_slugs(factors)
    mslug = unique_slugs(metrics)
    summary = []
    lines = [f"# {title}", ""]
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
        ("runs in weak regimes (plotted)", str(n_weak)),
        ("swept factors", ", ".join(f"`{f}`" for f in factors)),
        ("variant", f"`{variant}`" if variant else "—"),
    ]
    lines += md_table(("", ""), head)
    lines.append("")
    for f in factors:
        lv = (
            sorted(frame[f].dropna().unique())
            if _is_numeric_axis(frame[f])
            else list(dict.fromkeys(frame[f].dropna()))
        )
        shown = ", ".join(_fmt_level(v) for v in lv[:12]) + (" …" if len(lv) > 12 else "")
        lines.append(f"- `{f}`: {len(lv)} levels ({shown})")
    if variant:
        vs = list(
            dict.fromkeys(frame[variant].astype(object).where(frame[variant].notna(), "(none)"))
        )
        lines.append(f"- `{variant}` (variants): " + ", ".join(f"`{v}`" for v in vs))
    if len(factors) > 1:
        lines += [
            "",
            f"Other swept factors: one line per combination when there are at most "
            f"{max_lines} combinations, else the mean over them with a min–max band "
            f"(mode: {others}).",
        ]
    extra = list(extra_lines)
    if extra:
        lines += ["", *extra]

    for m in metrics:
        ok = data[np.isfinite(data[m].to_numpy(dtype=float))]
        n_bad = len(data) - len(ok)
        lines += ["", f"## {m}", ""]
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
            p = _plot_grid(ok, m, f, rest, variant, mode, out / f"grid_{mslug[m]}__{fslug[f]}.png")
            lines += ["", f"### {m} vs {f}", ""]
            if rest:
                how = (
                    "one line per combination of "
                    if mode == "lines"
                    else "mean over, with min–max band across, "
                )
                lines.append(
                    f"Plot: {how}"
                    + ", ".join(f"`{g}`" for g in rest)
                    + f" ({n_combos} combinations)."
                )
                lines.append("")
            lines.append(f"![{m} vs {f}]({p.name})")
            groups = ok.groupby([f, "_variant"] if variant else [f], sort=True)[m]
            agg = groups.agg(["count", "mean", "min", "max"]).reset_index()
            for _, row in agg.iterrows():
                summary.append(
                    {
                        "metric": m,
                        "factor": f,
                        "level": row[f],
                        "variant": row["_variant"] if variant else None,
                        "n": int(row["count"]),
                        "mean": row["mean"],
                        "min": row["min"],
                        "max": row["max"],
                    }
                )
            piv = (
                agg.pivot(index=f, columns="_variant", values="mean")
                if variant
                else agg.set_index(f)[["mean"]].rename(columns={"mean": m})
            )
            if len(piv) <= 25 and len(piv.columns) <= 8:
                what = "mean over the other factors" if rest else "value (mean of repeats)"
                lines += [
                    "",
                    f"Table: {m} ({what}) by `{f}`" + (" and variant" if variant else "") + ":",
                    "",
                ]
                lines += md_table(
                    [f, *[str(c) for c in piv.columns]],
                    [
                        [_fmt_level(ix), *[fmt_g(v) for v in r]]
                        for ix, r in zip(piv.index, piv.to_numpy(), strict=True)
                    ],
                )
    pd.DataFrame(
        summary, columns=["metric", "factor", "level", "variant", "n", "mean", "min", "max"]
    ).to_csv(out / "grid_summary.csv", index=False)
    lines += ["", "Data: `grid_summary.csv`."]
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path
