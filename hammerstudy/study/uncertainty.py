"""Run an uncertainty study: sample the factors' distributions, run the rows, store them.

``study=uncertainty`` propagates manufacturing tolerances and working conditions (a
distribution per factor, :mod:`hammerstudy.study.distributions`) through the model to
the distribution of the metrics: the probability of exceeding the EU exposure values,
the probability of each regime, which tolerance matters. The rows run on the same
runners, store and resume as every design (:class:`~hammerstudy.study.session.
StudySession`); the analysis is in :mod:`hammerstudy.study.uncertainty_analysis`.

A discrete factor of a config group (``hav``, ``glove``) chooses a composed case: the
configuration the app hands down composes one :class:`Variant` per combination of such
options (:func:`uncertainty_plan`), and each row runs on its own variant's case, its
stored overrides naming the options.
"""

from __future__ import annotations

import functools
import itertools
import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..sim.case import Case
from .configuration import Configuration
from .design import row_overrides
from .distributions import (
    TAIL_PROBABILITY,
    UncertainFactor,
    UncertainSample,
    parse_uncertain_factor,
    sample_uncertain,
    support,
)
from .execute import study_id_of
from .session import StudySession, evaluate_row
from .settings import StudySettings
from .study_file import StudyFile, check_integer_values, typed_row

__all__ = [
    "Variant",
    "UncertaintyPlan",
    "uncertainty_plan",
    "UncertaintyRun",
    "uncertain_factors",
    "group_option_keys",
    "run_uncertainty_study",
]

log = logging.getLogger("hammerstudy")


@dataclass(frozen=True)
class Variant:
    """One combination of the discrete group options: the composed case its rows start
    from, the overrides that compose it, and its group choices (for the records)."""

    case: Case
    overrides: tuple[str, ...]
    group_choices: Mapping[str, str]


@dataclass
class UncertaintyRun:
    """An uncertainty study that has run: its rows, the sample and the factors."""

    study_id: str
    root: Path
    settings: StudySettings
    study_file: StudyFile
    factors: tuple[UncertainFactor, ...]
    sample: UncertainSample
    frame: pd.DataFrame = field(default_factory=pd.DataFrame)
    store: Any = None


def group_option_keys(study_file: StudyFile, groups: Sequence[str]) -> list[str]:
    """The factors of ``study_file`` that choose a config group's option."""
    return [k for k in study_file.factors if isinstance(k, str) and k in groups]


def uncertain_factors(study_file: StudyFile, case: Case, *,
                      group_nominals: Mapping[str, str]) -> tuple[UncertainFactor, ...]:
    """The factors of an uncertainty study file, checked against the model of ``case``:
    every value a continuous distribution can draw (up to its 1e-7 tails) and every
    discrete value in its parameter's declared range; an integer parameter only with
    discrete integer values; no parameter of a group whose option is itself a factor.
    ``group_nominals`` maps each config group that a factor chooses to its configured
    option (the caller checks the option names)."""
    where = f"study file {study_file.path}"
    factors = []
    for name, body in study_file.factors.items():
        if not isinstance(name, str):
            raise ValueError(f"{where}: factor key {name!r} is not a dotted parameter key "
                             "or a config group")
        if name in group_nominals:
            factors.append(parse_uncertain_factor(name, body, nominal=group_nominals[name],
                                                  is_group=True, where=where))
            continue
        group = name.partition(".")[0]
        if group in group_nominals:
            raise ValueError(f"{where}: factors.{name}: {group} is itself a factor (its "
                             f"option is drawn), so {name} has no single value to vary; "
                             f"set it in each option's own file (e.g. hav/<option>.yaml, with "
                             f"--config-dir for your own), or drop one of the two")
        try:
            nominal = case.numeric(name)
        except ValueError as error:
            raise ValueError(f"{where}: factors.{name}: {error}") from None
        factor = parse_uncertain_factor(name, body, nominal=nominal, is_group=False,
                                        where=where)
        _check_in_range(factor, case, where)
        factors.append(factor)
    if not factors:
        raise ValueError(f"{where}: no factors")
    return tuple(factors)


def _check_in_range(factor: UncertainFactor, case: Case, where: str) -> None:
    place = f"{where}: factors.{factor.name}"
    if case.field_type(factor.name) is int:
        if not factor.is_discrete:
            raise ValueError(f"{place}: {factor.name} is an integer parameter: a "
                             f"{factor.distribution} draws continuous values, which would "
                             "run rounded; give {distribution: discrete, values: {N: p}}")
        check_integer_values(factor.name, list(factor.options), f"{place}.values")
    values = list(factor.options) if factor.is_discrete else list(support(factor))
    for value in values:
        try:
            case.with_values(typed_row(case, {factor.name: value}))
        except ValueError as error:
            if factor.is_discrete:
                raise ValueError(f"{place}: value {value:g} is not allowed ({error})") from None
            if factor.distribution in ("truncnormal", "uniform", "triangular"):
                raise ValueError(f"{place}: {factor.describe()}: bound {value:g} is outside "
                                 f"the parameter's declared range ({error})") from None
            raise ValueError(f"{place}: {factor.describe()} reaches {value:.6g} (its "
                             f"{TAIL_PROBABILITY:g} tail quantile), outside the parameter's "
                             f"declared range ({error}): use a truncnormal with bounds "
                             "inside it, or a smaller spread") from None


def variant_keys(factors: Sequence[UncertainFactor]) -> list[tuple]:
    """Every combination of the group factors' options, in the order of their files."""
    groups = [f.options for f in factors if f.is_group]
    return [tuple(c) for c in itertools.product(*groups)]


#: The config groups that say how a row is run, not what it simulates: a factor may not
#: draw their options.
RUN_GROUPS = ("study", "solver")


@dataclass(frozen=True)
class UncertaintyPlan:
    """What an uncertainty study's rows vary: its factors and the composed
    :class:`Variant` of every combination of group options."""

    factors: tuple[UncertainFactor, ...]
    variants: Mapping[tuple, Variant]


def uncertainty_plan(study_file: StudyFile, base: Sequence[str], case: Case,
                     configuration: Configuration) -> UncertaintyPlan:
    """Check the factors of ``study_file`` (distributions, declared ranges, option
    names, what the command line also fixes) and compose every variant, before any row
    runs; one ``ValueError`` line for the first problem."""
    where = f"study file {study_file.path}"
    option_groups = [g for g in configuration.groups if g not in RUN_GROUPS]
    groups = [k for k in study_file.factors if k in option_groups]
    for key in study_file.factors:
        if key in configuration.groups and key not in option_groups:
            raise ValueError(f"{where}: factors.{key}: the {key} group says how a row is run, "
                             f"not what it simulates; choose it on the command line "
                             f"(factors may draw the options of {', '.join(option_groups)})")
    nominals = {g: configuration.chosen_option(g, base) for g in groups}
    factors = uncertain_factors(study_file, case, group_nominals=nominals)
    for factor in factors:
        if factor.is_group:
            known = configuration.options(factor.name)
            unknown = [o for o in factor.options if o not in known]
            if unknown:
                raise ValueError(f"{where}: factors.{factor.name}.options: unknown "
                                 f"{factor.name} option {unknown[0]!r}: available options "
                                 f"are {', '.join(known)}")
        fixed = [o for o in base if o.partition("=")[0].strip().lstrip("+") == factor.name]
        body = study_file.factors[factor.name]
        if fixed and not (isinstance(body, dict) and body.get("relative") is True):
            source = ("its overrides set" if fixed[-1] in study_file.overrides
                      else "the command line sets")
            raise ValueError(f"{where}: {source} {fixed[-1]}, but factors."
                             f"{factor.name} draws it in every row: the override would be "
                             "ignored; drop one of them")
    variants = {}
    for key in variant_keys(factors):
        chosen = [f"{g}={option}" for g, option in zip(groups, key, strict=True)]
        overrides = [*base, *chosen]
        try:
            variant_case = configuration.case(overrides)
        except ValueError as error:
            raise ValueError(f"{where}: with {' '.join(chosen)}: {error}") from None
        if any(f.name == "hav.grip_n" for f in factors):
            no_grip = configuration.no_grip(variant_case)
            if no_grip:
                raise ValueError(f"{where}: factors.hav.grip_n: {no_grip}")
        variants[key] = Variant(variant_case, tuple(overrides), dict(zip(groups, key,
                                                                         strict=True)))
    return UncertaintyPlan(factors, variants)


def _variant_of(row: Mapping[str, Any], variants: Mapping[tuple, Variant],
                groups: tuple[str, ...]) -> tuple[Variant, dict[str, Any]]:
    """The :class:`Variant` of a row's group options, and its parameter values."""
    variant = variants[tuple(row[g] for g in groups)]
    return variant, {k: v for k, v in row.items() if k not in groups}


def _evaluate(index: int, row: dict, *, variants: Mapping[tuple, Variant],
              groups: tuple[str, ...], study_id: str) -> dict:
    """Run one row on the case of its group options (a worker)."""
    variant, values = _variant_of(row, variants, groups)
    return evaluate_row(index, values, base_case=variant.case,
                        base_overrides=variant.overrides, study_id=study_id,
                        group_choices=dict(variant.group_choices))


def run_uncertainty_study(
    nominal_case: Case,
    variants: Mapping[tuple, Variant],
    settings: StudySettings,
    study_file: StudyFile,
    factors: Sequence[UncertainFactor],
    *,
    base_overrides: Sequence[str],
    group_choices: Mapping[str, str],
    resume: bool,
    force: bool,
    config_yaml: str | None = None,
) -> UncertaintyRun:
    """Sample ``settings.n`` rows of the factors (seed ``settings.seed``), run those not
    stored yet, and collect the store. ``variants`` holds a :class:`Variant` per
    combination of group options (one, keyed ``()``, when no factor is a group)."""
    factors = tuple(factors)
    sample = sample_uncertain(factors, settings.n, settings.seed)
    groups = tuple(f.name for f in factors if f.is_group)
    study_id = study_id_of(settings, study_file, nominal_case, base_overrides)
    session = StudySession.open(settings, study_id, group_choices=group_choices,
                                config_yaml=config_yaml)
    rows = sample.rows
    evaluate = functools.partial(_evaluate, variants=dict(variants), groups=groups,
                                 study_id=study_id)

    def overrides_of(index: int) -> list[str]:
        variant, values = _variant_of(rows[index], variants, groups)
        return [*variant.overrides, *row_overrides(typed_row(variant.case, values))]

    frame = session.run_design_rows(rows, evaluate, overrides_of=overrides_of,
                                    resume=resume, force=force, name=study_file.name)
    return UncertaintyRun(study_id, session.root, settings, study_file, factors, sample,
                          frame, session.store)


def aligned(frame: pd.DataFrame, n: int, column: str) -> np.ndarray:
    """The column of the stored rows as an array in sample order (NaN for a sample
    with no stored row, or a failed one)."""
    out = np.full(n, np.nan)
    if frame.empty or column not in frame:
        return out
    ok = frame["status"] != "failed"
    index = frame.loc[ok, "sample_index"].to_numpy(dtype=int)
    out[index] = frame.loc[ok, column].to_numpy(dtype=float)
    return out
