"""Markdown + PNG reports of sensitivity studies, grids and sweeps.

Everything here writes into one output directory and returns the path of its
``report.md``, whose images are linked relatively, so the directory can be moved or
published as a whole. The module knows nothing about Hydra or the model: it takes the
analysis results of :mod:`hammerstudy.study.sensitivity` or a plain results frame.

Sobol' studies — :func:`write_sobol_report`
-------------------------------------------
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

Morris screening — :func:`write_morris_report`
----------------------------------------------
A ``mu*``-ranked table (``mu*`` ± CI, ``mu``, ``sigma``, ``sigma/mu*``) per metric,
``morris_<metric>.png`` (``mu*`` bars with CI, and the ``sigma`` vs ``mu*`` plane)
and ``morris_indices.csv``.

Grids and sweeps — :func:`write_grid_report`
--------------------------------------------
``grid_<metric>__<factor>.png``: each metric against each swept factor, one colour
per variant. With several swept factors the other factors are shown as follows
(``others="auto"``): when they take at most ``max_lines`` combinations, one line per
combination (line style/marker per combination); beyond that, the mean over the
other factors with a min–max band, so the plot stays readable. ``others="lines"`` or
``"band"`` forces one mode. Rows whose ``status`` is not ``"ok"`` or ``"weak-regime"``
(failed runs), and
rows whose metric is NaN/inf, are skipped and counted in the report.
``grid_summary.csv`` holds ``metric, factor, level, variant, n, mean, min, max``.

Metric selection — :func:`check_metrics`
----------------------------------------
An unknown metric name asked for a report is a one-line ``ValueError`` naming it and
listing the available metrics.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from .sensitivity import SobolIndices

__all__ = [
    "check_metrics",
    "write_sobol_report",
    "write_morris_report",
    "write_grid_report",
    "sobol_flags",
    "interaction_share",
]

#: Record columns that are bookkeeping, never metrics (see the runner).
META_COLUMNS = ("sample_index", "status", "error", "kind")
#: Row statuses whose metrics a grid report plots (the store's ``ok`` and
#: ``weak-regime``; ``failed`` rows have none).
PLOTTED_STATUSES = ("ok", "weak-regime")

_DIGITS = 3


# --------------------------------------------------------------------------------------
# small helpers
# --------------------------------------------------------------------------------------
def check_metrics(requested: Iterable[str], available: Iterable[str]) -> None:
    """Raise a one-line ``ValueError`` if any of ``requested`` is not in ``available``.

    ``unknown metric 'x' in report: available metrics are a, b, c``.
    """
    available = list(available)
    unknown = [m for m in requested if m not in available]
    if not unknown:
        return
    avail = ", ".join(map(str, available)) if available else "(none)"
    if len(unknown) == 1:
        head = f"unknown metric {unknown[0]!r}"
    else:
        head = "unknown metrics " + ", ".join(repr(m) for m in unknown)
    raise ValueError(f"{head} in report: available metrics are {avail}")


def _select(
    requested: Sequence[str] | None, available: Sequence[str], what: str = "metrics"
) -> list[str]:
    if requested is None:
        return list(available)
    if isinstance(requested, str):
        requested = [requested]
    requested = list(requested)
    if not requested:
        raise ValueError(f"{what}: no metric requested")
    check_metrics(requested, available)
    return list(dict.fromkeys(requested))


def _slug(name: str) -> str:
    """A file-name-safe form of a metric/factor name (dots and dashes kept)."""
    s = re.sub(r"[^\w.\-]+", "_", str(name)).strip("._")
    return s or "unnamed"


def _unique_slugs(names: Sequence[str]) -> dict[str, str]:
    out: dict[str, str] = {}
    used: set[str] = set()
    for n in names:
        base = s = _slug(n)
        k = 2
        while s in used:
            s = f"{base}_{k}"
            k += 1
        used.add(s)
        out[n] = s
    return out


def _md(text: Any) -> str:
    """Escape a value for a Markdown table cell."""
    return str(text).replace("|", r"\|").replace("\n", " ")


def _md_table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> list[str]:
    lines = ["| " + " | ".join(_md(h) for h in header) + " |"]
    lines.append("|" + "|".join("---" for _ in header) + "|")
    lines += ["| " + " | ".join(_md(c) for c in row) + " |" for row in rows]
    return lines


def _finite(x: Any) -> bool:
    try:
        return math.isfinite(float(x))
    except (TypeError, ValueError):
        return False


def _num(x: Any, digits: int = _DIGITS) -> str:
    return f"{float(x):.{digits}f}" if _finite(x) else "n/a"


def _g(x: Any) -> str:
    return f"{float(x):.4g}" if _finite(x) else "n/a"


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, path: Path) -> Path:
    plt = _pyplot()
    fig.tight_layout()
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)
    return path


def _factor_info(factors: Iterable[Any] | None) -> list[dict[str, Any]]:
    """Factors given as :class:`~hammerstudy.study.design.Factor`, mappings
    (``name, low, high[, scale, units]``), ``(name, low, high[, units])`` tuples or
    bare names → uniform dicts."""
    out = []
    for i, f in enumerate(factors or ()):
        if isinstance(f, str):
            d: dict[str, Any] = {"name": f}
        elif isinstance(f, Mapping):
            d = dict(f)
        elif isinstance(f, tuple | list):
            d = dict(zip(("name", "low", "high", "units"), f, strict=False))
        elif hasattr(f, "name"):
            d = {
                k: getattr(f, k)
                for k in ("name", "low", "high", "scale", "units", "unit")
                if hasattr(f, k)
            }
        else:
            raise ValueError(f"factors[{i}]: expected a Factor, mapping or name, got {f!r}")
        if "name" not in d:
            raise ValueError(f"factors[{i}]: no 'name' in {f!r}")
        if "units" not in d and "unit" in d:
            d["units"] = d.pop("unit")
        out.append(d)
    return out


def _factor_lines(factors: list[dict[str, Any]]) -> list[str]:
    if not factors:
        return []
    rows = []
    for d in factors:
        rows.append(
            (
                f"`{d['name']}`",
                _g(d["low"]) if "low" in d else "",
                _g(d["high"]) if "high" in d else "",
                d.get("scale", "linear") if "low" in d else "",
                d.get("units") or "",
            )
        )
    return [
        "",
        "Factors (sampled uniformly on [low, high]; log: uniform in log10):",
        "",
        *_md_table(("factor", "low", "high", "scale", "units"), rows),
    ]


# --------------------------------------------------------------------------------------
# Sobol'
# --------------------------------------------------------------------------------------
def sobol_flags(value: float, conf: float, index: str) -> list[str]:
    """Machine flags of one index estimate: ``<index>_ci_includes_0``,
    ``<index>_ci_below_0``, ``<index>_negative``, ``<index>_undefined``."""
    if not _finite(value):
        return [f"{index}_undefined"]
    flags = []
    if _finite(conf):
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
    if not _finite(value):
        return "n/a"
    shown = _num(max(float(value), 0.0))
    if value < 0.0:
        footnotes.append(f"{label} = {float(value):.{_DIGITS}f}")
        shown += "†"
    return f"{shown} ± {_num(conf)}"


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
    plt = _pyplot()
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
    return _save(fig, path)


def _plot_s2(r: SobolIndices, metric: str, path: Path) -> Path:
    plt = _pyplot()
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
    return _save(fig, path)


def _plot_convergence(conv: pd.DataFrame, metric: str, conf_level: float, path: Path) -> Path:
    plt = _pyplot()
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
    return _save(fig, path)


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
    head = f"convergence: ST changed by at most {_num(biggest)} from N = {a} to N = {b}"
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
    text = f"most influential: `{top}` (ST = {_num(row['ST'])} ± {_num(row['ST_conf'])}"
    text += f", S1 = {_num(max(row['S1'], 0.0))})"
    if len(names) > 1:
        rest = [f"`{n}` ({_num(t.loc[n, 'ST'])})" for n in names[1:]]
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
        f"`{a}` × `{b}` ({_num(v)} ± {_num(c)})"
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
    names = _select(metrics, list(results))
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
    finfo = _factor_info(factors)

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    slugs = _unique_slugs(list(results))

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
    lines += _md_table(("", ""), head)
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
    lines += _factor_lines(finfo)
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
        lines += _md_table(("rank", "factor", "S1 ± CI", "ST ± CI", "flag"), rows)
        if footnotes:
            lines += [
                "",
                "† raw estimate was negative, shown as 0 (sampling error around a "
                "true index ≥ 0): " + ", ".join(footnotes) + ".",
            ]
        share = interaction_share(t["S1"])
        lines.append("")
        if _finite(share):
            s = f"interaction share 1 − ΣS1 = {_num(share)} (S1 clipped at 0)"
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


# --------------------------------------------------------------------------------------
# Morris
# --------------------------------------------------------------------------------------
def _plot_morris(df: pd.DataFrame, metric: str, path: Path) -> Path:
    plt = _pyplot()
    t = df.sort_values("mu_star", ascending=True, kind="stable")
    names = [str(n) for n in t.index]
    y = np.arange(len(names))
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(11, 1.5 + 0.5 * len(names)))
    ax.barh(y, t["mu_star"], xerr=t["mu_star_conf"].abs(), capsize=3, color="tab:blue")
    ax.set_yticks(y, names)
    ax.set_xlabel("mu* (error bars: bootstrap CI)")
    ax.set_title(f"{metric}: Morris mu*")
    ax.grid(True, axis="x", alpha=0.3)
    ax2.scatter(t["mu_star"], t["sigma"], color="tab:orange")
    for n, xv, yv in zip(names, t["mu_star"], t["sigma"], strict=True):
        ax2.annotate(n, (xv, yv), fontsize=8, xytext=(3, 3), textcoords="offset points")
    lim = max(float(np.nanmax(t["mu_star"])) if len(t) else 1.0, 1e-12)
    ax2.plot([0, lim], [0, lim], "k:", lw=0.8, label="sigma = mu*")
    ax2.set_xlabel("mu*")
    ax2.set_ylabel("sigma")
    ax2.set_title("nonlinearity / interaction (sigma) vs effect (mu*)")
    ax2.grid(True, alpha=0.3)
    ax2.legend(fontsize=8)
    return _save(fig, path)


def write_morris_report(
    out_dir: Path | str,
    results: Mapping[str, pd.DataFrame],
    *,
    title: str = "Morris screening",
    study_id: str = "",
    trajectories: int | None = None,
    levels: int | None = None,
    seed: int | None = None,
    n_runs: int | None = None,
    n_failed: int = 0,
    factors: Iterable[Any] | None = None,
    extra_lines: Iterable[str] = (),
    metrics: Sequence[str] | None = None,
) -> Path:
    """Write ``report.md``, ``morris_<metric>.png`` and ``morris_indices.csv``.

    ``results`` is the output of :func:`~hammerstudy.study.sensitivity.analyze_morris`
    (frames indexed by factor with ``mu, mu_star, sigma, mu_star_conf``; imputation
    recorded in ``df.attrs``). Returns the path of ``report.md``.
    """
    if not results:
        raise ValueError("write_morris_report: no results to report")
    names = _select(metrics, list(results))
    need = {"mu", "mu_star", "sigma", "mu_star_conf"}
    for m in names:
        missing = need - set(results[m].columns)
        if missing:
            raise ValueError(f"results[{m!r}]: missing column(s) {sorted(missing)}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    slugs = _unique_slugs(names)

    recs = []
    for m in names:
        df = results[m].sort_values("mu_star", ascending=False, kind="stable")
        for fac, row in df.iterrows():
            recs.append({"metric": m, "factor": fac, **{k: float(row[k]) for k in sorted(need)}})
    pd.DataFrame(recs, columns=["metric", "factor", *sorted(need)]).to_csv(
        out / "morris_indices.csv", index=False
    )

    lines = [f"# {title}", ""]
    head = [
        ("study", f"`{study_id}`" if study_id else "—"),
        ("method", "Morris (1991) elementary effects, mu* of Campolongo et al. (2007)"),
        ("trajectories", str(trajectories) if trajectories is not None else "not recorded"),
        ("levels", str(levels) if levels is not None else "not recorded"),
        ("seed", str(seed) if seed is not None else "not recorded"),
        ("runs", str(n_runs) if n_runs is not None else "not recorded"),
        ("failed runs", str(n_failed)),
    ]
    lines += _md_table(("", ""), head)
    imputed = [(m, results[m].attrs) for m in names if results[m].attrs.get("imputed")]
    lines.append("")
    if imputed:
        lines.append("**Imputation: failed/NaN runs were imputed before the analysis:**")
        lines.append("")
        for m, attrs in imputed:
            for note in attrs.get("notes") or [f"{attrs.get('n_failed')} rows imputed"]:
                lines.append(f"- `{m}`: {note}")
    else:
        lines.append("Imputation: none (every analysed run succeeded).")
    lines += _factor_lines(_factor_info(factors))
    extra = list(extra_lines)
    if extra:
        lines += ["", *extra]

    for m in names:
        df = results[m].sort_values("mu_star", ascending=False, kind="stable")
        lines += ["", f"## {m}", ""]
        rows = []
        for rank, (fac, row) in enumerate(df.iterrows(), start=1):
            ratio = row["sigma"] / row["mu_star"] if row["mu_star"] > 0 else math.nan
            ci0 = _finite(row["mu_star_conf"]) and row["mu_star"] - abs(row["mu_star_conf"]) <= 0
            rows.append(
                (
                    rank,
                    f"`{fac}`",
                    f"{_g(row['mu_star'])} ± {_g(row['mu_star_conf'])}",
                    _g(row["mu"]),
                    _g(row["sigma"]),
                    _num(ratio, 2),
                    "CI includes 0" if ci0 else "",
                )
            )
        lines += _md_table(("rank", "factor", "mu* ± CI", "mu", "sigma", "sigma/mu*", "flag"), rows)
        if len(df):
            lines += [
                "",
                f"most influential (screening): `{df.index[0]}` "
                f"(mu* = {_g(df['mu_star'].iloc[0])}); sigma/mu* ≳ 1 means a "
                "nonlinear or interacting effect.",
            ]
        p = _plot_morris(df, m, out / f"morris_{slugs[m]}.png")
        lines += ["", f"![{m}: Morris]({p.name})"]
    lines += ["", "Data: `morris_indices.csv`."]
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


# --------------------------------------------------------------------------------------
# grids and sweeps
# --------------------------------------------------------------------------------------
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
    plt = _pyplot()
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
    return _save(fig, path)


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
    metrics = _select(metrics, available)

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

    fslug = _unique_slugs(factors)
    mslug = _unique_slugs(metrics)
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
    lines += _md_table(("", ""), head)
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
                lines += _md_table(
                    [f, *[str(c) for c in piv.columns]],
                    [
                        [_fmt_level(ix), *[_g(v) for v in r]]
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
