"""Analyse a design study that has run and write its report (``report.md`` beside the
store): the grid report, the Morris screening or the Sobol' indices, one function each
(the kinds :mod:`hammerstudy.kinds.grid`, ``.morris`` and ``.sobol`` name theirs).

Every report gets the design's rows, so it has the regime map (which runs reached the
working cycle, and which factors decide that), the exposure verdicts, and for Sobol'
the conditional indices over the working rows. The blow energy and the impact power
are analysed beside the study file's outputs when the rows have them (for Sobol' and
Morris only when every row has a finite value, as the estimators need).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..sim.catalogue import known_metrics
from ..study.execute import DesignRun, failure_summary
from ..study.sensitivity import FailedRowsError, analyze_morris
from ..study.sobol_estimators import DEFAULT_ESTIMATOR, ESTIMATORS, Pce, SobolEstimator
from .common import REGIME_NAMES, check_metrics, column_label
from .grid import write_grid_report
from .morris import write_morris_report
from .sobol import write_sobol_report
from .sobol_pce import write_pce_sobol_report
from .sobol_verdict import MAX_HALF_WIDTH

__all__ = ["write_grid_design_report", "write_morris_design_report",
           "write_sobol_design_report", "EXTRA_OUTPUTS"]

#: The metric a design analyses when its study file names none.
DEFAULT_OUTPUT = "handle_acc_hw_rms_m_s2"
#: Metrics every design report adds to the study file's outputs when the rows have them.
EXTRA_OUTPUTS = ("blow_energy_j", "impact_power_w")


#: What a report does with the rows that ran but did not reach the working cycle.
_WEAK_KEPT_PLOTTED = ("They are plotted, marked by regime: the tool ran, but not in its "
                      "working cycle.")
_WEAK_KEPT_ANALYSED = ("They are kept in the analysis: the indices describe the tool as it "
                       "behaves from the chosen initial state, regime changes included (see "
                       "{see}).")


def _weak_regime_lines(frame, kept: str) -> list[str]:
    weak = frame.loc[frame["status"] == "weak-regime", "regime"].value_counts().to_dict()
    if not weak:
        return []
    return [
        f"**{sum(weak.values())} of {len(frame)} runs did not reach a settled working "
        "cycle** (" + ", ".join(f"{REGIME_NAMES.get(k, k)}: {v}" for k, v in weak.items())
        + f"). {kept} `sim.starts=[continuation]` starts every run from the settled "
        "nominal cycle instead."
    ]


def _extra_outputs(frame, outputs: list[str], *, need_finite: bool) -> tuple[list[str], list[str]]:
    """The extra outputs to analyse, and the lines that say which were added or left out."""
    added, lines = [], []
    ran = frame[frame["status"] != "failed"] if "status" in frame else frame
    for m in EXTRA_OUTPUTS:
        if m in outputs or m not in frame.columns:
            continue
        values = frame[m].to_numpy(dtype=float)
        if need_finite and not np.isfinite(values).all():
            bad = int((~np.isfinite(values)).sum())
            lines.append(f"{column_label(m)} (`{m}`) is not analysed: {bad} rows have no "
                         "finite value.")
            continue
        if not np.isfinite(ran[m].to_numpy(dtype=float)).any():
            continue
        added.append(m)
    if added:
        lines.append("Analysed besides the study file's outputs: "
                     + ", ".join(f"{column_label(m)} (`{m}`)" for m in added) + ".")
    return added, lines


def _convergence_ns(n: int) -> list[int]:
    """The N of the convergence curve: powers of two from 8 up to ``n`` (none below 16)."""
    if n < 16:
        return []
    return [2**k for k in range(3, int(math.log2(n)) + 1)]


@dataclass(frozen=True)
class _Inputs:
    """What every design report starts from: the metrics to analyse (the study file's,
    then the extra outputs the rows have), the lines on failed and weak-regime rows,
    the number of failed rows, their summary and ``study.impute``."""

    outputs: list[str]
    extra: list[str]
    failed: int
    summary: str
    impute: str | None


def _inputs(run: DesignRun, *, need_finite: bool, weak_kept: str) -> _Inputs:
    """The :class:`_Inputs` of ``run``; a one-line ValueError when every row failed or
    an output is not a metric of the rows. ``need_finite``: an extra output is analysed
    only where every row has a finite value (the Sobol and Morris estimators need it,
    unless ``study.impute`` fills the failed rows); ``weak_kept`` says what the report
    does with the weak-regime rows."""
    study, frame = run.settings, run.frame
    summary = failure_summary(frame)
    outputs = list(run.study_file.outputs) or [DEFAULT_OUTPUT]
    available = [c for c in frame.columns if c in known_metrics()]
    if frame.empty or (frame["status"] == "failed").all():
        raise ValueError(
            f"study {run.study_id}: every one of its {len(frame)} rows failed ({summary}); "
            f"nothing to analyse. The rows and their errors are in {run.store.results_path}"
        )
    check_metrics(outputs, available)
    failed = int((frame["status"] == "failed").sum())
    extra = [f"**Failed runs:** {summary}."] if summary else []
    extra += _weak_regime_lines(frame, weak_kept)
    impute = None if study.impute == "none" else study.impute
    added, notes = _extra_outputs(frame, outputs, need_finite=need_finite and impute is None)
    extra += notes
    return _Inputs([*outputs, *added], extra, failed, summary, impute)


def _values(run: DesignRun, outputs: list[str]) -> dict[str, np.ndarray]:
    frame = run.frame
    return {m: frame[m].to_numpy(dtype=float) if m in frame else np.full(len(frame), np.nan)
            for m in outputs}


def write_grid_design_report(run: DesignRun) -> Path:
    """The report of a grid study that has run (``report.md`` beside the store)."""
    inputs = _inputs(run, need_finite=False, weak_kept=_WEAK_KEPT_PLOTTED)
    return write_grid_report(run.root, run.frame, factors=[f"cfg.{f.name}" for f in run.factors],
                             metrics=inputs.outputs, variant=None,
                             title=f"Grid study {run.study_id}", study_id=run.study_id,
                             extra_lines=inputs.extra, description=run.study_file.description)


def write_morris_design_report(run: DesignRun) -> Path:
    """Analyse a Morris study that has run and write its report. With failed rows it
    refuses (a one-line ``ValueError`` that says how to go on) unless ``study.impute``
    says how to fill them."""
    study = run.settings
    inputs = _inputs(run, need_finite=True,
                     weak_kept=_WEAK_KEPT_ANALYSED.format(see="the regime map"))
    try:
        results = analyze_morris(run.problem, run.samples, _values(run, inputs.outputs),
                                 seed=study.seed, impute=inputs.impute,
                                 num_resamples=study.num_resamples,
                                 conf_level=study.conf_level)
    except ValueError as error:
        raise ValueError(
            f"Morris analysis of {run.study_id} refused: {_reason(error)} "
            f"({inputs.summary}); run the study again to retry the failed rows, or set "
            "study.impute=mean|median"
        ) from error
    return write_morris_report(
        run.root, results, title=f"Morris screening {run.study_id}", study_id=run.study_id,
        trajectories=study.trajectories, levels=study.levels, seed=study.seed,
        n_runs=len(run.frame), n_failed=inputs.failed, factors=run.factors,
        extra_lines=inputs.extra, frame=run.frame, description=run.study_file.description,
    )


def write_sobol_design_report(run: DesignRun, estimator: SobolEstimator | None = None
                              ) -> Path:
    """Analyse a Sobol study that has run with ``estimator`` (the default: Jansen's) and
    write its report (indices with their confidence intervals, their convergence over
    N). With failed rows it refuses (a one-line ``ValueError`` that says how to go on)
    unless ``study.impute`` says how to fill them."""
    estimator = estimator or ESTIMATORS[DEFAULT_ESTIMATOR]
    study = run.settings
    # the expansion is fitted to the rows that ran: an extra output with failed rows is
    # analysed too
    inputs = _inputs(run, need_finite=not isinstance(estimator, Pce),
                     weak_kept=_WEAK_KEPT_ANALYSED.format(
                         see="the regime map and the conditional indices"))
    values = _values(run, inputs.outputs)
    classes = {c: run.frame[c].to_numpy(dtype=object) for c in ("regime", "orbit")
               if c in run.frame.columns}
    try:
        results = estimator.analyze(run.problem, values, second_order=study.second_order,
                                    num_resamples=study.num_resamples,
                                    conf_level=study.conf_level, seed=study.seed,
                                    impute=inputs.impute, samples=run.samples,
                                    classes=classes, target_half_width=MAX_HALF_WIDTH,
                                    n_jobs=study.n_jobs)
    except ValueError as error:
        raise ValueError(
            f"Sobol analysis of {run.study_id} refused: {_reason(error)} "
            f"({inputs.summary}); run the study again to retry the failed rows (resume "
            "keeps the others), or set study.impute=mean|median; the rows are in "
            f"{run.store.results_path}"
        ) from error
    if isinstance(estimator, Pce):
        return write_pce_sobol_report(
            run.root, results, title=f"Sobol' indices (polynomial chaos): "
            f"{run.study_file.description}", study_id=run.study_id, seed=study.seed,
            n_failed=inputs.failed, factors=run.factors, extra_lines=inputs.extra,
            frame=run.frame, description=run.study_file.description)
    curves = {}
    ns = _convergence_ns(study.n)
    if ns:
        for metric, y in values.items():
            if np.isfinite(y).all():
                curves[metric] = estimator.convergence(run.problem, y, ns, seed=study.seed,
                                                       second_order=study.second_order)
    return write_sobol_report(
        run.root, results, convergence=curves,
        title=f"Sobol' indices: {run.study_file.description}", study_id=run.study_id,
        n_base=study.n, seed=study.seed, n_failed=inputs.failed, factors=run.factors,
        extra_lines=inputs.extra, frame=run.frame, description=run.study_file.description,
    )


def _reason(error: ValueError) -> str:
    """What an analysis refused, without the Python-API remedy the CLI names itself."""
    return error.fact if isinstance(error, FailedRowsError) else str(error).splitlines()[0]
