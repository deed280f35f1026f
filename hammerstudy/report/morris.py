"""Markdown + PNG report of a Morris screening: :func:`write_morris_report`.

A ``mu*``-ranked table (``mu*`` ± CI, ``mu``, ``sigma``, ``sigma/mu*``) per metric,
``morris_<metric>.png`` (``mu*`` bars with CI, and the ``sigma`` vs ``mu*`` plane)
and ``morris_indices.csv``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from .common import (
    factor_info,
    factor_lines,
    finite,
    fmt_g,
    fmt_num,
    md_table,
    pyplot,
    save_figure,
    select_rows,
    unique_slugs,
)

__all__ = ["write_morris_report"]


def _plot_morris(df: pd.DataFrame, metric: str, path: Path) -> Path:
    plt = pyplot()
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
    return save_figure(fig, path)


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
    names = select_rows(metrics, list(results))
    need = {"mu", "mu_star", "sigma", "mu_star_conf"}
    for m in names:
        missing = need - set(results[m].columns)
        if missing:
            raise ValueError(f"results[{m!r}]: missing column(s) {sorted(missing)}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    slugs = unique_slugs(names)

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
    lines += md_table(("", ""), head)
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
    lines += factor_lines(factor_info(factors))
    extra = list(extra_lines)
    if extra:
        lines += ["", *extra]

    for m in names:
        df = results[m].sort_values("mu_star", ascending=False, kind="stable")
        lines += ["", f"## {m}", ""]
        rows = []
        for rank, (fac, row) in enumerate(df.iterrows(), start=1):
            ratio = row["sigma"] / row["mu_star"] if row["mu_star"] > 0 else math.nan
            ci0 = finite(row["mu_star_conf"]) and row["mu_star"] - abs(row["mu_star_conf"]) <= 0
            rows.append(
                (
                    rank,
                    f"`{fac}`",
                    f"{fmt_g(row['mu_star'])} ± {fmt_g(row['mu_star_conf'])}",
                    fmt_g(row["mu"]),
                    fmt_g(row["sigma"]),
                    fmt_num(ratio, 2),
                    "CI includes 0" if ci0 else "",
                )
            )
        lines += md_table(("rank", "factor", "mu* ± CI", "mu", "sigma", "sigma/mu*", "flag"), rows)
        if len(df):
            lines += [
                "",
                f"most influential (screening): `{df.index[0]}` "
                f"(mu* = {fmt_g(df['mu_star'].iloc[0])}); sigma/mu* ≳ 1 means a "
                "nonlinear or interacting effect.",
            ]
        p = _plot_morris(df, m, out / f"morris_{slugs[m]}.png")
        lines += ["", f"![{m}: Morris]({p.name})"]
    lines += ["", "Data: `morris_indices.csv`."]
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path
