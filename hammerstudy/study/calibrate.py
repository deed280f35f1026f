"""``study=calibrate``: fit named parameters to target values by weighted least squares.

The targets are a CSV file (``docs/studies.md``) of one target value a row::

    group,case,overrides,metric,value,weight,reference
    4.13,speed_bpm=2600,tool.speed_bpm=2600,cutting_force_peak_n,6040.62,1,speed_bpm=1830

``overrides`` (space-separated, applied to the study's base configuration) make the
case; ``group`` names a table or a set of measurements (the study file's
``fit_groups`` are fitted, the others validate the fit); ``reference`` names the case a
change is measured from (for the direction check; empty for none). A user's own
measurements work the same way as the thesis's tables.

The fit minimises ``sum (w_i (model_i - target_i) / |target_i|)^2`` in scaled
coordinates (each parameter mapped to [0, 1] over its bounds, log-uniformly for log
factors): first a global Optuna search, because a case that changes regime makes the
cost jump, then :func:`scipy.optimize.least_squares` from the best point found, with
forward-difference Jacobians on steps well above the metrics' noise. Every simulation
goes into the run store; a repeated parameter vector is read back, not run again, so a
killed calibration resumes where it stopped. The parameter uncertainty is the Jacobian
covariance ``s^2 (J^T J)^-1`` at the optimum.
"""

from __future__ import annotations

import csv
import dataclasses
import functools
import io
import logging
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from ..sim.case import Case
from ..sim.catalogue import known_metrics
from .configuration import Configuration
from .design import Factor, row_overrides
from .search_spec import SearchSpec
from .session import StudySession, evaluate_row
from .settings import StudySettings
from .study_file import StudyFile, typed_row

__all__ = ["Target", "read_targets", "target_cases", "Calibration", "calibrate", "check_fit",
           "scaled", "TARGET_COLUMNS", "score"]

log = logging.getLogger("hammerstudy")

TARGET_COLUMNS = ("group", "case", "overrides", "metric", "value", "weight", "reference")
#: Finite-difference step of the Jacobian in the scaled coordinates: well above the
#: metrics' noise at the default tolerance (1e-4 relative) and across small regime
#: boundaries.
DIFF_STEP = 0.02
#: Changes within this [%] count as no change in the direction check.
SAME_PCT = 0.5


@dataclass(frozen=True)
class Target:
    """One target value of a case's metric."""

    group: str
    case: str
    overrides: tuple[str, ...]
    metric: str
    value: float
    weight: float
    reference: str


def read_targets(text: str, where: str) -> list[Target]:
    """Targets from CSV text; one-line ValueErrors naming ``where``, the row and the
    column."""
    reader = csv.DictReader(io.StringIO(text))
    columns = set(reader.fieldnames or ())
    missing = [c for c in TARGET_COLUMNS[:5] if c not in columns]
    if missing:
        raise ValueError(f"{where}: no column {missing[0]!r}: the columns are "
                         f"{', '.join(TARGET_COLUMNS)} (weight and reference optional)")
    unknown = sorted(columns - set(TARGET_COLUMNS))
    if unknown:
        raise ValueError(f"{where}: unknown column {unknown[0]!r}: the columns are "
                         f"{', '.join(TARGET_COLUMNS)}")
    known = known_metrics()
    targets = []
    for line, row in enumerate(reader, start=2):
        at = f"{where}:{line}"
        if row["metric"] not in known:
            raise ValueError(f"{at}: metric {row['metric']!r} is unknown: available metrics "
                             f"are {', '.join(known)}")
        try:
            value = float(row["value"])
        except (TypeError, ValueError):
            raise ValueError(f"{at}: value {row['value']!r} is not a number") from None
        weight_text = (row.get("weight") or "1").strip()
        try:
            weight = float(weight_text)
        except ValueError:
            raise ValueError(f"{at}: weight {weight_text!r} is not a number") from None
        if not (math.isfinite(value) and value != 0.0):
            raise ValueError(f"{at}: value {value!r} must be a finite non-zero number "
                             "(errors are relative to it)")
        if not (math.isfinite(weight) and weight > 0.0):
            raise ValueError(f"{at}: weight {weight!r} is not allowed: must be > 0")
        overrides = tuple((row["overrides"] or "").split())
        for item in overrides:
            if "=" not in item:
                raise ValueError(f"{at}: overrides item {item!r} is not key=value")
        targets.append(Target(str(row["group"]), str(row["case"]), overrides,
                              row["metric"], value, weight,
                              str(row.get("reference") or "")))
    if not targets:
        raise ValueError(f"{where}: no target rows")
    cases = {t.case: t.overrides for t in targets}
    for t in targets:
        if cases[t.case] != t.overrides:
            raise ValueError(f"{where}: case {t.case!r} has two different overrides")
        if t.reference and t.reference not in cases:
            raise ValueError(f"{where}: reference {t.reference!r} of case {t.case!r} is not a "
                             "case of the file")
    return targets


_TARGET_CASES: dict[tuple, tuple] = {}


def target_cases(study_file: StudyFile, base: Sequence[str], configuration: Configuration
                 ) -> tuple[list[Target], dict[str, Case]]:
    """The calibration targets of ``study_file`` and a composed :class:`Case` per target
    case (the base overrides, then the case's own), checked before any run; composed
    once per process (the check and the run ask for the same)."""
    where, text = study_file.target_text()
    key = (study_file.text, text, tuple(base), tuple(configuration.extra_dirs))
    if key in _TARGET_CASES:
        return _TARGET_CASES[key]
    targets = read_targets(text, where)
    cases = {}
    for target in targets:
        if target.case in cases:
            continue
        try:
            composed = configuration.case([*base, *target.overrides],
                                          labels={"overrides": " ".join(target.overrides)})
        except ValueError as error:
            raise ValueError(f"{where}: case {target.case!r}: {error}") from None
        cases[target.case] = composed
    _TARGET_CASES[key] = (targets, cases)
    return targets, cases


def scaled(factor: Factor, value: float) -> float:
    """Where ``value`` lies in ``factor``'s bounds, 0 to 1 (log-uniformly for a log
    factor); a value outside the bounds (a zero leak on a log axis, say) at the nearest
    bound."""
    lo, hi = factor.bounds
    if factor.scale == "log":
        x = math.log10(value) if value > 0 else lo
    else:
        x = value
    return min(max((x - lo) / (hi - lo), 0.0), 1.0)


def _to_scaled(factors: Sequence[Factor], values: Sequence[float]) -> np.ndarray:
    """Scaled coordinates of start values (:func:`scaled`)."""
    return np.array([scaled(f, v) for f, v in zip(factors, values, strict=True)])


def _from_scaled(factors: Sequence[Factor], u: Sequence[float]) -> dict[str, float]:
    values = {}
    for f, ui in zip(factors, u, strict=True):
        lo, hi = f.bounds
        values[f.name] = float(f.to_value(lo + float(ui) * (hi - lo)))
    return values


def _scaled_derivative(factor: Factor, value: float) -> float:
    """d value / d u of a factor's scaled coordinate."""
    lo, hi = factor.bounds
    return (hi - lo) * (value * math.log(10.0) if factor.scale == "log" else 1.0)


@dataclass
class Calibration:
    """The fit: the starting and fitted parameter values, their standard errors and
    correlations, the model values of every target before and after, and the cost."""

    study_id: str
    root: Path
    factors: list[Factor]
    start: dict[str, float]
    fitted: dict[str, float]
    std: dict[str, float]
    correlation: np.ndarray
    targets: list[Target]
    fit_groups: tuple[str, ...]
    before: dict[str, dict[str, float]]  # case -> metrics at the start
    after: dict[str, dict[str, float]]  # case -> metrics at the fit
    regimes_before: dict[str, str]
    regimes_after: dict[str, str]
    evaluations: int
    cost: float
    message: str
    search: SearchSpec = field(default_factory=SearchSpec)


def score(targets: Sequence[Target], metrics: Mapping[str, Mapping[str, float]]) -> pd.DataFrame:
    """One row per target: model value, error [%], the changes from its reference case
    (thesis and ours) and whether their directions agree (within 0.5 % counts as no
    change)."""
    rows = []
    values = {(t.case, t.metric): t.value for t in targets}
    for t in targets:
        model = metrics.get(t.case, {}).get(t.metric, math.nan)
        row = {"group": t.group, "case": t.case, "metric": t.metric, "target": t.value,
               "model": model, "error_pct": 100.0 * (model / t.value - 1.0),
               "direction_agrees": None}
        ref_target = values.get((t.reference, t.metric)) if t.reference else None
        ref_model = metrics.get(t.reference, {}).get(t.metric) if t.reference else None
        if ref_target and ref_model and t.reference != t.case:
            change_target = 100.0 * (t.value / ref_target - 1.0)
            change_model = 100.0 * (model / ref_model - 1.0)
            row.update(target_change_pct=change_target, model_change_pct=change_model)
            same = (abs(change_target) <= SAME_PCT and abs(change_model) <= SAME_PCT) or \
                (change_target * change_model > 0 and abs(change_target) > SAME_PCT
                 and abs(change_model) > SAME_PCT)
            row["direction_agrees"] = bool(same)
        rows.append(row)
    return pd.DataFrame(rows)


def calibrate(
    cases: Mapping[str, Case],
    targets: Sequence[Target],
    factors: list[Factor],
    settings: StudySettings,
    study_file: StudyFile,
    *,
    study_id: str,
    base_overrides: Sequence[str],
    group_choices: dict[str, str],
    config_yaml: str | None = None,
    progress: Callable[[str], None] | None = None,
    reuse: bool = True,
) -> Calibration:
    """Fit ``factors`` of every case in ``cases`` (one per target case name) to the
    targets of ``study_file.fit_groups``; score every target before and after.

    Two phases: a global Optuna search of ``search.trials`` parameter vectors (the
    start values first), because the cost jumps where a case changes regime; then
    :func:`scipy.optimize.least_squares` from the best of them for at most
    ``search.polish`` Jacobians, each made of forward differences evaluated together on
    the workers. ``reuse=False`` (``force=true`` or ``resume=false``) runs every case
    again instead of reading stored runs back."""
    from scipy.optimize import least_squares

    session = StudySession.open(settings, study_id, group_choices=group_choices,
                                config_yaml=config_yaml)
    spec = study_file.search
    if settings.trials:  # study.trials=N: the global search's budget from the command line
        spec = dataclasses.replace(spec, trials=settings.trials)
    fit_groups = check_fit(study_file, targets, factors)
    fit = [t for t in targets if t.group in fit_groups]
    fit_cases = sorted({t.case for t in fit} | {t.reference for t in fit if t.reference})
    all_cases = sorted(cases)
    names = [f.name for f in factors]
    # no target case sets a factor (check_fit), so every case starts from the same values
    start = {n: cases[all_cases[0]].numeric(n) for n in names}
    simulator = _Simulator(cases, session, base_overrides=tuple(base_overrides),
                           reuse=reuse)
    history: list[tuple[float, np.ndarray]] = []  # (cost, u) of every evaluated vector

    def residuals_at(points: Sequence[np.ndarray]) -> list[np.ndarray]:
        params = [_from_scaled(factors, u) for u in points]
        results = simulator.run(params, fit_cases)
        out = []
        for u, p, result in zip(points, params, results, strict=True):
            r = _residuals(fit, result, study_file.change_weight)
            cost = 0.5 * float(r @ r)
            history.append((cost, np.array(u, dtype=float)))
            if progress:
                progress(f"evaluation {len(history)}: cost {cost:.4g} at " + ", ".join(
                    f"{n}={v:.4g}" for n, v in p.items()))
            out.append(r)
        return out

    def jacobian(u: np.ndarray) -> np.ndarray:
        # steps inward from a bound, so every point stays inside the box
        steps = [DIFF_STEP if ui + DIFF_STEP <= 1.0 else -DIFF_STEP for ui in u]
        points = [np.array(u, dtype=float)]
        for i, h in enumerate(steps):
            moved = np.array(u, dtype=float)
            moved[i] += h
            points.append(moved)
        r0, *moved_r = residuals_at(points)
        return np.column_stack([(ri - r0) / h for ri, h in zip(moved_r, steps, strict=True)])

    u0 = _to_scaled(factors, [start[n] for n in names])
    before_metrics: dict[str, dict] = {}
    with session.guard(total=spec.trials + spec.polish, stored=lambda: len(history),
                       unit="parameter vectors"):
        before_metrics = simulator.run([start], all_cases)[0]
        _global_search(u0, residuals_at, factors, spec)
        best = min(history, key=lambda item: item[0])[1]
        solution = least_squares(lambda u: residuals_at([u])[0], best, jac=jacobian,
                                 bounds=(0.0, 1.0), method="trf", x_scale=1.0,
                                 max_nfev=max(spec.polish, 1))
        fitted = _from_scaled(factors, solution.x)
        after_metrics = simulator.run([fitted], all_cases)[0]
    with session.guard(total=spec.trials + spec.polish, stored=lambda: len(history),
                       unit="parameter vectors"):
        std, correlation = _uncertainty(jacobian(solution.x), float(solution.cost), factors,
                                        fitted)
        session.collect()

    def metrics_of(results):
        return {k: {m: v for m, v in r.items() if isinstance(v, int | float)}
                for k, r in results.items()}

    return Calibration(
        study_id, session.root, factors, start, fitted, std, correlation, list(targets),
        tuple(fit_groups), metrics_of(before_metrics), metrics_of(after_metrics),
        {k: str(r.get("regime")) for k, r in before_metrics.items()},
        {k: str(r.get("regime")) for k, r in after_metrics.items()},
        len(history), float(solution.cost), str(solution.message), spec,
    )


def check_fit(study_file: StudyFile, targets: Sequence[Target],
              factors: Sequence[Factor]) -> tuple[str, ...]:
    """The fitted groups, checked: every name in ``fit_groups`` is a group of the
    targets, some target is fitted, and no target case sets a fitted factor itself."""
    where = f"study file {study_file.path}"
    groups = sorted({t.group for t in targets})
    unknown = [g for g in study_file.fit_groups if g not in groups]
    if unknown:
        raise ValueError(f"{where}: fit_groups names {unknown[0]!r}, not a group of the "
                         f"targets: the groups are {', '.join(groups)}")
    fit_groups = study_file.fit_groups or tuple(groups)
    names = {f.name for f in factors}
    for t in targets:
        clash = [item.partition("=")[0] for item in t.overrides
                 if item.partition("=")[0].lstrip("+~") in names]
        if clash:
            raise ValueError(f"{where}: target case {t.case!r} sets {clash[0]}, a factor of "
                             "the fit: a fitted parameter cannot be fixed by a case")
    return fit_groups


def _residuals(fit: Sequence[Target], results: Mapping[str, dict],
               change_weight: float = 0.0) -> np.ndarray:
    """Weighted relative residuals of the fitted targets, ``w (model - target) /
    |target|``, a failed run counting 100 % off; with ``change_weight`` > 0 also
    ``change_weight w ((model - model_ref) - (target - target_ref)) / |target_ref|`` for
    every target with a reference case, so that the fit follows the changes a table
    shows, not only its values."""
    values = {(t.case, t.metric): t.value for t in fit}

    def model(case: str, metric: str) -> float:
        value = results[case].get(metric)
        if results[case].get("status") == "failed" or value is None \
                or not isinstance(value, int | float) or not math.isfinite(value):
            return math.nan
        return float(value)

    r = []
    for t in fit:
        value = model(t.case, t.metric)
        r.append(t.weight * ((value - t.value) / abs(t.value) if math.isfinite(value)
                             else 1.0))
    if change_weight > 0:
        for t in fit:
            reference = values.get((t.reference, t.metric)) if t.reference else None
            if reference is None or t.reference == t.case:
                continue
            value, value_ref = model(t.case, t.metric), model(t.reference, t.metric)
            # both changes relative to the target's reference value: bounded where the
            # model's reference value is near zero (a sealed case)
            change = (value - value_ref - (t.value - reference)) / abs(reference)
            r.append(change_weight * t.weight * (change if math.isfinite(change) else 1.0))
    return np.array(r)


def _global_search(u0: np.ndarray, residuals_at, factors: Sequence[Factor],
                   spec) -> None:
    """``spec.trials`` parameter vectors chosen by the Optuna sampler in scaled
    coordinates, ``spec.batch`` at a time (so the search does not depend on the number
    of workers), the start values first."""
    if spec.trials <= 1:
        residuals_at([u0])
        return
    from .search import import_optuna, sampler_of

    optuna = import_optuna()
    study = optuna.create_study(direction="minimize", sampler=sampler_of(spec))
    study.enqueue_trial({f"u{i}": float(x) for i, x in enumerate(u0)})
    done = 0
    while done < spec.trials:
        trials = [study.ask() for _ in range(min(spec.batch, spec.trials - done))]
        points = [np.array([t.suggest_float(f"u{i}", 0.0, 1.0)
                            for i in range(len(factors))]) for t in trials]
        for trial, r in zip(trials, residuals_at(points), strict=True):
            study.tell(trial, 0.5 * float(r @ r))
        done += len(trials)


def _uncertainty(J: np.ndarray, cost: float, factors: Sequence[Factor],
                 fitted: Mapping[str, float]) -> tuple[dict[str, float], np.ndarray]:
    """Standard errors and correlations from the Jacobian covariance s^2 (J^T J)^-1
    (s^2 the residual variance), mapped from scaled to physical coordinates; NaN where
    J^T J is singular (a parameter the targets do not pin down)."""
    dof = max(J.shape[0] - len(factors), 1)
    s2 = 2.0 * cost / dof
    try:
        cov_u = np.linalg.inv(J.T @ J) * s2
    except np.linalg.LinAlgError:
        cov_u = np.full((len(factors), len(factors)), np.nan)
    derivative = np.array([_scaled_derivative(f, fitted[f.name]) for f in factors])
    cov = cov_u * np.outer(derivative, derivative)
    std = {f.name: float(math.sqrt(cov[i, i])) if cov[i, i] >= 0 else math.nan
           for i, f in enumerate(factors)}
    with np.errstate(invalid="ignore", divide="ignore"):
        d = np.sqrt(np.diag(cov))
        correlation = cov / np.outer(d, d)
    return std, correlation


class _Simulator:
    """Metrics of target cases at parameter vectors, every new run stored and every
    stored one read back (so a killed calibration resumes where it stopped)."""

    def __init__(self, cases: Mapping[str, Case], session: StudySession, *,
                 base_overrides: tuple[str, ...], reuse: bool = True) -> None:
        self.cases, self.session = dict(cases), session
        self.base_overrides = base_overrides
        self.stored: dict[str, dict] = {}
        rows = session.frame().to_dict("records")
        if reuse:
            self.stored = {row["run_id"]: row for row in rows}
        self.next_index = max((int(r["sample_index"]) for r in rows), default=-1) + 1

    def run(self, params: Sequence[Mapping[str, float]],
            which: Sequence[str]) -> list[dict[str, dict]]:
        """For each parameter vector, {case: record} of the ``which`` cases; the runs
        not stored yet go to the workers together."""
        out: list[dict[str, dict]] = [{} for _ in params]
        todo: list[tuple[int, str, str]] = []  # (vector, case, run id)
        queued: dict[str, list[tuple[int, str]]] = {}
        for k, p in enumerate(params):
            for name in which:
                run_id = self.cases[name].with_values(typed_row(self.cases[name], p)).config_hash
                if run_id in self.stored:
                    out[k][name] = self.stored[run_id]
                elif run_id in queued:
                    queued[run_id].append((k, name))
                else:
                    queued[run_id] = [(k, name)]
                    todo.append((k, name, run_id))
        if not todo:
            return out
        indices = list(range(self.next_index, self.next_index + len(todo)))
        self.next_index += len(todo)
        session = self.session
        evaluate = functools.partial(_evaluate_case, cases=self.cases,
                                     base_overrides=self.base_overrides,
                                     study_id=session.study_id,
                                     group_choices=session.group_choices)
        rows = [{"case": name, **typed_row(self.cases[name], params[k])}
                for k, name, _ in todo]
        overrides = {i: [*self.base_overrides, *_case_overrides(self.cases, row["case"]),
                         *row_overrides({k: v for k, v in row.items() if k != "case"})]
                     for i, row in zip(indices, rows, strict=True)}
        records = session.run(rows, evaluate, sample_indices=indices,
                              overrides_of=overrides.__getitem__, progress=False)
        for (_, _, run_id), record in zip(todo, records, strict=True):
            self.stored[run_id] = record
            for k, name in queued[run_id]:
                out[k][name] = record
        return out


def _evaluate_case(index: int, row: dict, *, cases: dict[str, Case],
                   base_overrides: tuple[str, ...], study_id: str,
                   group_choices: dict) -> dict:
    """A worker: one target case at one parameter vector."""
    row = dict(row)
    name = row.pop("case")
    return evaluate_row(index, row, base_case=cases[name],
                        base_overrides=(*base_overrides, *_case_overrides(cases, name)),
                        study_id=study_id, group_choices={**group_choices, "case": name})


def _case_overrides(cases: Mapping[str, Case], name: str) -> tuple[str, ...]:
    return tuple(cases[name].labels.get("overrides", "").split())
