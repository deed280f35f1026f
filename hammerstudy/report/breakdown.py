"""The breakdown sections of the uncertainty and comparison reports: per option of every
discrete factor the mean and the exceedance probabilities of A(8), and in words every
effect that reverses across another factor's levels
(:mod:`hammerstudy.study.breakdown` computes them).

Files: ``reports/breakdown.csv`` (every option's statistics) and
``reports/interactions.csv`` (every effect within every stratum, reversing or not).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from ..study.breakdown import (
    LOWER_HALF,
    VARIANT,
    Interaction,
    Split,
    Statistic,
    interactions,
    option_breakdown,
)
from ..study.comparison_analysis import Difference
from .common import (
    UNCERTAINTY_DIGITS,
    column_info,
    display_scale,
    display_unit,
    md_table,
    named,
    variant_label,
)

__all__ = ["split_name", "option_name", "statistic_name", "interaction_sentence",
           "breakdown_lines", "interaction_lines", "breakdown_sections", "write_breakdown"]


def split_name(split: Split) -> str:
    """``"hand-arm model (`hav`)"``, ``"blow rate (`tool.speed_bpm`)"``."""
    if split.name == VARIANT:
        return "the variant"
    if split.group:
        return f"{column_info(f'group.{split.name}').name} (`{split.name}`)"
    return named(split.name)


def option_name(split: Split | None, level: str) -> str:
    """An option (or half) of ``split`` in words: ``"6-DOF bent arm, 50 N push"``,
    ``"2 h"``, ``"the lower half of blow rate (below 1830 bpm)"``; a variant's name
    (``split`` None) as it is."""
    if split is None:
        return level
    if split.group:
        return variant_label(f"group.{split.name}", level)
    unit = column_info(split.name).unit
    if split.discrete:
        return f"{level} {unit}".strip()
    where = "below" if level == LOWER_HALF else "at or above"
    return (f"the {level} of {column_info(split.name).name} ({where} its median "
            f"{split.median:.4g} {unit})".replace(" )", ")"))


def statistic_name(statistic: Statistic) -> str:
    """``"P(A(8) > 5 m/s²)"``, ``"the mean A(8) [m/s²]"``."""
    info = column_info(statistic.metric)
    shown, scale = display_unit(info.unit)
    if statistic.is_probability:
        return f"P({info.name} > {statistic.threshold * scale:g} {shown})".replace(" )", ")")
    return f"the mean {info.name}" + (f" [{shown}]" if shown else "")


def _decimals(statistic: Statistic, *differences: Difference) -> int:
    """Decimals that show the narrowest interval among ``differences`` to two
    significant digits (a probability: two decimals)."""
    if statistic.is_probability:
        return 2
    scale = display_scale(statistic.metric)
    halves = [d.half_width * scale for d in differences
              if math.isfinite(d.half_width) and d.half_width > 0]
    if not halves:
        return 3
    return min(6, max(0, UNCERTAINTY_DIGITS - 1 - math.floor(math.log10(min(halves)))))


def _value(statistic: Statistic, x: float, decimals: int) -> str:
    if not math.isfinite(x):
        return "n/a"
    scale = 1.0 if statistic.is_probability else display_scale(statistic.metric)
    return f"{x * scale:.{decimals}f}"


def _difference(statistic: Statistic, d: Difference, decimals: int) -> str:
    if not math.isfinite(d.estimate):
        return "n/a"
    scale = 1.0 if statistic.is_probability else display_scale(statistic.metric)
    text = f"{d.estimate * scale:+.{decimals}f}"
    if math.isfinite(d.low):
        text += f" [{d.low * scale:+.{decimals}f}, {d.high * scale:+.{decimals}f}]"
    return text


def interaction_sentence(item: Interaction, splits: Mapping[str, Split]) -> str:
    """The reversal of ``item`` in words: which effect, on what, each stratum's two
    values and their difference, and the overall effect that averages them."""
    treatment = splits.get(item.treatment)
    across = splits.get(item.across)
    what = (f"{item.option} against {item.reference}" if treatment is None else
            f"{split_name(treatment)}, {option_name(treatment, item.option)} against "
            f"{option_name(treatment, item.reference)}")
    what = what[:1].upper() + what[1:]
    stat = statistic_name(item.statistic)
    where = "" if item.within is None else f" with {item.within}"
    by = "the variant" if across is None else split_name(across)
    decimals = _decimals(item.statistic, *(d for _, d in item.strata))
    parts = []
    for level, d in item.strata:
        place = f"with {level}" if across is None else (
            f"in {option_name(across, level)}" if not across.discrete
            else f"at {option_name(across, level)}")
        parts.append(f"{_value(item.statistic, d.reference, decimals)} → "
                     f"{_value(item.statistic, d.other, decimals)} "
                     f"({_difference(item.statistic, d, decimals)}) {place}")
    overall = _difference(item.statistic, item.overall, decimals)
    if across is None:
        tail = f"Averaged over the variants it is {overall}"
    else:
        tail = (f"Over all {item.overall.rows} "
                f"{'samples' if item.paired else 'rows'} it is {overall}")
    verdict = (", which averages the reversal away." if item.overall.sign == 0 else
               ", which hides that it reverses.")
    return (f"**{what}: its effect on {stat}{where} reverses with {by}:** "
            + "; ".join(parts) + f". {tail}{verdict}")


def _mean_text(mean: float, low: float, high: float, scale: float) -> str:
    if not math.isfinite(mean):
        return "n/a"
    if not (math.isfinite(low) and high > low):
        return f"{mean * scale:.3g}"
    half = (high - low) / 2 * scale
    decimals = min(6, max(0, UNCERTAINTY_DIGITS - 1 - math.floor(math.log10(half))))
    return f"{mean * scale:.{decimals}f} [{low * scale:.{decimals}f}, {high * scale:.{decimals}f}]"


def breakdown_lines(values: Mapping[str, np.ndarray], splits: Sequence[Split],
                    thresholds: Mapping[str, float], metric: str, conf_level: float
                    ) -> tuple[list[str], pd.DataFrame]:
    """The per-option table of every discrete factor: ``values`` maps each variant
    (one, named ``""``, for an uncertainty study) to ``metric`` over the samples;
    ``thresholds`` the EU values by name."""
    frame = option_breakdown(values, splits, list(thresholds.values()), conf_level)
    if frame.empty:
        return [], frame
    info = column_info(metric)
    shown, scale = display_unit(info.unit)
    by_variant = len(values) > 1
    lines = ["## Breakdown by option", "",
             f"Per option of every discrete factor: the rows that ran, the mean {info.name} "
             f"with its {100 * conf_level:.0f} % Student's t interval and the probability "
             "of exceeding each EU value with its Wilson interval"
             + (", under each variant." if by_variant else ".") + " A marginal figure "
             "averages over the other factors: where an option's effect reverses with "
             "another factor, the next section says so.", ""]
    split_of = {s.name: s for s in splits}
    for name, rows in frame.groupby("factor", sort=False):
        split = split_of[name]
        lines += [f"### {split_name(split)[0].upper()}{split_name(split)[1:]}", ""]
        table = []
        for _, r in rows.iterrows():
            cells = [option_name(split, r.option) + (" (reference)" if r.reference else "")]
            if by_variant:
                cells.append(r.variant)
            mean = _mean_text(r["mean"], r.mean_low, r.mean_high, scale)
            cells += [int(r.rows), mean]
            for t in thresholds.values():
                p = r[f"p_{t:g}"]
                cells.append("n/a" if not math.isfinite(p) else
                             f"{p:.2f} [{r[f'low_{t:g}']:.2f}, {r[f'high_{t:g}']:.2f}]")
            table.append(cells)
        header = ["option", *(["variant"] if by_variant else []), "rows",
                  f"mean {info.name} [{shown}]",
                  *[f"P({info.name} > {t * scale:g} {shown}), EU {n}"
                    for n, t in thresholds.items()]]
        lines += [*md_table(header, table), ""]
    return lines, frame


def interaction_lines(values: Mapping[str, Mapping[str, np.ndarray]], splits: Sequence[Split],
                      statistics: Sequence[Statistic], conf_level: float
                      ) -> tuple[list[str], list[Interaction]]:
    """The section naming every effect that reverses (``values``: metric → variant →
    array over the samples)."""
    found = interactions(values, splits, statistics, conf_level)
    if not found:
        return [], found
    reversing = [i for i in found if i.reverses]
    split_of = {s.name: s for s in splits}
    lines = ["## Effects that reverse", "",
             "Every effect — " + ("of each variant against each other one (paired: the "
                                 "same samples), and " if len(next(iter(values.values())))
                                 > 1 else "")
             + "of each discrete factor's option against the configured (or first) one — "
             "is estimated within each option of every other discrete factor"
             + (", within each variant" if len(next(iter(values.values()))) > 1 else "")
             + " and within each half of every continuous factor's distribution (below "
             "and above its median). An effect *reverses* where its "
             f"{100 * conf_level:.0f} % interval lies above 0 in one and below 0 in "
             "another. Each effect is *value of the reference → value of the other "
             "(difference [interval])*. Every effect in every stratum is in "
             "`reports/interactions.csv`.", ""]
    if not reversing:
        lines += [f"No effect reverses ({len(found)} effects checked on "
                  + ", ".join(dict.fromkeys(statistic_name(s) for s in statistics))
                  + ").", ""]
    else:
        lines += [f"* {interaction_sentence(i, split_of)}" for i in reversing] + [""]
    return lines, found


def breakdown_sections(values: Mapping[str, Mapping[str, np.ndarray]], splits: Sequence[Split],
                       out: Path, *, metric: str, thresholds: Mapping[str, float],
                       conf_level: float) -> tuple[list[str], list[Interaction]]:
    """The breakdown of ``metric`` by option and the effects that reverse (on the mean
    of every metric of ``values`` and on P(``metric`` > each threshold)), and every
    effect checked; writes their CSVs into ``out``. ``values``: metric → variant →
    array over the samples."""
    table, frame = breakdown_lines(values[metric], splits, thresholds, metric, conf_level)
    statistics = [*(Statistic(m) for m in values),
                  *(Statistic(metric, t) for t in thresholds.values())]
    effects, found = interaction_lines(values, splits, statistics, conf_level)
    write_breakdown(out, frame, found)
    return table + effects, found


def write_breakdown(out: Path, frame: pd.DataFrame, found: Sequence[Interaction]) -> None:
    """``reports/breakdown.csv`` and ``reports/interactions.csv`` under ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    if not frame.empty:
        frame.to_csv(out / "breakdown.csv", index=False)
    records = [r for i in found for r in i.record()]
    if records:
        pd.DataFrame(records).to_csv(out / "interactions.csv", index=False)
