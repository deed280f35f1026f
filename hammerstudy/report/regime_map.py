"""The "Regime map" section of a design report: which regime each run ended in, and
which factors decide whether it reaches the working cycle.

:func:`regime_map_lines` writes the section (shares, a Monte Carlo filtering table
from :func:`~hammerstudy.study.given_data.regime_sensitivity`, a scatter over the two
strongest factors coloured by regime, the runs without a period ringed by orbit:
:func:`orbit_marks`); :func:`design_clusters` gives the design block of every row, so
that the permutation test moves whole Saltelli blocks or Morris trajectories.

The map's classes are the regimes (the split it explains is *working vs not*); the
orbit label is a second property of a run, so a chaotic or quasi-periodic run keeps its
regime's marker and gets a ring of its orbit's colour around it
(:data:`~hammerstudy.report.common.ORBIT_STYLE`), with its own legend entry
("chaotic motion (3 runs)"): those runs' values are long-run means with an error.
The axes are in display units (kPa, mm: :func:`~hammerstudy.report.common.display_label`)
without offset text, and the figure carries the study's description as its title
when one is given.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from .common import (
    MARKED_ORBITS,
    REGIME_STYLE,
    borderline_mask,
    column_info,
    column_label,
    display_label,
    display_scale,
    finite,
    fmt_num,
    fmt_value,
    labels_of,
    md_table,
    orbit_style,
    plain_axes,
    pyplot,
    regime_share_lines,
    regime_style,
    save_figure,
    short_label,
    title_figure,
    working_mask,
)

__all__ = ["regime_map_lines", "regime_map_figure", "frame_factor_columns", "design_clusters",
           "orbit_marks"]


# --------------------------------------------------------------------------------------
# which factors drive the regime
# --------------------------------------------------------------------------------------
def frame_factor_columns(frame: pd.DataFrame, factors: Iterable[str]) -> dict[str, str]:
    """Factor name → its column in ``frame`` (the name itself or ``cfg.<name>``);
    factors without a numeric column are left out."""
    out = {}
    for f in factors:
        for col in (f, f"cfg.{f}"):
            if col in frame.columns and pd.api.types.is_numeric_dtype(frame[col]) and not (
                    pd.api.types.is_bool_dtype(frame[col])):
                out[f] = col
                break
    return out


def orbit_marks(frame: pd.DataFrame) -> list[tuple[str, pd.Series]]:
    """The rows the maps ring, one ``(orbit label, row mask)`` per label of
    :data:`~hammerstudy.report.common.MARKED_ORBITS` that occurs (``quasi_periodic``,
    ``chaotic``), failed rows never; ``[]`` without an ``orbit`` column."""
    if "orbit" not in frame.columns:
        return []
    labels = labels_of(frame, "orbit")
    out = []
    for k in MARKED_ORBITS:
        mask = labels.eq(k)
        if mask.any():
            out.append((k, mask))
    return out


def _runs(n: int) -> str:
    return f"{n} run{'' if n == 1 else 's'}"


def _scaled(values: pd.Series, scale: float) -> pd.Series:
    """The values in the axis' display unit (unscaled when the unit stays)."""
    return values if scale == 1.0 else pd.to_numeric(values, errors="coerce") * scale


def regime_map_figure(frame: pd.DataFrame, x: str, y: str, *, units: Mapping[str, str] = {},
                      title: str = "Regime of each run over the two factors that separate "
                      "them best", ax: Any = None, description: str = "",
                      study_id: str = ""):
    """Scatter of the rows over the factor columns ``x`` and ``y``, one colour and marker
    per regime (failed rows as grey crosses), the quasi-periodic and the chaotic runs
    each ringed in their own colour and marker (:func:`orbit_marks`), the rows whose
    orbit label is borderline dotted in black, with a legend
    (``"working cycle (12)"``, ``"chaotic motion (3 runs)"``); the axes in display units
    (mm, kPa) without offset text, the study's ``description`` as the figure's title when
    given. Returns the figure (drawn into ``ax`` when given)."""
    if ax is None:
        _, ax = pyplot().subplots(figsize=(7.5, 5.0))
    fig = ax.figure
    sx, sy = display_scale(x, units.get(x)), display_scale(y, units.get(y))
    labels = labels_of(frame, "regime")
    order = [k for k in REGIME_STYLE if k in set(labels)] + sorted(
        set(labels) - set(REGIME_STYLE))
    for k in order:
        sel = frame[labels == k]
        colour, marker, name = regime_style(k)
        hollow = marker in ("o", "s", "^", "v", "D") and k != "working"
        # a line marker ("x", "+") has no face: its colour is its only colour
        paint = ({"c": colour} if marker in ("x", "+") else
                 {"c": "none" if hollow else colour, "edgecolors": colour})
        ax.scatter(_scaled(sel[x], sx), _scaled(sel[y], sy), marker=marker,
                   s=26 if k == "working" else 40, linewidths=1.2,
                   alpha=0.55 if k == "working" else 0.9,
                   label=f"{name} ({len(sel)})", zorder=2 if k == "working" else 3, **paint)
    marks = orbit_marks(frame)
    for k, mask in marks:
        sel = frame[mask]
        colour, marker, name = orbit_style(k)
        ax.scatter(_scaled(sel[x], sx), _scaled(sel[y], sy), marker=marker, s=130,
                   facecolors="none", edgecolors=colour,
                   linewidths=1.4, zorder=4, label=f"{name} ({_runs(len(sel))})")
    border = borderline_mask(frame) & labels.ne("failed")
    if border.any():
        sel = frame[border]
        ax.scatter(_scaled(sel[x], sx), _scaled(sel[y], sy), marker=".", s=14, c="black",
                   zorder=5, label=f"borderline label ({_runs(int(border.sum()))}, "
                   f"{100 * border.mean():.0f} %)")
    ax.set_xlabel(display_label(x, units.get(x)))
    ax.set_ylabel(display_label(y, units.get(y)))
    ax.set_title(title, fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0),
              title="regime; ringed: no period" if marks else "regime", title_fontsize=8)
    title_figure(fig, description, study_id)
    plain_axes(ax)
    return fig


def design_clusters(frame: pd.DataFrame, block: int | None) -> np.ndarray | None:
    """The design block of every row (``sample_index // block``: the Saltelli blocks
    of a Sobol' design, the trajectories of a Morris design), or None when the rows
    are not the whole design in blocks of ``block``."""
    if not block or block < 2 or len(frame) % block:
        return None
    idx = (frame["sample_index"].to_numpy() if "sample_index" in frame.columns
           else np.arange(len(frame)))
    try:
        idx = idx.astype(int)
    except (TypeError, ValueError):
        return None
    if sorted(idx.tolist()) != list(range(len(frame))):
        return None
    return idx // block


def regime_map_lines(
    out: Path,
    frame: pd.DataFrame,
    factors: Iterable[str],
    *,
    units: Mapping[str, str] | None = None,
    clusters: Any = None,
    png: str = "regime_map.png",
    min_rows: int = 5,
    seed: int | None = 0,
    conditional: bool = False,
    blocks: str = "design blocks",
    description: str = "",
    study_id: str = "",
) -> list[str]:
    """The "Regime map" section: the share of each regime and orbit, the factors that
    decide whether a run reaches the working cycle (Monte Carlo filtering,
    :func:`~hammerstudy.study.given_data.regime_sensitivity`) and a scatter over the
    two strongest of them coloured by regime (``png`` in ``out``).

    ``factors`` are names (``tool.speed_bpm``) or columns of ``frame``; ``units``
    gives units of factors without a declaration; ``clusters`` (design block per row,
    :func:`design_clusters`) makes the permutation test move whole blocks (named
    ``blocks`` in the text: "design blocks", "trajectories"); ``conditional`` says
    that the report has conditional indices over the working runs; ``description``
    and ``study_id`` title the scatter (:func:`regime_map_figure`).
    """
    from ..study.given_data import regime_sensitivity

    units = dict(units or {})
    if frame.empty or ("regime" not in frame.columns and "status" not in frame.columns):
        return []
    lines = ["", "## Regime map", ""]
    lines.append(
        "Which regime each run ended in, and which factors decide whether it reaches the "
        "working cycle. The indices below are computed over all runs, weak regimes "
        "included" + ("; the conditional indices use the working runs only." if conditional
                      else "."))
    lines += regime_share_lines(frame)
    ran = (frame["status"].astype(object).ne("failed") if "status" in frame.columns
           else pd.Series(True, index=frame.index)).to_numpy(dtype=bool)
    cols = frame_factor_columns(frame, factors)
    working = working_mask(frame).to_numpy(dtype=bool)
    n_w, n_o = int((working & ran).sum()), int((~working & ran).sum())
    lines.append("")
    if not cols:
        lines.append("No factor columns in the rows: no regime sensitivity.")
        return lines
    if n_o == 0:
        lines.append(f"Every one of the {n_w} runs that ran reached the working cycle: no "
                     "factor changes the regime over these ranges.")
        return lines
    if n_w == 0:
        lines.append(f"None of the {n_o} runs reached the working cycle: no regime "
                     "sensitivity (nothing to compare with).")
        return lines
    if min(n_w, n_o) < min_rows:
        lines.append(f"Only {min(n_w, n_o)} runs on one side of the split ({n_w} working, "
                     f"{n_o} not): too few for a regime sensitivity (need {min_rows}).")
        return lines
    X = frame[list(cols.values())].to_numpy(dtype=float)
    rs = regime_sensitivity(X, working, names=list(cols), valid=ran, clusters=clusters,
                            seed=seed)
    rs.assign(factor_label=[column_label(f, units.get(f)) for f in rs.index]).to_csv(
        Path(out) / "regime_sensitivity.csv")
    alpha = 0.05 / len(cols)
    rows = []
    for rank, (f, r) in enumerate(rs.iterrows(), start=1):
        info = column_info(f, units.get(f))
        drives = finite(r["p_value"]) and r["p_value"] < alpha
        where = ""
        if drives and r["median_other"] != r["median_behavioural"]:
            where = (" (other regimes at lower values)" if r["median_other"]
                     < r["median_behavioural"] else " (other regimes at higher values)")
        rows.append((rank, info.name, f"`{f}`", fmt_num(r["ks"], 2),
                     f"{r['p_value']:.2g}" if finite(r["p_value"]) else "n/a",
                     fmt_value(r["median_behavioural"], info.unit),
                     fmt_value(r["median_other"], info.unit),
                     ("drives the regime" + where) if drives else ""))
    how = (f"labels moved by whole {blocks}, whose rows share coordinates"
           if rs.attrs.get("clustered") else "labels permuted over the rows")
    lines += [
        f"Regional sensitivity (Monte Carlo filtering, Hornberger & Spear 1981) of the "
        f"regime indicator *working vs not* over the {n_w + n_o} runs that ran ({n_w} "
        f"working, {n_o} in other regimes): for each factor, the Kolmogorov-Smirnov "
        f"distance D between its values in the working runs and in the others (0: the "
        f"regime does not depend on it; 1: the two groups do not overlap), and the share "
        f"of {rs.attrs.get('num_permutations')} permutations ({how}) with a D at least as "
        f"large (p-value). *drives the regime*: p < {alpha:.2g} (0.05 shared over the "
        f"{len(cols)} factors). Data, with the Cramér-von Mises statistic of "
        "`SALib.analyze.rsa`: `regime_sensitivity.csv`.",
        "",
        *md_table(("rank", "factor", "key", "KS distance D", "p-value", "median, working",
                   "median, other regimes", "verdict"), rows),
    ]
    drivers = [f for f, r in rs.iterrows() if finite(r["p_value"]) and r["p_value"] < alpha]
    lines.append("")
    if drivers:
        lines.append("**The regime is driven by** " + ", ".join(
            f"{short_label(f)} (D = {fmt_num(rs.loc[f, 'ks'], 2)})" for f in drivers) + ".")
    else:
        lines.append("No factor separates the working runs from the others clearly "
                     f"(no p < {alpha:.2g}): at this sample size the regime changes look "
                     "scattered over the design space.")
    top = [f for f in rs.index if finite(rs.loc[f, "ks"])][:2]
    if len(top) == 2:
        fig = regime_map_figure(frame, cols[top[0]], cols[top[1]],
                                units={cols[f]: units.get(f, "") for f in top},
                                description=description, study_id=study_id)
        path = save_figure(fig, Path(out) / png)
        lines += ["", f"![regime of each run over {short_label(top[0])} and "
                      f"{short_label(top[1])}]({path.name})"]
        ringed = [f"the {_runs(int(mask.sum()))} of {orbit_style(k)[2]} in "
                  f"{orbit_style(k)[0]}" for k, mask in orbit_marks(frame)]
        if ringed:
            lines += ["", "Ringed on the map: " + " and ".join(ringed) + ", motions without a "
                      "period whose metrics are long-run means with a 95 % CI, not the "
                      "values of one period."]
        if borderline_mask(frame).any():
            lines += ["", "Dotted in black: the rows whose orbit label is borderline."]
    return lines
