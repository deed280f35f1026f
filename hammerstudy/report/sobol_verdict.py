"""Reading Sobol' indices: flags, clipping and the verdict on one metric.

:func:`sobol_flags` names what is wrong with one estimate (outside
:data:`INDEX_RANGE`, a CI half-width above :data:`MAX_HALF_WIDTH`, a CI that includes
0); :func:`clip_index` clips an estimate to [0, 1] the way every table and chart shows
it; :func:`sobol_verdict` decides whether the indices of one metric can be trusted at
the design's ``N`` and, if not, at which ``N`` they would be
(:func:`~hammerstudy.study.sensitivity.suggest_n`, the ``1/√N`` scaling).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from ..study.sensitivity import SobolIndices, suggest_n
from .common import DIGITS, column_info, finite, fmt_num

__all__ = ["sobol_flags", "clip_index", "interaction_share", "SobolVerdict", "sobol_verdict",
           "INDEX_RANGE", "MAX_HALF_WIDTH"]

#: Estimates outside this range are flagged: estimator noise, not a property of the model.
INDEX_RANGE = (-0.05, 1.05)
#: CI half-widths above this are flagged: the index cannot be read to one decimal.
MAX_HALF_WIDTH = 0.1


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


def ranked_by_st(table: pd.DataFrame) -> pd.DataFrame:
    return table.sort_values("ST", ascending=False, kind="stable", na_position="last")


def display_index(value: float, conf: float, footnotes: list[str], label: str) -> str:
    if not finite(value):
        return "n/a"
    shown, clipped = clip_index(value)
    text = fmt_num(shown)
    if clipped:
        footnotes.append(f"{label} = {float(value):.{DIGITS}f}")
        text += "†"
    return f"{text} ± {fmt_num(conf)}"


def human_flags(flags: list[str]) -> str:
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
