"""Markdown + PNG report of a Sobol' study: :func:`write_sobol_report`.

``report.md`` starts with a header (study id, ``N`` base samples, seed, number of runs,
failed-run count, imputation notes, factor ranges) and has, per output metric:

* a table ranked by ``ST`` with ``S1 ± CI`` and ``ST ± CI`` (``±`` is the half-width of
  the bootstrap confidence interval) and a flag column (``CI includes 0``: the index
  is not distinguishable from zero at this ``N``). Negative estimates — sampling error
  around a true index ≥ 0 — are shown as ``0`` with a ``†`` footnote giving the raw
  value; the CSV keeps the raw values;
* the interaction share ``1 − ΣS1`` (``S1`` clipped at 0), the part of the variance
  explained only by interactions;
* a one-line "most influential: …" summary;
* ``sobol_<metric>.png`` (S1 and ST bars side by side with CI error bars),
  ``s2_<metric>.png`` (second-order heatmap, when sampled) and
  ``convergence_<metric>.png`` (ST against N = 2^k subsets with CI bands, when a
  convergence frame is given), with a convergence verdict line.

``sobol_indices.csv`` is the long table ``metric, factor, S1, S1_conf, ST, ST_conf,
flags`` (raw values; ``flags`` is a ``;``-separated list of ``S1_ci_includes_0``,
``S1_negative``, ``ST_ci_includes_0``, ``ST_negative``, ``S1_ci_below_0``, ...), and
``sobol_s2.csv`` holds ``metric, factor, other, S2, S2_conf`` when second-order
indices were sampled.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..study.sensitivity import SobolIndices
from .common import (
    DIGITS,
    check_metrics,
    factor_info,
    factor_lines,
    finite,
    fmt_num,
    md_table,
    pyplot,
    save_figure,
    select_rows,
    unique_slugs,
)

__all__ = ["write_sobol_report", "sobol_flags", "interaction_share"]


def sobol_flags(value: float, conf: float, index: str) -> list[str]:
    """Machine flags of one index estimate: ``<index>_ci_includes_0``,
    ``<index>_ci_below_0``, ``<index>_negative``, ``<index>_undefined``."""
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
    return flags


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
    shown = fmt_num(max(float(value), 0.0))
    if value < 0.0:
        footnotes.append(f"{label} = {float(value):.{DIGITS}f}")
        shown += "†"
    return f"{shown} ± {fmt_num(conf)}"


def _human_flags(flags: list[str]) -> str:
    parts = []
    for ix in ("S1", "ST"):
        if f"{ix}_undefined" in flags:
            parts.append(f"{ix}: undefined")
        if f"{ix}_ci_includes_0" in flags:
            parts.append(f"{ix}: CI includes 0")
        if f"{ix}_ci_below_0" in flags:
            parts.append(f"{ix}: CI below 0 (estimator trouble, increase N)")
    return "; ".join(parts)


def _sobol_long(results: Mapping[str, SobolIndices]) -> pd.DataFrame:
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
                }
            )
    return pd.DataFrame(
        recs, columns=["metric", "factor", "S1", "S1_conf", "ST", "ST_conf", "flags"]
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


def _plot_sobol_bars(r: SobolIndices, metric: str, path: Path) -> Path:
    plt = pyplot()
    t = _ranked(r.table)
    names = [str(n) for n in t.index][::-1]  # largest ST at the top
    t = t.iloc[::-1]
    y = np.arange(len(names))
    h = 0.38
    fig, ax = plt.subplots(figsize=(7.5, 1.2 + 0.55 * len(names)))
    ax.barh(
        y + h / 2,
        t["S1"],
        h,
        xerr=t["S1_conf"].abs(),
        capsize=3,
        label="S1 (first order)",
        color="tab:blue",
    )
    ax.barh(
        y - h / 2,
        t["ST"],
        h,
        xerr=t["ST_conf"].abs(),
        capsize=3,
        label="ST (total)",
        color="tab:orange",
    )
    ax.axvline(0.0, color="k", lw=0.8)
    ax.set_yticks(y, names)
    ax.set_xlabel(f"Sobol' index (error bars: {100 * r.conf_level:.0f}% bootstrap CI)")
    ax.set_title(f"{metric}: Sobol' indices (N = {r.n_base}, {r.n_rows} runs)")
    ax.grid(True, axis="x", alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    return save_figure(fig, path)


def _plot_s2(r: SobolIndices, metric: str, path: Path) -> Path:
    plt = pyplot()
    assert r.S2 is not None and r.S2_conf is not None
    names = [str(n) for n in r.S2.index]
    D = len(names)
    m = np.asarray(r.S2, dtype=float).copy()
    c = np.asarray(r.S2_conf, dtype=float)
    mask = ~np.triu(np.ones((D, D), dtype=bool), k=1)
    m[mask] = np.nan
    vmax = np.nanmax(np.abs(m)) if np.any(np.isfinite(m)) else 1.0
    vmax = max(float(vmax), 0.05)
    size = 2.5 + 0.9 * D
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
    fig.colorbar(im, ax=ax, label="S2 (grey italics: CI includes 0)")
    ax.set_title(f"{metric}: second-order indices S2")
    return save_figure(fig, path)


def _plot_convergence(conv: pd.DataFrame, metric: str, conf_level: float, path: Path) -> Path:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    last = conv[conv["n"] == conv["n"].max()].sort_values("ST", ascending=False)
    order = list(dict.fromkeys([*last["factor"], *conv["factor"]]))
    for k, fac in enumerate(order):
        g = conv[conv["factor"] == fac].sort_values("n")
        color = f"C{k % 10}"
        ax.plot(g["n"], g["ST"], "o-", color=color, label=str(fac), ms=4)
        ax.fill_between(
            g["n"],
            g["ST"] - g["ST_conf"].abs(),
            g["ST"] + g["ST_conf"].abs(),
            color=color,
            alpha=0.2,
            lw=0,
        )
    ax.set_xscale("log", base=2)
    ns = sorted(conv["n"].unique())
    ax.set_xticks(ns, [str(int(n)) for n in ns])
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xlabel("N (base samples, first N of the design)")
    ax.set_ylabel("ST")
    ax.set_title(f"{metric}: convergence of ST (bands: {100 * conf_level:.0f}% CI)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    return save_figure(fig, path)


def _convergence_verdict(conv: pd.DataFrame) -> str:
    ns = sorted(conv["n"].unique())
    if len(ns) < 2:
        return f"convergence: only N = {ns[0] if ns else '?'} evaluated, no verdict."
    a, b = ns[-2], ns[-1]
    prev = conv[conv["n"] == a].set_index("factor")
    last = conv[conv["n"] == b].set_index("factor")
    common = [f for f in last.index if f in prev.index]
    delta = (last.loc[common, "ST"] - prev.loc[common, "ST"]).abs()
    moving = [f for f in common if delta[f] > abs(last.loc[f, "ST_conf"])]
    biggest = float(delta.max()) if len(delta) else math.nan
    head = f"convergence: ST changed by at most {fmt_num(biggest)} from N = {a} to N = {b}"
    if moving:
        return head + (
            "; still moving by more than its CI: "
            + ", ".join(f"`{f}`" for f in moving)
            + " — consider a larger N."
        )
    return head + ", within the CI for every factor."


def _most_influential(t: pd.DataFrame) -> str:
    t = _ranked(t)
    t = t[np.isfinite(t["ST"].to_numpy(dtype=float))]
    if t.empty:
        return "most influential: undefined (indices are NaN, e.g. a constant output)."
    names = list(t.index)
    top = names[0]
    row = t.iloc[0]
    text = f"most influential: `{top}` (ST = {fmt_num(row['ST'])} ± {fmt_num(row['ST_conf'])}"
    text += f", S1 = {fmt_num(max(row['S1'], 0.0))})"
    if len(names) > 1:
        rest = [f"`{n}` ({fmt_num(t.loc[n, 'ST'])})" for n in names[1:]]
        text += "; then " + ", ".join(rest)
        second = t.iloc[1]
        if row["ST"] - abs(row["ST_conf"]) <= second["ST"] + abs(second["ST_conf"]):
            text += f"; the ST CIs of `{top}` and `{names[1]}` overlap, so their order is uncertain"
    return text + "."


def _s2_line(s2: pd.DataFrame) -> str:
    ok = s2[np.isfinite(s2["S2"]) & (s2["S2"] - s2["S2_conf"].abs() > 0)]
    ok = ok.sort_values("S2", ascending=False)
    if ok.empty:
        return "second order: no pair's S2 CI excludes 0."
    pairs = [
        f"`{a}` × `{b}` ({fmt_num(v)} ± {fmt_num(c)})"
        for a, b, v, c in ok[["factor", "other", "S2", "S2_conf"]].itertuples(index=False)
    ]
    return "second order: pairs with S2 CI above 0: " + ", ".join(pairs) + "."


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
) -> Path:
    """Write ``report.md``, the PNGs and ``sobol_indices.csv`` of a Sobol' study.

    ``results`` is the output of :func:`~hammerstudy.study.sensitivity.analyze_sobol`;
    ``convergence`` maps a metric to its
    :func:`~hammerstudy.study.sensitivity.convergence` frame (optional, per metric).
    ``n_base`` (default: from the results), ``seed`` and ``n_failed`` (failed runs of
    the design; default: the largest ``n_failed`` of the results) go in the header;
    ``factors`` (:class:`~hammerstudy.study.design.Factor` objects or mappings with
    ``name, low, high[, scale, units]``) are listed with their ranges.
    ``extra_lines`` are appended to the header as they are. ``metrics`` restricts the
    report to some outputs (unknown names are a one-line ``ValueError``).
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

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    slugs = unique_slugs(list(results))

    long = _sobol_long(results)
    long.to_csv(out / "sobol_indices.csv", index=False)
    s2 = _s2_long(results)
    if len(s2):
        s2.to_csv(out / "sobol_s2.csv", index=False)

    lines = [f"# {title}", ""]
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
                    lines.append(f"- `{m}`: {note}")
    else:
        lines.append("Imputation: none (every analysed run succeeded).")
    other_notes = [(m, n) for m, r in results.items() for n in r.notes if "imput" not in n]
    for m, note in other_notes:
        lines.append(f"- note on `{m}`: {note}")
    lines += factor_lines(finfo)
    extra = list(extra_lines)
    if extra:
        lines += ["", *extra]

    for m, r in results.items():
        slug = slugs[m]
        lines += ["", f"## {m}", ""]
        t = _ranked(r.table)
        footnotes: list[str] = []
        rows = []
        for rank, (fac, row) in enumerate(t.iterrows(), start=1):
            flags = sobol_flags(row["S1"], row["S1_conf"], "S1") + sobol_flags(
                row["ST"], row["ST_conf"], "ST"
            )
            rows.append(
                (
                    rank,
                    f"`{fac}`",
                    _display_index(row["S1"], row["S1_conf"], footnotes, f"`{fac}` S1"),
                    _display_index(row["ST"], row["ST_conf"], footnotes, f"`{fac}` ST"),
                    _human_flags(flags),
                )
            )
        lines += md_table(("rank", "factor", "S1 ± CI", "ST ± CI", "flag"), rows)
        if footnotes:
            lines += [
                "",
                "† raw estimate was negative, shown as 0 (sampling error around a "
                "true index ≥ 0): " + ", ".join(footnotes) + ".",
            ]
        share = interaction_share(t["S1"])
        lines.append("")
        if finite(share):
            s = f"interaction share 1 − ΣS1 = {fmt_num(share)} (S1 clipped at 0)"
            if share < 0:
                s += "; negative because ΣS1 > 1 from estimation error — read as ≈ 0"
            lines.append(s + ".")
        else:
            lines.append("interaction share 1 − ΣS1: n/a (undefined indices).")
        lines += ["", _most_influential(t)]
        if r.imputed:
            lines += ["", f"**{r.n_failed} of {r.n_rows} rows imputed ({r.imputed}).**"]

        bar = _plot_sobol_bars(r, m, out / f"sobol_{slug}.png")
        lines += ["", f"![{m}: S1 and ST]({bar.name})"]
        if r.S2 is not None and r.S2_conf is not None:
            heat = _plot_s2(r, m, out / f"s2_{slug}.png")
            lines += ["", _s2_line(s2[s2["metric"] == m]), "", f"![{m}: S2]({heat.name})"]
        if m in convergence:
            conv = convergence[m]
            cp = _plot_convergence(conv, m, r.conf_level, out / f"convergence_{slug}.png")
            lines += ["", _convergence_verdict(conv), "", f"![{m}: convergence of ST]({cp.name})"]

    lines += ["", "Data: `sobol_indices.csv`" + (", `sobol_s2.csv`" if len(s2) else "") + "."]
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path
