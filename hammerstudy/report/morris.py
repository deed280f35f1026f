"""Markdown + PNG report of a Morris screening: :func:`write_morris_report`.

A "how to read this report" paragraph, the header and the factors (words, symbols,
units, ranges); with the design's rows (``frame``) an **Outputs** table (per metric the
leading factor and the **noise share**, :func:`~hammerstudy.report.noise.noise_share`:
the part of the metric's variance that is measurement noise of the non-periodic rows,
as a percentage, flagged *noisy* above 5 % with the flag explained under the table),
the regime map and the exposure section; per metric a ``mu*``-ranked table (``mu*`` ±
CI, ``mu``, ``sigma`` in the metric's unit, ``sigma/mu*``), the noise-share line (with
the rows), ``morris_<metric>.png`` (``mu*`` bars with CI, and the ``sigma`` vs ``mu*``
plane) and ``morris_indices.csv`` (with the metric's ``noise_share`` as a fraction on
each of its rows, NaN without the rows). The plots show the metric in its display unit
(kPa for Pa, mm for m: :func:`~hammerstudy.report.common.display_unit`) without offset
text, and carry the study's description as their title.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..sim.catalogue import metric_info
from .common import (
    column_info,
    column_label,
    display_label,
    display_unit,
    factor_info,
    factor_lines,
    finite,
    fmt_g,
    fmt_num,
    fmt_pm,
    md,
    md_table,
    plain_axes,
    pyplot,
    regime_guide,
    save_figure,
    select_rows,
    title_figure,
    unique_slugs,
)
from .exposure import exposure_lines
from .noise import (
    missing_ci_line,
    noise_cell,
    noise_guide,
    noise_legend,
    noise_line,
    noise_shares,
)
from .regime_map import design_clusters, regime_map_lines

__all__ = ["write_morris_report", "morris_figure"]


def _unit_suffix(metric: str) -> str:
    unit = metric_info(metric).unit
    return f" [{unit}]" if unit else ""


def morris_figure(df: pd.DataFrame, metric: str, *, units: Mapping[str, str] | None = None,
                  description: str = "", study_id: str = ""):
    """``mu*`` bars with CI per factor (ranked, error bars cut at 0 since ``mu* >= 0``),
    and the ``sigma`` against ``mu*`` plane with each factor marked by its rank, both in
    the metric's display unit (kPa for Pa, mm for m) without offset text; titled with
    the study's ``description`` when given. Returns the figure."""
    plt = pyplot()
    units = dict(units or {})
    t = df.sort_values("mu_star", ascending=True, kind="stable")
    n = len(t)
    ranks = list(range(n, 0, -1))
    names = [f"{k}. {display_label(str(f), units.get(str(f)))}"
             for k, f in zip(ranks, t.index, strict=True)]
    y = np.arange(n)
    shown, scale = display_unit(metric_info(metric).unit)
    u = f" [{shown}]" if shown else ""
    label = metric_info(metric).label
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(13, max(4.2, 1.8 + 0.5 * n)))
    mu = t["mu_star"].to_numpy(dtype=float) * scale
    conf = np.nan_to_num(t["mu_star_conf"].abs().to_numpy(dtype=float)) * scale
    err = np.vstack([np.minimum(conf, np.maximum(mu, 0.0)), conf])
    ax.barh(y, mu, xerr=err, capsize=3, color="tab:blue")
    ax.set_xlim(left=0.0)
    ax.set_yticks(y, names)
    ax.set_xlabel(f"mu* of {label}{u} (mean |elementary effect|; error bars: bootstrap CI, "
                  "cut at 0)")
    ax.set_title(f"{display_label(metric)}: Morris mu*", fontsize=10)
    ax.grid(True, axis="x", alpha=0.3)
    sigma = t["sigma"].to_numpy(dtype=float) * scale
    ax2.scatter(mu, sigma, color="tab:orange")
    for k, xv, yv in zip(ranks, mu, sigma, strict=True):
        ax2.annotate(str(k), (xv, yv), fontsize=8, xytext=(3, 3), textcoords="offset points")
    lim = max(float(np.nanmax(mu)) if n else 1.0, 1e-12)
    ax2.plot([0, lim], [0, lim], "k:", lw=0.8, label="sigma = mu*")
    ax2.set_xlabel(f"mu*{u}")
    ax2.set_ylabel(f"sigma{u} (spread of the elementary effects)")
    ax2.set_title("nonlinearity / interaction (sigma) against effect (mu*); numbers: rank",
                  fontsize=10)
    ax2.grid(True, alpha=0.3)
    ax2.legend(fontsize=8)
    title_figure(fig, description, study_id)
    plain_axes(fig)
    return fig


def reading_guide(has_frame: bool, levels: int | None) -> list[str]:
    p = levels or 4
    delta = p / (2 * (p - 1))
    text = (
        "**How to read this report.** A Morris screening moves one factor at a time along "
        "random trajectories through the design space. An *elementary effect* is the change "
        f"of the metric for a step of Δ = p / (2 (p − 1)) = {delta:.3g} of a factor's range "
        f"(p = {p} levels), divided by Δ, so it is in the metric's unit per whole range of "
        "the factor. **mu*** (mean of their absolute values) ranks the factors by influence; "
        "**mu** (mean with sign) says the direction when |mu| ≈ mu*; **sigma** (their "
        "spread) is large when the effect depends on where the other factors are: "
        "**sigma/mu* ≳ 1** marks a nonlinear or interacting factor. ± is the half-width of "
        "the bootstrap confidence interval; *CI includes 0*: not distinguishable from no "
        "effect at this number of trajectories. Morris ranks factors cheaply; it does not "
        "split the variance (use a Sobol' study for that)."
    )
    if has_frame:
        text += (" The **regime map** shows which runs did not reach the working cycle and "
                 "which factors decide that; the **exposure** section gives the daily "
                 "exposure A(8) of the working runs against the EU action and limit values, "
                 "for the model and for a_hw scaled by the laboratory ratio, at the axis "
                 "factor and at the ends of its range.")
        text += noise_guide("morris")
    return [text, "", regime_guide()] if has_frame else [text]


def _outputs_lines(results: Mapping[str, pd.DataFrame], names: Sequence[str],
                   noises: Mapping[str, Any], frame: pd.DataFrame,
                   units: Mapping[str, str]) -> list[str]:
    """The Outputs table: per metric the leading factor and the noise share, the legend
    of the *noisy* flag when a metric has it, and a line when the rows have no CIs."""
    rows = []
    for m in names:
        df = results[m].sort_values("mu_star", ascending=False, kind="stable")
        df = df[np.isfinite(df["mu_star"].to_numpy(dtype=float))]
        unit = metric_info(m).unit
        lead = (f"{column_info(df.index[0], units.get(df.index[0])).name} (mu* "
                f"{fmt_g(df['mu_star'].iloc[0])}{' ' + unit if unit else ''})"
                if len(df) else "n/a")
        rows.append((column_label(m), f"`{m}`", lead, noise_cell(noises[m])))
    lines = ["", "## Outputs", "",
             *md_table(("metric", "key", "most influential (mu*)", "noise share"), rows)]
    if any(ns is not None and ns.flagged for ns in noises.values()):
        lines += ["", noise_legend("morris")]
    missing = [m for m, ns in noises.items() if ns is not None and not ns.has_ci_column]
    if missing:
        lines += ["", missing_ci_line(missing, frame)]
    return lines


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
    frame: pd.DataFrame | None = None,
    description: str = "",
) -> Path:
    """Write ``report.md``, ``morris_<metric>.png`` and ``morris_indices.csv``.

    ``results`` is the output of :func:`~hammerstudy.study.sensitivity.analyze_morris`
    (frames indexed by factor with ``mu, mu_star, sigma, mu_star_conf``; imputation
    recorded in ``df.attrs``). ``frame`` (the design's rows, as for
    :func:`~hammerstudy.report.sobol.write_sobol_report`) adds the regime map and the
    exposure section. ``description`` (the study file's) titles every plot, cut to one
    line (the ``title`` when empty), and is written under the report's title unless the
    title holds it already. Returns the path of ``report.md``.
    """
    if not results:
        raise ValueError("write_morris_report: no results to report")
    names = select_rows(metrics, list(results))
    need = {"mu", "mu_star", "sigma", "mu_star_conf"}
    for m in names:
        missing = need - set(results[m].columns)
        if missing:
            raise ValueError(f"results[{m!r}]: missing column(s) {sorted(missing)}")
    if frame is not None and not isinstance(frame, pd.DataFrame):
        raise ValueError(f"frame: expected a pandas DataFrame, got {type(frame).__name__}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    slugs = unique_slugs(names)
    finfo = factor_info(factors)
    units = {d["name"]: d["units"] for d in finfo if d.get("units")}

    noises = noise_shares(frame, names)
    recs = []
    for m in names:
        df = results[m].sort_values("mu_star", ascending=False, kind="stable")
        ns = noises[m]
        for fac, row in df.iterrows():
            recs.append({"metric": m, "factor": fac, **{k: float(row[k]) for k in sorted(need)},
                         "factor_label": column_label(fac, units.get(fac)),
                         "noise_share": ns.share if ns else math.nan})
    pd.DataFrame(recs, columns=["metric", "factor", *sorted(need), "factor_label",
                                "noise_share"]).to_csv(out / "morris_indices.csv", index=False)

    plot_title = {"description": description or title, "study_id": study_id}
    lines = [f"# {title}", ""]
    if description and " ".join(description.split()) not in " ".join(title.split()):
        lines += [" ".join(description.split()), ""]
    lines += [*reading_guide(frame is not None, levels), ""]
    head = [
        ("study", f"`{study_id}`" if study_id else "—"),
        ("method", "Morris (1991) elementary effects, mu* of Campolongo et al. (2007)"),
        ("trajectories", str(trajectories) if trajectories is not None else "not recorded"),
        ("levels", str(levels) if levels is not None else "not recorded"),
        ("seed", str(seed) if seed is not None else "not recorded"),
        ("runs", str(n_runs) if n_runs is not None else "not recorded"),
        ("failed runs", str(n_failed)),
    ]
    if frame is not None and "status" in frame.columns:
        weak = int(frame["status"].astype(object).eq("weak-regime").sum())
        head.append(("runs in weak regimes (kept in the analysis)", str(weak)))
    lines += md_table(("", ""), head)
    imputed = [(m, results[m].attrs) for m in names if results[m].attrs.get("imputed")]
    lines.append("")
    if imputed:
        lines.append("**Imputation: failed/NaN runs were imputed before the analysis:**")
        lines.append("")
        for m, attrs in imputed:
            for note in attrs.get("notes") or [f"{attrs.get('n_failed')} rows imputed"]:
                lines.append(f"- {column_label(m)} (`{m}`): {note}")
    else:
        lines.append("Imputation: none (every analysed run succeeded).")
    lines += factor_lines(finfo)
    for line in extra_lines:  # each its own paragraph
        lines += ["", line]
    if frame is not None:
        lines += _outputs_lines(results, names, noises, frame, units)
        factor_names = [d["name"] for d in finfo] or list(results[names[0]].index)
        clusters = design_clusters(frame, len(factor_names) + 1)
        lines += regime_map_lines(out, frame, factor_names, units=units, clusters=clusters,
                                  seed=seed, blocks="trajectories", **plot_title)
        lines += exposure_lines(frame)

    for m in names:
        df = results[m].sort_values("mu_star", ascending=False, kind="stable")
        info = metric_info(m)
        heading = column_label(m)
        u = _unit_suffix(m)
        lines += ["", f"## {heading}", ""]
        if heading != m or info.description:
            lines += [f"`{m}`" + (f": {info.description}." if info.description else ""), ""]
        rows = []
        for rank, (fac, row) in enumerate(df.iterrows(), start=1):
            ratio = row["sigma"] / row["mu_star"] if row["mu_star"] > 0 else math.nan
            ci0 = finite(row["mu_star_conf"]) and row["mu_star"] - abs(row["mu_star_conf"]) <= 0
            flag = "CI includes 0" if ci0 else ""
            if finite(ratio) and ratio >= 1 and not ci0:
                flag = "nonlinear / interacting"
            rows.append(
                (
                    rank,
                    column_label(fac, units.get(fac)),
                    f"`{fac}`",
                    fmt_pm(row["mu_star"], row["mu_star_conf"]),
                    fmt_g(row["mu"]),
                    fmt_g(row["sigma"]),
                    fmt_num(ratio, 2),
                    flag,
                )
            )
        if noises[m] is not None:
            lines += [noise_line(noises[m], "morris"), ""]
        lines += md_table(("rank", "factor", "key", f"mu* ± CI{u}", f"mu{u}", f"sigma{u}",
                           "sigma/mu*", "flag"), rows)
        if len(df):
            top = df.index[0]
            lines += [
                "",
                f"most influential (screening): {column_info(top, units.get(top)).name} "
                f"(`{top}`, mu* = {fmt_g(df['mu_star'].iloc[0])}"
                f"{' ' + info.unit if info.unit else ''}); sigma/mu* ≳ 1 means a nonlinear "
                "or interacting effect.",
            ]
        p = save_figure(morris_figure(df, m, units=units, **plot_title),
                        out / f"morris_{slugs[m]}.png")
        lines += ["", f"![{md(heading)}: Morris]({p.name})"]
    lines += ["", "Data: `morris_indices.csv`."]
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path
