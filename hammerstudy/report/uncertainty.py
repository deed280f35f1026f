"""The report of an uncertainty study (``report.md`` beside its store): the output
metrics' distributions, the probability of exceeding the EU exposure values with its
interval, the regime probabilities, which factor decides an exceedance, and a checked
surrogate's estimate for small probabilities.

Files: ``report.md``; ``ecdf_<metric>.png`` (the empirical CDF with its simultaneous
95 % band); ``reports/statistics.csv``, ``reports/exceedance.csv`` and
``reports/ranking.csv`` (kept out of the store's row tree, so a query over
``<store>/**/*.parquet`` does not take them for rows).
"""

from __future__ import annotations

import logging
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from ..metrics.exposure import (
    EU_ACTION_VALUE_M_S2,
    EU_LIMIT_VALUE_M_S2,
    axis_factor_range,
)
from ..sim.catalogue import known_metrics
from ..study.breakdown import splits_of
from ..study.distributions import UncertainFactor, sample_uncertain
from ..study.execute import failure_summary
from ..study.surrogate import (
    MAX_NOT_WORKING_SHARE,
    SurrogateExceedance,
    fit_surrogate,
    surrogate_exceedance,
)
from ..study.uncertainty import UncertaintyRun, aligned
from ..study.uncertainty_analysis import (
    NOMINAL_BAND,
    PERMUTATIONS,
    PROBABILITY_ABS_TOLERANCE,
    PROBABILITY_REL_TOLERANCE,
    Exceedance,
    bootstrap_statistics,
    category_probabilities,
    conditional_at_nominal,
    dkw_halfwidth,
    exceedance,
    exceedance_ranking,
)
from .breakdown import breakdown_sections
from .common import (
    REGIME_NAMES,
    borderline_line,
    check_metrics,
    column_info,
    column_label,
    display_label,
    display_scale,
    md_table,
    named,
    orbit_name,
    pyplot,
    save_figure,
    slug,
)
from .exposure import (
    AXIS_COLUMN,
    DEFAULT_AXIS_FACTOR,
    Reading,
    factors_text,
    fmt_factor,
    model_and_lab,
    reading_values,
    validation_line,
)

__all__ = ["write_uncertainty_report", "EXPOSURE_METRIC", "THRESHOLDS", "SURROGATE_SAMPLES",
           "ReadingVerdict", "reading_verdicts", "factors_section"]

log = logging.getLogger("hammerstudy")

#: The metric whose exceedance is the question (A(8) at each row's daily hours).
EXPOSURE_METRIC = "a8_m_s2"
#: The EU daily exposure values of Directive 2002/44/EC (action, limit) [m/s²].
THRESHOLDS = {"action value": EU_ACTION_VALUE_M_S2, "limit value": EU_LIMIT_VALUE_M_S2}
#: The daily trigger time at which a row's A(8) reaches each EU value [h] (it does not
#: depend on the row's own hours).
TIME_TO = {"action value": "time_to_action_value_h", "limit value": "time_to_limit_value_h"}
#: Metrics every uncertainty report describes, before the study file's outputs.
ALWAYS = ("handle_acc_hw_rms_m_s2", EXPOSURE_METRIC, *TIME_TO.values())
#: The surrogate's own sample: 2^17 >= 1e5 points of a scrambled Sobol' sequence.
SURROGATE_SAMPLES = 2**17
#: A ranking's p-value below this marks the factor as deciding the event.
SIGNIFICANT_P = 0.05


def _ci(estimate: float, low: float, high: float, digits: str = ".4g") -> str:
    if not math.isfinite(estimate):
        return "n/a"
    return f"{estimate:{digits}} [{low:{digits}}, {high:{digits}}]"


def _prob(p: float, low: float, high: float) -> str:
    if not math.isfinite(p):
        return "n/a"
    return f"{p:.3f} [{low:.3f}, {high:.3f}]"


def _factor_name(factor: UncertainFactor) -> str:
    """``"striker mass (`tool.mass_striker_kg`)"``, ``"hand-arm model (`hav`)"``."""
    if factor.is_group:
        return f"{column_info(f'group.{factor.name}').name} (`{factor.name}`)"
    return named(factor.name)


def factors_section(factors: Sequence[UncertainFactor]) -> list[str]:
    """The factors' table of an uncertainty or comparison report: each factor's name,
    its distribution in absolute values and its nominal."""
    rows = []
    for f in factors:
        info = column_info(f.name)
        nominal = f.nominal if f.is_group else f"{f.nominal:.6g} {info.unit}"
        rows.append([_factor_name(f), f.describe(), str(nominal).strip()])
    return ["## Factors", "",
            *md_table(["factor", "distribution (absolute values)", "nominal"], rows), ""]


def _ecdf_figure(values: np.ndarray, metric: str, path: Path, conf_level: float,
                 study_id: str) -> Path:
    """The empirical CDF of ``values`` with its simultaneous band (DKW), and the EU
    values on an A(8) axis; titled by the metric, the legend below the axes (it covers
    no curve)."""
    plt = pyplot()
    x = np.sort(values[np.isfinite(values)]) * display_scale(metric)
    n = x.size
    y = np.arange(1, n + 1) / n
    band = dkw_halfwidth(n, conf_level)
    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    ax.step(x, y, where="post", color="tab:blue", label=f"empirical CDF ({n} rows)")
    ax.fill_between(x, np.clip(y - band, 0, 1), np.clip(y + band, 0, 1), step="post",
                    color="tab:blue", alpha=0.2,
                    label=f"{100 * conf_level:.0f} % band (simultaneous, DKW)")
    if metric == EXPOSURE_METRIC:
        for (name, value), style in zip(THRESHOLDS.items(), ("--", ":"), strict=True):
            ax.axvline(value, color="crimson", linestyle=style,
                       label=f"EU {name} {value:g} m/s²")
    ax.set_xlabel(display_label(metric))
    ax.set_ylabel("share of the rows at or below")
    ax.set_ylim(0, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2,
              frameon=False)
    ax.set_title(f"{column_info(metric).name}: distribution over the {n} rows that ran",
                 fontsize=11, fontweight="bold")
    fig.text(0.995, 0.002, f"uncertainty study {study_id}", fontsize=7, color="0.45",
             ha="right", va="bottom")
    return save_figure(fig, path)


def _statistics_section(run: UncertaintyRun, metrics: Sequence[str], values: dict,
                        root: Path) -> tuple[list[str], pd.DataFrame]:
    s = run.settings
    rows, records = [], []
    for m in metrics:
        table = bootstrap_statistics(values[m], num_resamples=s.num_resamples,
                                     conf_level=s.conf_level, seed=s.seed)
        rows.append([column_label(m), *[_ci(*table.loc[k]) for k in table.index]])
        for k in table.index:
            records.append({"metric": m, "statistic": k, **table.loc[k].to_dict()})
        _ecdf_figure(values[m], m, root / f"ecdf_{slug(m)}.png", s.conf_level, run.study_id)
    lines = ["## Output distributions", "",
             f"Estimate [{100 * s.conf_level:.0f} % percentile-bootstrap interval, "
             f"{s.num_resamples} resamples] over the rows that ran. Empirical CDFs with "
             "their simultaneous band: "
             + ", ".join(f"[{m}](ecdf_{slug(m)}.png)" for m in metrics) + ".", "",
             *md_table(["metric", "mean", "sd", "5 %", "median", "95 %"], rows), ""]
    return lines, pd.DataFrame(records)


def _convergence_note(e: Exceedance, seconds_per_row: float, workers: int) -> str:
    if e.converged:
        return "converged"
    cost = ""
    if math.isfinite(seconds_per_row) and e.rows_needed:
        minutes = e.rows_needed * seconds_per_row / max(1, workers) / 60
        took = f"about {minutes:.0f} min" if minutes >= 1 else "under a minute"
        cost = (f"; {took} on {workers} workers at this study's "
                f"{seconds_per_row:.2f} s a row")
    return (f"**not converged: raise study.n to about {e.rows_needed}** (its interval is "
            f"wider than ±{PROBABILITY_ABS_TOLERANCE:g} or ±"
            f"{100 * PROBABILITY_REL_TOLERANCE:.0f} %{cost})")


def _seconds_per_row(frame: pd.DataFrame) -> float:
    """The mean worker time of the stored rows [s]."""
    if "wall_time_s" not in frame or frame.empty:
        return math.nan
    return float(frame["wall_time_s"].mean())


def _exceedance_section(run: UncertaintyRun, a8: np.ndarray, a8_ci: np.ndarray
                        ) -> tuple[list[str], dict[str, Exceedance]]:
    s = run.settings
    per_row = _seconds_per_row(run.frame)
    workers = s.n_jobs if s.n_jobs > 0 else (os.cpu_count() or 1)
    results = {name: exceedance(a8, a8_ci, value, conf_level=s.conf_level)
               for name, value in THRESHOLDS.items()}
    rows = []
    for name, e in results.items():
        rows.append([f"A(8) > {e.threshold:g} m/s² (EU {name})",
                     f"{e.exceeding} of {e.ran}", _prob(e.p, e.low, e.high),
                     f"[{e.bound_low:.3f}, {e.bound_high:.3f}] ({e.undecided} undecided)",
                     _convergence_note(e, per_row, workers)])
    lines = [
        "## Probability of exceeding the EU exposure values", "",
        "A(8) of each row is its weighted handle r.m.s. times its axis factor "
        "(`exposure.axis_factor`: a_hv = axis factor × a_hw from the one modelled axis) "
        "at that row's daily exposure time (ISO 5349-1 Eq. 2). The probability is "
        f"over the rows that ran, with its {100 * s.conf_level:.0f} % Wilson interval. "
        "The bounds are over every row of the design, counting as undecided each failed "
        "row and each row whose A(8) lies within its own 95 % half-width of the value "
        "(a motion without a period is measured as a long-run mean with an error).", "",
        *md_table(["event", "rows", "probability [CI]", "bounds over all rows",
                   "convergence"], rows), ""]
    return lines, results


def _label_section(frame: pd.DataFrame, n: int, conf_level: float) -> list[str]:
    regimes = frame["regime"].where(frame["status"] != "failed", "failed") \
        if not frame.empty else pd.Series(dtype=object)
    missing = n - len(frame)
    labels = [*regimes.tolist(), *["failed"] * missing]
    lines = ["## Regimes and orbits", "",
             f"Share of the {n} rows with each label [{100 * conf_level:.0f} % Wilson "
             "interval]. A chaotic or quasi-periodic row counts under its dominant "
             "regime here and under its orbit label below.", ""]
    steady = frame.get("cfg.sim.steady")
    if steady is not None and (steady == "window").any():
        lines += [f"{int((steady == 'window').sum())} rows were measured over a fixed "
                  "window (`sim.steady=window`): their orbit is `not_converged` by "
                  "definition, as a window is not an orbit.", ""]
    table = category_probabilities(labels, conf_level)
    lines += md_table(["regime", "rows", "probability [CI]"],
                      [[REGIME_NAMES.get(k, k), int(r.rows), _prob(r.p, r.low, r.high)]
                       for k, r in table.iterrows()])
    orbits = frame["orbit"].fillna("failed").where(frame["status"] != "failed", "failed") \
        if "orbit" in frame else pd.Series(dtype=object)
    table = category_probabilities([*orbits.tolist(), *["failed"] * missing], conf_level)
    lines += ["", *md_table(["orbit", "rows", "probability [CI]"],
                            [[orbit_name(k), int(r.rows), _prob(r.p, r.low, r.high)]
                             for k, r in table.iterrows()]), ""]
    if "orbit_borderline" in frame.columns:
        lines += [borderline_line(frame), ""]
    return lines


def _ranking_section(run: UncertaintyRun, a8: np.ndarray, results: dict[str, Exceedance]
                     ) -> tuple[list[str], pd.DataFrame]:
    s = run.settings
    valid = np.isfinite(a8)
    lines = ["## Which tolerance to tighten", "",
             "For each exceedance, the factors ranked by how differently they are "
             "distributed over the exceeding rows and the others (regional sensitivity: "
             "the two-sample Kolmogorov-Smirnov distance of a factor's values; for a "
             "config group's options, which have no order, the total variation distance "
             "of their shares, the largest KS distance over every order of the options), "
             f"with a permutation p-value over {PERMUTATIONS} relabellings; *decides* marks p < "
             f"{SIGNIFICANT_P}. A factor whose effect reverses with another can decide "
             "an exceedance and still not separate the rows here: the breakdown below "
             "looks within each option. *At nominal* is a conditional estimate, not a "
             "re-weighting: the probability over the rows whose factor lies within ±"
             f"{NOMINAL_BAND:g} in probability of its nominal value (the "
             f"{200 * NOMINAL_BAND:.0f} % of its distribution around it; a discrete "
             "factor: the rows with its nominal option), beside the overall one.", ""]
    frames = []
    names = {f.name: _factor_name(f) for f in run.factors}
    for name, e in results.items():
        event = np.where(valid, a8 > e.threshold, False)
        lines.append(f"### A(8) > {e.threshold:g} m/s² (EU {name}): overall "
                     f"{_prob(e.p, e.low, e.high)}")
        lines.append("")
        if e.exceeding in (0, e.ran):
            lines += [f"No ranking: {'no' if e.exceeding == 0 else 'every'} row that ran "
                      "exceeds, so no factor separates the rows.", ""]
            continue
        log.info("study %s: ranking the factors of A(8) > %g (%d permutations)",
                 run.study_id, e.threshold, PERMUTATIONS)
        ranking = exceedance_ranking(run.sample, event, valid, seed=s.seed)
        nominal = conditional_at_nominal(run.sample, event, valid, s.conf_level)
        table = ranking.join(nominal, how="left")
        rows = []
        for factor, r in table.iterrows():
            decides = "decides" if r.p_value < SIGNIFICANT_P else ""
            at_nominal = (_prob(r.p, r.low, r.high) + f" ({int(r.rows)} rows)"
                          if r.rows else r.note or "n/a")
            rows.append([names[factor], f"{r.distance:.3f} ({r.test})", f"{r.p_value:.3f}",
                         decides, at_nominal])
        lines += [*md_table(["factor", "distance (test)", "p-value", "", "probability at "
                             "nominal [CI]"], rows), ""]
        frames.append(table.reset_index().assign(event=f"a8>{e.threshold:g}"))
    return lines, (pd.concat(frames) if frames else pd.DataFrame())


def _surrogate_inputs(factors: Sequence[UncertainFactor], matrix: np.ndarray) -> np.ndarray:
    """The sample's matrix with each group factor of more than two options one-hot
    coded (an option index is not a distance)."""
    columns = []
    for j, f in enumerate(factors):
        if f.is_group and len(f.options) > 2:
            columns += [(matrix[:, j] == k).astype(float) for k in range(len(f.options))]
        else:
            columns.append(matrix[:, j])
    return np.column_stack(columns)


def _surrogate_section(run: UncertaintyRun, a8: np.ndarray,
                       results: dict[str, Exceedance]) -> list[str]:
    frame = run.frame
    regimes = pd.Series("failed", index=range(run.settings.n), dtype=object)
    if not frame.empty:
        ok = frame["status"] != "failed"
        regimes[frame.loc[ok, "sample_index"].to_numpy(dtype=int)] = \
            frame.loc[ok, "regime"].to_numpy()
    working = (regimes == "working").to_numpy() & np.isfinite(a8)
    not_working = 1.0 - working.mean()
    lines = ["## Surrogate for small probabilities", ""]
    if working.sum() < 20:
        return [*lines, f"Not fitted: {int(working.sum())} working rows (it needs 20).", ""]
    log.info("study %s: fitting and checking the surrogate (%d fresh points)", run.study_id,
             SURROGATE_SAMPLES)
    X = _surrogate_inputs(run.factors, run.sample.matrix())
    surrogate = fit_surrogate(X[working], a8[working], seed=run.settings.seed)
    fresh = sample_uncertain(run.factors, SURROGATE_SAMPLES, run.settings.seed + 1)
    X_new = _surrogate_inputs(run.factors, fresh.matrix())
    estimates: dict[str, SurrogateExceedance] = {
        name: surrogate_exceedance(surrogate, X_new, e.threshold,
                                   direct_interval=(e.low, e.high),
                                   not_working_share=not_working)
        for name, e in results.items()}
    lines += [
        f"Fitted to A(8) over the {int(working.sum())} working rows ({surrogate.why()}; "
        f"cross-validated RMSE {surrogate.cv_rmse:.3g} m/s², R² {surrogate.cv_r2:.3f}), "
        f"then evaluated at {SURROGATE_SAMPLES} fresh points of the same distributions "
        "(a scrambled Sobol' sample of another seed). Its band shifts every prediction "
        "by the 2.5 and 97.5 % quantiles of the cross-validated residuals. It is not "
        f"trusted when more than {100 * MAX_NOT_WORKING_SHARE:.0f} % of the rows are not "
        "working, when its fit is poor or puts rows on the wrong side of the value, or "
        "when its band and the direct interval do not meet.", ""]
    rows = []
    for name, est in estimates.items():
        e = results[name]
        rows.append([f"A(8) > {e.threshold:g} m/s²", _prob(e.p, e.low, e.high),
                     f"{est.p:.4f} [{est.band_low:.4f}, {est.band_high:.4f}]",
                     f"{100 * est.wrong_side:.1f} %",
                     "trusted" if est.trusted else "**not trusted**: " + "; ".join(est.flags)])
    return [*lines, *md_table(["event", "direct [CI]", "surrogate [band]",
                               "rows across the value (CV)", "verdict"], rows), ""]


@dataclass(frozen=True)
class ReadingVerdict:
    """The exceedances and trigger times of one reading of the rows' a_hw
    (:class:`~hammerstudy.report.exposure.Reading`): ``exceedances`` by EU value name,
    ``times`` the 5 % quantile of the daily time to reach each value with its interval
    ``(estimate, low, high)``."""

    label: str
    exceedances: dict[str, Exceedance]
    times: dict[str, tuple[float, float, float]]


def reading_verdicts(a8: np.ndarray, a8_ci: np.ndarray, times: Mapping[str, np.ndarray],
                     axis_factor: np.ndarray, *, conf_level: float, num_resamples: int,
                     seed: int) -> list[ReadingVerdict]:
    """The verdict of every reading of the rows (one entry per design row, NaN for a
    failed one): the model and the laboratory-scaled a_hw at the rows' own axis factor,
    then at each end of the allowed range (1.0, 1.7) unless every row has it already
    (the trigger times differ at every factor, so the ends are always given). ``times``
    maps an EU value name of :data:`THRESHOLDS` to the rows' daily time to reach it;
    ``axis_factor`` is each row's own."""
    own = np.where(np.isfinite(axis_factor), axis_factor, DEFAULT_AXIS_FACTOR)
    out: list[ReadingVerdict] = []
    for base in model_and_lab():
        for reading in (base, *[Reading(base.name, base.scale, k) for k in axis_factor_range()]):
            if reading.axis_factor is not None and np.allclose(own[np.isfinite(a8)],
                                                               reading.axis_factor):
                continue
            label = (f"{base.name}, the rows' axis factor ({_factors(own, a8)})"
                     if reading.axis_factor is None else
                     f"{base.name}, axis factor {fmt_factor(reading.axis_factor)}")
            values = {name: reading_values(a8, times[name], times[name], own, reading)
                      for name in THRESHOLDS}
            scaled_a8 = values["action value"][0]
            scaled_ci = reading_values(a8_ci, a8_ci, a8_ci, own, reading)[0]
            exceed = {name: exceedance(scaled_a8, scaled_ci, value, conf_level=conf_level)
                      for name, value in THRESHOLDS.items()}
            quantiles = {}
            for name in THRESHOLDS:
                table = bootstrap_statistics(values[name][1], num_resamples=num_resamples,
                                             conf_level=conf_level, seed=seed)
                quantiles[name] = tuple(float(v) for v in table.loc["q05"])
            out.append(ReadingVerdict(label, exceed, quantiles))
    return out


def _factors(own: np.ndarray, a8: np.ndarray) -> str:
    return factors_text(own[np.isfinite(a8)])


def _hours_ci(estimate: float, low: float, high: float) -> str:
    if not math.isfinite(estimate):
        return "n/a"
    return f"{estimate:.3g} h [{low:.3g}, {high:.3g}]"


def _verdict_lines(results: dict[str, Exceedance], statistics: pd.DataFrame,
                   readings: Sequence[ReadingVerdict], frame: pd.DataFrame) -> list[str]:
    """The answers first: each exceedance probability, the daily time that keeps 95 %
    of the rows under each EU value (the 5 % quantile of the time to reach it), and the
    same for every reading (the axis factor's ends, the laboratory-scaled a_hw) with the
    model's validation error."""
    lines = ["## Verdict", ""]
    for name, e in results.items():
        lines.append(f"* **P(A(8) > {e.threshold:g} m/s², the EU {name}) = "
                     f"{_prob(e.p, e.low, e.high)}** over {e.ran} rows"
                     + ("." if e.converged else f" (not converged: raise study.n to about "
                                               f"{e.rows_needed})."))
    for name, metric in TIME_TO.items():
        row = statistics[(statistics["metric"] == metric) & (statistics["statistic"] == "q05")]
        if row.empty or not math.isfinite(float(row["estimate"].iloc[0])):
            continue
        r = row.iloc[0]
        lines.append(f"* At most **{r.estimate:.3g} h** a day [{r.low:.3g}, {r.high:.3g}] on "
                     f"the trigger keeps 95 % of the tools and conditions under the EU "
                     f"{name} (the 5 % quantile of the time to reach it).")
    ran = frame[frame["status"] != "failed"] if not frame.empty else frame
    weak = int((ran["regime"] != "working").sum()) if "regime" in ran else 0
    lines += ["", "What the model cannot say, beside it: the same answers with a_hv = axis "
              f"factor × a_hw at the ends of the range ISO 5349-1 allows for one axis "
              f"({' and '.join(fmt_factor(k) for k in axis_factor_range())}; "
              "`exposure.axis_factor`; an end every row has is left out), and with a_hw "
              "scaled by the laboratory ratio. " + validation_line()
              + (f" {weak} of the {len(ran)} rows that ran are not in the working cycle (the "
                 "tool is not chipping there): they count with their own A(8), the vibration "
                 "of a tool that does not work." if weak else ""), ""]
    header = ["reading", *[f"P(A(8) > {v:g} m/s², EU {n}) [CI]" for n, v in THRESHOLDS.items()],
              *[f"daily time keeping 95 % under the {n} [CI]" for n in THRESHOLDS]]
    rows = [[r.label, *[_prob(e.p, e.low, e.high) for e in r.exceedances.values()],
             *[_hours_ci(*r.times[n]) for n in THRESHOLDS]] for r in readings]
    return [*lines, *md_table(header, rows), ""]


def write_uncertainty_report(run: UncertaintyRun) -> Path:
    """Analyse ``run`` and write its report; returns the path of ``report.md``."""
    frame, root, s = run.frame, Path(run.root), run.settings
    n = len(run.sample.rows)
    summary = failure_summary(frame)
    if frame.empty or (frame["status"] == "failed").all():
        raise ValueError(f"study {run.study_id}: every one of its {n} rows failed "
                         f"({summary or 'none stored'}); nothing to analyse")
    metrics = list(dict.fromkeys([*ALWAYS, *run.study_file.outputs]))
    check_metrics(metrics, [c for c in frame.columns if c in known_metrics()])
    values = {m: aligned(frame, n, m) for m in metrics}
    a8 = values[EXPOSURE_METRIC]
    a8_ci = aligned(frame, n, f"{EXPOSURE_METRIC}_ci95")
    wall = float(frame["wall_time_s"].sum()) if "wall_time_s" in frame else math.nan
    lines = [f"# Uncertainty study {run.study_id}", ""]
    if run.study_file.description:
        lines += [" ".join(run.study_file.description.split()), ""]
    lines += [f"{n} rows (`study.n`), a scrambled Sobol' sample of the factors' "
              f"distributions (seed {s.seed}); {int((frame['status'] != 'failed').sum())} "
              f"ran, simulated in {wall:.0f} s of worker time in all."
              + (f" **Failed runs:** {summary}." if summary else ""), ""]
    stat_lines, statistics = _statistics_section(run, metrics, values, root)
    exceed_lines, results = _exceedance_section(run, a8, a8_ci)
    readings = reading_verdicts(
        a8, a8_ci, {name: values[metric] for name, metric in TIME_TO.items()},
        aligned(frame, n, AXIS_COLUMN), conf_level=s.conf_level,
        num_resamples=s.num_resamples, seed=s.seed)
    lines += _verdict_lines(results, statistics, readings, frame) + factors_section(run.factors)
    lines += exceed_lines + stat_lines + _label_section(frame, n, s.conf_level)
    rank_lines, ranking = _ranking_section(run, a8, results)
    out = root / "reports"
    out.mkdir(exist_ok=True)
    breakdown, _ = breakdown_sections(
        {m: {"": values[m]} for m in metrics}, splits_of(run.sample), out,
        metric=EXPOSURE_METRIC, thresholds=THRESHOLDS, conf_level=s.conf_level)
    lines += rank_lines + breakdown
    lines += _surrogate_section(run, a8, results)
    statistics.to_csv(out / "statistics.csv", index=False)
    pd.DataFrame([{"event": f"a8>{e.threshold:g}", **{k: getattr(e, k) for k in (
        "exceeding", "ran", "total", "p", "low", "high", "undecided", "bound_low",
        "bound_high")}, "rows_needed": e.rows_needed or pd.NA}
        for e in results.values()]).astype({"rows_needed": "Int64"}).to_csv(
        out / "exceedance.csv", index=False)
    if not ranking.empty:
        ranking.to_csv(out / "ranking.csv", index=False)
    path = root / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path
