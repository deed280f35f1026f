"""Report of a ``study=calibrate`` fit: the fitted parameters with their uncertainty, and
the errors before and after, per group, for the fitted and the held-out targets.

Writes ``report.md``, ``parameters.csv`` (key, start, fitted, standard error, bounds)
and ``calibration.csv`` (every target: group, case, metric, target, model before and
after, errors, direction agreement) into the study's store directory.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from ..sim.catalogue import metric_info
from ..study.calibrate import Calibration, scaled, score
from .common import column_label, fmt_g, fmt_pm, md_table, rounded_pair

__all__ = ["write_calibration_report", "summary", "stopped_early", "bound_flag"]

#: A fitted value this close to a bound (in the scaled coordinate, 0 to 1) is at it.
AT_BOUND = 1e-3
#: A fitted value within this fraction of its range from a bound (in the scaled
#: coordinate, log-uniform for a log factor) is flagged as near it: 1 %.
NEAR_BOUND = 0.01
#: How SciPy's ``least_squares`` says it stopped at ``max_nfev`` (status 0) rather
#: than at one of its convergence tests (statuses 1-4).
_EVALUATION_LIMIT = "maximum number of function evaluations"


def summary(scored: pd.DataFrame) -> dict[str, float]:
    """Mean |error| [%] and the direction agreements of scored targets."""
    judged = scored["direction_agrees"].dropna()
    return {
        "targets": float(len(scored)),
        "mean_abs_error_pct": float(np.nanmean(np.abs(scored["error_pct"]))),
        "directions_agree": float(judged.sum()),
        "directions_judged": float(len(judged)),
    }


def _summary_text(s: dict[str, float]) -> str:
    return (f"mean |error| {s['mean_abs_error_pct']:.2f} % over {int(s['targets'])} values; "
            f"directions agree for {int(s['directions_agree'])} of "
            f"{int(s['directions_judged'])}")


def stopped_early(message: str) -> bool:
    """Whether SciPy's message says the polish stopped at its evaluation limit (not
    converged: the fitted values are not a minimum, their standard errors not valid)."""
    return _EVALUATION_LIMIT in str(message).lower()


def bound_flag(factor, value: float) -> str:
    """``"at the low bound"``, ``"within 1 % of the high bound"``, ... or ``""``: where
    ``value`` lies in ``factor``'s range (scaled, log-uniformly for a log factor)."""
    u = scaled(factor, value)
    side, distance = ("low", u) if u <= 0.5 else ("high", 1.0 - u)
    bound = fmt_g(factor.low if side == "low" else factor.high)
    if distance <= AT_BOUND:
        return f"at the {side} bound ({bound})"
    if distance <= NEAR_BOUND:
        return f"within {100 * NEAR_BOUND:g} % of the {side} bound ({bound})"
    return ""


def write_calibration_report(cal: Calibration) -> Path:
    """Write the calibration report; returns ``report.md``."""
    before = score(cal.targets, cal.before)
    after = score(cal.targets, cal.after)
    table = before[["group", "case", "metric", "target"]].copy()
    table["model_before"] = before["model"]
    table["error_before_pct"] = before["error_pct"]
    table["direction_before"] = before["direction_agrees"]
    table["model_after"] = after["model"]
    # a target measured on a motion without a stable period is a long-run mean: its
    # 95 % half-width bounds how closely the fit can match it
    table["model_after_ci95"] = [
        float(cal.after.get(t.case, {}).get(f"{t.metric}_ci95", 0.0) or 0.0)
        for t in cal.targets]
    table["error_after_pct"] = after["error_pct"]
    table["direction_after"] = after["direction_agrees"]
    table["fitted"] = table["group"].isin(cal.fit_groups)
    table.to_csv(cal.root / "calibration.csv", index=False)
    fit_mask, hold_mask = table["fitted"], ~table["fitted"]
    early = stopped_early(cal.message)
    outcome = (f"**stopped early: not converged**: the least-squares polish reached its "
               f"limit of {max(cal.search.polish, 1)} evaluations (search.polish) before "
               "any convergence test held, so the fitted values are not a minimum and "
               "their standard errors are not valid uncertainties; raise search.polish "
               f"in the study file and run again (SciPy: {cal.message})" if early
               else f"converged ({cal.message})")
    lines = [
        f"# Calibration {cal.study_id}", "",
        "**How to read this report.** The parameters below were fitted by weighted least "
        "squares (a global search, then a local polish) to the target values of the "
        "*fitted* groups; the *held-out* groups were not used by the fit and show whether "
        "it generalises. An error is (model - target) / target; a direction agrees when "
        "the change from the case's reference case has the same sign in the model and the "
        "targets (both within 0.5 % counts as agreeing).", "",
        f"Fitted groups: {', '.join(cal.fit_groups)}; held out: "
        f"{', '.join(sorted(set(table['group']) - set(cal.fit_groups))) or 'none'}. "
        f"{cal.evaluations} parameter vectors evaluated on the fitted cases (a global "
        f"{cal.search.sampler} search of {cal.search.trials}, then a least-squares polish of "
        f"at most {cal.search.polish} iterations); final cost "
        f"{cal.cost:.4g}, {outcome}.", "",
        "## Parameters", "",
    ]
    rows, records = [], []
    for f in cal.factors:
        std = cal.std[f.name]
        u = scaled(f, cal.fitted[f.name])
        at_bound = min(u, 1.0 - u) <= AT_BOUND
        flag = bound_flag(f, cal.fitted[f.name])
        fitted, half = rounded_pair(cal.fitted[f.name], std)
        error = f"± {half}" if half else ("" if not math.isfinite(std) else "± 0")
        if early and error:
            error += " (not converged)"
        rows.append([column_label(f"cfg.{f.name}"), f"`{f.name}`", fmt_g(cal.start[f.name]),
                     fitted, error,
                     f"{fmt_g(f.low)} - {fmt_g(f.high)}", flag])
        records.append({"key": f.name, "start": cal.start[f.name],
                        "fitted": cal.fitted[f.name], "standard_error": std, "low": f.low,
                        "high": f.high, "at_bound": at_bound,
                        "near_bound": bool(flag), "converged": not early})
    pd.DataFrame(records).to_csv(cal.root / "parameters.csv", index=False)
    lines += md_table(["parameter", "key", "start", "fitted", "standard error", "bounds", ""],
                      rows)
    lines += ["", "The standard errors come from the Jacobian covariance s² (JᵀJ)⁻¹ at the "
              "fit (s² the residual variance); they hold only for a converged fit. A "
              f"parameter at or within {100 * NEAR_BOUND:g} % (of its range) of a bound, "
              "or a large correlation below, means the targets do not pin it down.", ""]
    if early:
        lines += ["**Stopped early: not converged.** The standard errors above are those "
                  "of the last point the polish reached, not of a minimum.", ""]
    if len(cal.factors) > 1:
        names = [f.name.split(".")[-1] for f in cal.factors]
        corr = [[names[i], *[fmt_g(cal.correlation[i, j]) for j in range(len(names))]]
                for i in range(len(names))]
        lines += ["Correlations of the fitted parameters:", "",
                  *md_table(["", *names], corr), ""]
    lines += ["## Errors before and after", ""]
    overall = []
    for label, mask in (("fitted", fit_mask), ("held out", hold_mask), ("all", None)):
        part_b = before if mask is None else before[mask.to_numpy()]
        part_a = after if mask is None else after[mask.to_numpy()]
        if part_b.empty:
            continue
        overall.append([label, _summary_text(summary(part_b)), _summary_text(summary(part_a))])
    lines += md_table(["targets", "before (start values)", "after (fitted)"], overall) + [""]
    group_rows = []
    for group in sorted(set(table["group"]), key=str):
        mask = (table["group"] == group).to_numpy()
        sb, sa = summary(before[mask]), summary(after[mask])
        group_rows.append([group, "fitted" if group in cal.fit_groups else "held out",
                           f"{sb['mean_abs_error_pct']:.2f}", f"{sa['mean_abs_error_pct']:.2f}",
                           f"{int(sb['directions_agree'])}/{int(sb['directions_judged'])}",
                           f"{int(sa['directions_agree'])}/{int(sa['directions_judged'])}"])
    lines += md_table(["group", "", "mean |error| before [%]", "after [%]",
                       "directions before", "after"], group_rows) + [""]
    lines += ["## Every target", ""]
    target_rows = []
    for r in table.to_dict("records"):
        info = metric_info(r["metric"])
        target_rows.append([r["group"], r["case"], info.label, info.unit, fmt_g(r["target"]),
                            fmt_g(r["model_before"]), f"{r['error_before_pct']:+.1f} %",
                            fmt_pm(r["model_after"], r["model_after_ci95"]),
                            f"{r['error_after_pct']:+.1f} %",
                            {True: "agrees", False: "**differs**", None: ""}[
                                r["direction_after"]]])
    lines += md_table(["group", "case", "quantity", "unit", "target", "before", "error",
                       "after", "error", "direction after"], target_rows)
    noisy = table[table["model_after_ci95"] > 0]
    if not noisy.empty:
        relative = 100.0 * noisy["model_after_ci95"] / noisy["model_after"].abs()
        lines += ["", f"{len(noisy)} of {len(table)} model values after the fit come from "
                  "motions without a stable period: they are long-run means, given ± their "
                  f"95 % half-width (median ±{relative.median():.1f} %); an error within "
                  "its half-width is within the model's own noise and cannot be fitted "
                  "away."]
    changed = {c for c in cal.regimes_before if cal.regimes_before[c] != cal.regimes_after.get(c)}
    if changed:
        lines += ["", "Regime changed by the fit: " + ", ".join(
            f"{c} ({cal.regimes_before[c]} -> {cal.regimes_after[c]})" for c in sorted(changed))]
    path = cal.root / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path
