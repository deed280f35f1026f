"""The report of a comparison study (``report.md`` beside its store): per metric each
variant's distribution, the paired difference of every two variants with its interval
beside the one two separate studies of the same size would give, the share of samples
where one variant gives less, the probability of exceeding the EU exposure values per
variant, the regime shares per variant, the breakdown by option and the effects that
reverse with another factor.

Files: ``report.md``; ``pairs_<a>_<b>.png`` (A(8) of every sample under two variants,
one against the other); ``reports/statistics.csv``, ``reports/differences.csv``,
``reports/exceedance.csv``, ``reports/breakdown.csv`` and ``reports/interactions.csv``
(kept out of the store's row tree).
"""

from __future__ import annotations

import itertools
import logging
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from ..sim.catalogue import known_metrics
from ..study.breakdown import VARIANT, splits_of
from ..study.compare import ComparisonRun, variant_values
from ..study.comparison_analysis import (
    Difference,
    independent_proportion_difference,
    paired_mean_difference,
    paired_proportion_difference,
    share_less,
    unpaired_mean_difference,
)
from ..study.execute import failure_summary
from ..study.store import VARIANT_COLUMN
from ..study.uncertainty_analysis import (
    Exceedance,
    bootstrap_statistics,
    category_probabilities,
    exceedance,
)
from .breakdown import breakdown_sections, interaction_sentence
from .common import (
    REGIME_NAMES,
    check_metrics,
    column_info,
    display_label,
    display_scale,
    display_unit,
    md_table,
    orbit_name,
    pyplot,
    rounded_pair,
    save_figure,
    slug,
)
from .exposure import AXIS_COLUMN, validation_line
from .uncertainty import (
    ALWAYS,
    EXPOSURE_METRIC,
    THRESHOLDS,
    TIME_TO,
    factors_section,
    reading_verdicts,
)

__all__ = ["write_comparison_report", "pair_differences"]

log = logging.getLogger("hammerstudy")


def _prob(p: float, low: float, high: float) -> str:
    return "n/a" if not math.isfinite(p) else f"{p:.3f} [{low:.3f}, {high:.3f}]"


def _scaled(metric: str, d: Difference, signed: bool = True) -> str:
    """A difference (or a mean, ``signed`` False) with its interval, in the metric's
    display unit, rounded to its interval."""
    if not math.isfinite(d.estimate):
        return "n/a"
    scale = display_scale(metric)
    half = d.half_width * scale if math.isfinite(d.half_width) else math.nan
    text, _ = rounded_pair(d.estimate * scale, half)
    lo, _ = rounded_pair(d.low * scale, half)
    hi, _ = rounded_pair(d.high * scale, half)
    if signed:
        text, lo, hi = (_signed(t) for t in (text, lo, hi))
    return f"{text} [{lo}, {hi}]" if math.isfinite(half) else text


def _signed(text: str) -> str:
    """``"+0.12"``, ``"-0.12"``; a value that rounds to zero is ``"+0.0"``, not
    ``"-0.0"``."""
    if text.startswith("-") and float(text) == 0.0:
        text = text[1:]
    return text if text.startswith("-") else "+" + text


def _probability_difference(d: Difference) -> str:
    if not math.isfinite(d.estimate):
        return "n/a"
    return f"{d.estimate:+.3f} [{d.low:+.3f}, {d.high:+.3f}]"


def pair_differences(values: dict[str, np.ndarray], reference: str, other: str, metric: str,
                     conf_level: float) -> dict:
    """The mean difference of ``other`` against ``reference`` on ``metric``: paired, as
    two separate studies would give it, and the share of samples where ``other`` gives
    less (a record for ``differences.csv``)."""
    a, b = values[reference], values[other]
    paired = paired_mean_difference(a, b, conf_level)
    unpaired = unpaired_mean_difference(a, b, conf_level)
    less = share_less(a, b, conf_level)
    return {"reference": reference, "other": other, "metric": metric, "statistic": "mean",
            "pairs": paired.rows, "paired": paired, "unpaired": unpaired, "less": less}


def _difference_record(item: dict) -> dict:
    p, u = item["paired"], item["unpaired"]
    record = {k: item[k] for k in ("reference", "other", "metric", "statistic", "pairs")}
    record.update(paired=p.estimate, paired_low=p.low, paired_high=p.high,
                  unpaired=u.estimate, unpaired_low=u.low, unpaired_high=u.high,
                  width_ratio=(p.half_width / u.half_width if u.half_width > 0
                               else math.nan))
    less = item.get("less")
    if less is not None:
        record.update(share_less=less.p, share_less_low=less.low,
                      share_less_high=less.high, ties=less.ties)
    return record


def _width_ratio(paired: Difference, unpaired: Difference) -> str:
    if not (paired.half_width > 0 and unpaired.half_width > 0):
        return "n/a"
    return f"{paired.half_width / unpaired.half_width:.2f}"


def _statistics_section(run: ComparisonRun, metrics: Sequence[str],
                        values: dict[str, dict[str, np.ndarray]]
                        ) -> tuple[list[str], pd.DataFrame, list[dict]]:
    s, names = run.settings, run.plan.names
    lines = ["## Each metric under each variant", "",
             "Per metric: each variant's mean, sd and 5/50/95 % quantiles "
             f"[{100 * s.conf_level:.0f} % percentile-bootstrap interval, "
             f"{s.num_resamples} resamples] over its rows that ran; then for every two "
             "variants the **paired** difference of the means "
             "(the same samples under both: Student's t on the per-sample differences) "
             "beside the interval **two separate studies** of the same size would give "
             "(Welch's t on the two sets of rows as if they were independent), the ratio of "
             "their half-widths (what the pairing buys: below 1 the paired interval is "
             "narrower), and the share of the samples in which the later variant gives "
             "less (Wilson interval; a tie counts as not less).", ""]
    records, differences = [], []
    for m in metrics:
        info = column_info(m)
        shown, scale = display_unit(info.unit)
        table = []
        for name in names:
            stats = bootstrap_statistics(values[m][name], num_resamples=s.num_resamples,
                                         conf_level=s.conf_level, seed=s.seed)
            row = [name]
            for k in stats.index:
                est, lo, hi = stats.loc[k]
                row.append("n/a" if not math.isfinite(est) else
                           f"{est * scale:.4g} [{lo * scale:.4g}, {hi * scale:.4g}]")
                records.append({"variant": name, "metric": m, "statistic": k,
                                "estimate": est, "low": lo, "high": hi})
            table.append(row)
        unit = f" [{shown}]" if shown else ""
        lines += [f"### {info.name}{unit} (`{m}`)", "",
                  *md_table(["variant", "mean", "sd", "5 %", "median", "95 %"], table), ""]
        pair_rows = []
        for i, j in itertools.combinations(range(len(names)), 2):
            item = pair_differences(values[m], names[i], names[j], m, s.conf_level)
            differences.append(item)
            p, u, less = item["paired"], item["unpaired"], item["less"]
            pair_rows.append([f"{names[j]} − {names[i]}", p.rows, _scaled(m, p),
                              _scaled(m, u), _width_ratio(p, u),
                              _prob(less.p, less.low, less.high)
                              + (f" ({less.ties} ties)" if less.ties else "")])
        lines += [*md_table(["difference", "pairs", f"paired{unit} [CI]",
                             f"two separate studies{unit} [CI]", "half-width ratio",
                             "share of samples lower"], pair_rows), ""]
    return lines, pd.DataFrame(records), differences


def _exceedances(run: ComparisonRun, a8: dict[str, np.ndarray], a8_ci: dict[str, np.ndarray]
                 ) -> dict[str, dict[str, Exceedance]]:
    return {name: {event: exceedance(a8[name], a8_ci[name], t, conf_level=run.settings.conf_level)
                   for event, t in THRESHOLDS.items()} for name in run.plan.names}


def _exceedance_section(run: ComparisonRun, a8: dict[str, np.ndarray],
                        results: dict[str, dict[str, Exceedance]]
                        ) -> tuple[list[str], list[dict]]:
    s, names = run.settings, run.plan.names
    rows = []
    for name in names:
        for event, e in results[name].items():
            note = ("converged" if e.converged else
                    f"not converged: raise study.n to about {e.rows_needed}")
            rows.append([name, f"A(8) > {e.threshold:g} m/s² (EU {event})",
                         f"{e.exceeding} of {e.ran}", _prob(e.p, e.low, e.high),
                         f"[{e.bound_low:.3f}, {e.bound_high:.3f}] ({e.undecided} undecided)",
                         note])
    lines = ["## Probability of exceeding the EU exposure values", "",
             "Per variant, over its rows that ran, with its "
             f"{100 * s.conf_level:.0f} % Wilson interval; the bounds are over every row "
             "of the variant, counting as undecided each failed row and each row whose "
             "A(8) lies within its own 95 % half-width of the value. Then for every two "
             "variants the difference of the probabilities, paired (Newcombe's interval "
             "for paired proportions) beside what two separate studies would give "
             "(Newcombe's for independent ones).", "",
             *md_table(["variant", "event", "rows", "probability [CI]",
                        "bounds over all rows", "convergence"], rows), ""]
    records, table = [], []
    for i, j in itertools.combinations(range(len(names)), 2):
        for t in THRESHOLDS.values():
            a, b = a8[names[i]], a8[names[j]]
            p = paired_proportion_difference(a, b, t, s.conf_level)
            u = independent_proportion_difference(a, b, t, s.conf_level)
            table.append([f"{names[j]} − {names[i]}", f"A(8) > {t:g} m/s²", p.rows,
                          _probability_difference(p), _probability_difference(u),
                          _width_ratio(p, u)])
            records.append({"reference": names[i], "other": names[j], "metric": EXPOSURE_METRIC,
                            "statistic": f"P(> {t:g})", "pairs": p.rows, "paired": p,
                            "unpaired": u})
    lines += [*md_table(["difference", "event", "pairs", "paired [CI]",
                         "two separate studies [CI]", "half-width ratio"], table), ""]
    return lines, records


def _reading_section(run: ComparisonRun, values: dict[str, dict[str, np.ndarray]],
                     a8_ci: dict[str, np.ndarray], frame: pd.DataFrame) -> list[str]:
    """The exceedances of every variant under every reading of a_hw (the axis factor's
    ends, the laboratory-scaled a_hw): what the model cannot say."""
    s, names, n = run.settings, run.plan.names, len(run.sample.rows)
    axis = variant_values(frame, n, names, AXIS_COLUMN)
    readings = {name: reading_verdicts(
        values[EXPOSURE_METRIC][name], a8_ci[name],
        {event: values[metric][name] for event, metric in TIME_TO.items()}, axis[name],
        conf_level=s.conf_level, num_resamples=s.num_resamples, seed=s.seed)
        for name in names}
    header = ["reading", *[f"P(A(8) > {t:g}), {name}" for t in THRESHOLDS.values()
                           for name in names]]
    rows = []
    for k, reading in enumerate(readings[names[0]]):
        cells = [reading.label]
        for event in THRESHOLDS:
            for name in names:
                e = readings[name][k].exceedances[event]
                cells.append(_prob(e.p, e.low, e.high))
        rows.append(cells)
    return ["What the model cannot say, beside it: each variant's probabilities with "
            "a_hv = axis factor × a_hw at the ends of the range ISO 5349-1 allows for one "
            "axis, and with a_hw scaled by the laboratory ratio. " + validation_line(), "",
            *md_table(header, rows), ""]


def _regime_section(run: ComparisonRun, frame: pd.DataFrame) -> list[str]:
    s, names, n = run.settings, run.plan.names, len(run.sample.rows)
    lines = ["## Regimes and orbits per variant", "",
             f"Share of each variant's {n} rows with each label [{100 * s.conf_level:.0f} "
             "% Wilson interval]; a row that did not run counts as failed.", ""]
    for column, label in (("regime", lambda k: REGIME_NAMES.get(k, k)), ("orbit", orbit_name)):
        table, order = {}, []
        for name in names:
            rows = frame[frame[VARIANT_COLUMN] == name] if not frame.empty else frame
            labels = rows[column].where(rows["status"] != "failed", "failed").fillna("failed") \
                if column in rows else pd.Series(dtype=object)
            shares = category_probabilities([*labels.tolist(), *["failed"] * (n - len(rows))],
                                            s.conf_level)
            table[name] = shares
            order += [k for k in shares.index if k not in order]
        cells = [[label(k), *[(f"{int(table[v].loc[k, 'rows'])}: "
                               + _prob(*table[v].loc[k, ['p', 'low', 'high']]))
                              if k in table[v].index else "0"
                              for v in names]] for k in order]
        lines += [*md_table([column, *names], cells), ""]
    return lines


def _pair_figure(run: ComparisonRun, a8: dict[str, np.ndarray], reference: str, other: str,
                 path: Path) -> Path:
    """A(8) of every sample under ``other`` against ``reference``: a point per sample
    (coloured by the first discrete factor's option), the diagonal (no difference) and
    the EU values."""
    plt = pyplot()
    x, y = a8[reference], a8[other]
    ok = np.isfinite(x) & np.isfinite(y)
    fig, ax = plt.subplots(figsize=(6.0, 6.0))
    discrete = [sp for sp in splits_of(run.sample) if sp.discrete]
    if discrete:
        from .breakdown import option_name, split_name

        split = discrete[0]
        for k, level in enumerate(split.levels):
            mask = ok & split.mask(k)
            ax.scatter(x[mask], y[mask], s=14, alpha=0.75,
                       label=f"{split_name(split)}: {option_name(split, level)}")
    else:
        ax.scatter(x[ok], y[ok], s=14, alpha=0.75, label=f"{int(ok.sum())} samples")
    both = np.r_[x[ok], y[ok]]
    lo, hi = (float(both.min()), float(both.max())) if both.size else (0.0, 1.0)
    pad = 0.05 * (hi - lo or 1.0)
    ax.plot([lo - pad, hi + pad], [lo - pad, hi + pad], color="0.3", lw=1,
            label="no difference")
    for (name, t), style in zip(THRESHOLDS.items(), ("--", ":"), strict=True):
        if lo - pad <= t <= hi + pad:
            ax.axvline(t, color="crimson", ls=style, lw=0.8, label=f"EU {name} {t:g} m/s²")
            ax.axhline(t, color="crimson", ls=style, lw=0.8)
    ax.set_xlabel(f"{display_label(EXPOSURE_METRIC)}, {reference}")
    ax.set_ylabel(f"{display_label(EXPOSURE_METRIC)}, {other}")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=2,
              frameon=False)
    ax.set_title(f"A(8) per sample: {other} against {reference}", fontsize=11,
                 fontweight="bold")
    fig.text(0.995, 0.002, f"comparison study {run.study_id}", fontsize=7, color="0.45",
             ha="right", va="bottom")
    return save_figure(fig, path)


def _verdict_lines(run: ComparisonRun, differences: list[dict], probability: list[dict],
                   results: dict[str, dict[str, Exceedance]], reversals: list[str]
                   ) -> list[str]:
    names = run.plan.names
    lines = ["## Verdict", ""]
    for i, j in itertools.combinations(range(len(names)), 2):
        ref, other = names[i], names[j]
        (item,) = [d for d in differences if d["metric"] == EXPOSURE_METRIC
                   and d["reference"] == ref and d["other"] == other]
        p, u, less = item["paired"], item["unpaired"], item["less"]
        text = (f"* **{other} against {ref}:** A(8) {_scaled(EXPOSURE_METRIC, p)} m/s² on "
                f"average over {p.rows} samples (two separate studies of the same size "
                f"would give {_scaled(EXPOSURE_METRIC, u)}); lower than with {ref} in "
                f"{_prob(less.p, less.low, less.high)} of the samples.")
        for event, t in THRESHOLDS.items():
            (pd_,) = [d for d in probability if d["reference"] == ref and d["other"] == other
                      and d["statistic"] == f"P(> {t:g})"]
            a, b = results[ref][event], results[other][event]
            text += (f" P(A(8) > {t:g} m/s², the EU {event}) {a.p:.3f} → {b.p:.3f}: "
                     f"{_probability_difference(pd_['paired'])} (separate studies: "
                     f"{_probability_difference(pd_['unpaired'])}).")
        lines.append(text)
    if reversals:
        lines += ["", "The difference is not one number: it reverses with another factor, "
                  "so the average above hides it.", ""]
        lines += [f"* {r}" for r in reversals]
    return [*lines, ""]


def write_comparison_report(run: ComparisonRun) -> Path:
    """Analyse ``run`` and write its report; returns the path of ``report.md``."""
    frame, root, s = run.frame, Path(run.root), run.settings
    n, names = len(run.sample.rows), run.plan.names
    summary = failure_summary(frame)
    if frame.empty or (frame["status"] == "failed").all():
        raise ValueError(f"study {run.study_id}: every one of its {n * len(names)} rows "
                         f"failed ({summary or 'none stored'}); nothing to analyse")
    metrics = list(dict.fromkeys([*ALWAYS, *run.study_file.outputs]))
    check_metrics(metrics, [c for c in frame.columns if c in known_metrics()])
    values = {m: variant_values(frame, n, names, m) for m in metrics}
    a8 = values[EXPOSURE_METRIC]
    a8_ci = variant_values(frame, n, names, f"{EXPOSURE_METRIC}_ci95")
    out = root / "reports"
    out.mkdir(exist_ok=True)
    stat_lines, statistics, differences = _statistics_section(run, metrics, values)
    results = _exceedances(run, a8, a8_ci)
    exceed_lines, probability = _exceedance_section(run, a8, results)
    splits = splits_of(run.sample)
    breakdown, found = breakdown_sections(values, splits, out, metric=EXPOSURE_METRIC,
                                          thresholds=THRESHOLDS, conf_level=s.conf_level)
    split_of = {sp.name: sp for sp in splits}
    reversals = [interaction_sentence(i, split_of) for i in found
                 if i.treatment == VARIANT and i.reverses and i.statistic.metric ==
                 EXPOSURE_METRIC]
    wall = float(frame["wall_time_s"].sum()) if "wall_time_s" in frame else math.nan
    ran = int((frame["status"] != "failed").sum())
    lines = [f"# Comparison study {run.study_id}", ""]
    if run.study_file.description:
        lines += [" ".join(run.study_file.description.split()), ""]
    lines += [f"{n} samples (`study.n`) of the factors' distributions, a scrambled Sobol' "
              f"sample (seed {s.seed}), each run under each of the {len(names)} variants "
              f"(common random numbers): {n * len(names)} rows, {ran} ran, simulated in "
              f"{wall:.0f} s of worker time in all."
              + (f" **Failed runs:** {summary}." if summary else ""), ""]
    lines += _verdict_lines(run, differences, probability, results, reversals)
    lines += _reading_section(run, values, a8_ci, frame)
    lines += ["## Variants", "",
              *md_table(["variant", "overrides (after the study file's and the command "
                         "line's)"],
                        [[v.name, " ".join(f"`{o}`" for o in v.overrides) or "none"]
                         for v in run.plan.variants]), ""]
    lines += factors_section(run.factors)
    figures = []
    for i, j in itertools.combinations(range(len(names)), 2):
        path = root / f"pairs_{slug(names[i])}_{slug(names[j])}.png"
        _pair_figure(run, a8, names[i], names[j], path)
        figures.append(f"[{names[j]} against {names[i]}]({path.name})")
    lines += exceed_lines + ["A(8) of every sample under two variants, one against the "
                             "other: " + ", ".join(figures) + ".", ""]
    lines += stat_lines + _regime_section(run, frame) + breakdown
    statistics.to_csv(out / "statistics.csv", index=False)
    pd.DataFrame([_difference_record(d) for d in [*differences, *probability]]).to_csv(
        out / "differences.csv", index=False)
    pd.DataFrame([{"variant": name, "event": f"a8>{e.threshold:g}",
                   **{k: getattr(e, k) for k in ("exceeding", "ran", "total", "p", "low",
                                                 "high", "undecided", "bound_low",
                                                 "bound_high")}}
                  for name in names for e in results[name].values()]).to_csv(
        out / "exceedance.csv", index=False)
    path = root / "report.md"
    path.write_text("\n".join(lines) + "\n")
    log.info("study %s: report %s", run.study_id, path)
    return path
