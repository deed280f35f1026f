"""Run a comparison study: every sample of the factors' distributions under every
variant (common random numbers), stored, resumable.

``study=compare`` answers "is option A better than option B?" — a glove against the
bare hand, one design against another — from as few runs as possible. Its study file
names two or more **variants**, each a list of overrides (group options or parameter
values), and the factors of an uncertainty study (:mod:`.distributions`)::

    variants:
      bare hand: [glove=none]
      air-bladder glove: [glove=dong_air_bladder]
    factors:
      tool.mass_bit_kg: {distribution: normal, relative: true, sd: 0.015}
      hav: {distribution: discrete, options: {adewusi_6dof_p50: 0.5, adewusi_6dof_p75: 0.5}}

One scrambled Sobol' sample of ``study.n`` rows is drawn (as ``study=uncertainty``
draws it) and each sample runs under each variant, so that the per-sample difference
cancels what the samples share; the statistics are in :mod:`.comparison_analysis`.

**Rows.** Sample ``s`` under the ``v``-th variant is design row ``s * V + v`` of ``V``
variants (the runner's and the resume's index: a study stopped half-way holds whole
pairs first). Its stored row carries ``sample_index = s`` and ``variant`` (the name), so
the rows of one sample pair up by ``sample_index``; the store keys a row by
``(study_id, variant, sample_index, run_id)`` (:mod:`.store`), so no two variants'
rows merge, even were their configurations the same.

Everything is checked before a row runs (:func:`comparison_plan`), one line naming
the field: fewer than two variants, variants that compose the same model, a variant
override that a factor would overwrite (or a factor that would overwrite what the
variants differ in), an override every variant sets over the command line's.
"""

from __future__ import annotations

import functools
import logging
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..sim.case import Case
from .design import row_overrides
from .distributions import UncertainFactor, UncertainSample, sample_uncertain
from .execute import study_id_of
from .session import StudySession, evaluate_row
from .settings import StudySettings
from .store import SUCCESS_STATUSES, VARIANT_COLUMN, record_failure
from .study_file import StudyFile, typed_row
from .uncertainty import Variant, _variant_of

__all__ = [
    "ComparisonVariant",
    "ComparisonPlan",
    "ComparisonRun",
    "ComparisonSession",
    "parse_variants",
    "comparison_plan",
    "run_comparison_study",
    "variant_values",
    "MAX_NAME_CHARS",
    "EXECUTION_PREFIXES",
]

log = logging.getLogger("hammerstudy")

#: A variant's name is at most this long (it heads the report's columns).
MAX_NAME_CHARS = 60
#: Overrides that say how a job runs, not what a row simulates: no variant sets them.
EXECUTION_PREFIXES = ("study", "rerun", "resume", "force", "hydra")
_OVERRIDE = re.compile(r"^([A-Za-z_]\w*(?:\.[A-Za-z_]\w*)*)=(.*)$")


@dataclass(frozen=True)
class ComparisonVariant:
    """One variant of a comparison: its ``name`` (the stored ``variant``) and the
    ``overrides`` that make it (after the study file's and the command line's);
    ``group_choices`` the config-group options they choose (for the stored
    ``group.<g>`` columns)."""

    name: str
    overrides: tuple[str, ...]
    group_choices: Mapping[str, str] = field(default_factory=dict)

    def keys(self) -> list[str]:
        """The keys its overrides set (``glove``, ``tool.speed_bpm``)."""
        return [o.partition("=")[0] for o in self.overrides]


def parse_variants(value: Any, where: str) -> tuple[ComparisonVariant, ...]:
    """The ``variants`` field of a comparison's study file: a mapping of two or more
    names to lists of ``key=value`` overrides. One ``ValueError`` line naming
    ``variants`` (or ``variants.<name>``) for the first problem. (What the overrides
    compose, and whether they differ, needs the configuration:
    :func:`comparison_plan`.)"""
    example = ("e.g. {bare hand: [glove=none], air-bladder glove: "
               "[glove=dong_air_bladder]}")
    if not isinstance(value, Mapping):
        raise ValueError(f"{where}: variants must map each variant's name to its list of "
                         f"overrides, {example}")
    if len(value) < 2:
        got = f"only {', '.join(map(repr, value))}" if value else "none"
        raise ValueError(f"{where}: variants: a comparison needs two or more variants, got "
                         f"{got}; {example}")
    out = []
    for name, overrides in value.items():
        if not isinstance(name, str) or not name.strip() or name != name.strip() \
                or len(name) > MAX_NAME_CHARS or not name.isprintable():
            raise ValueError(f"{where}: variants: {name!r} is not allowed as a variant's "
                             f"name: give text of 1-{MAX_NAME_CHARS} printable characters "
                             "without leading or trailing spaces")
        place = f"{where}: variants.{name}"
        if isinstance(overrides, str) or not isinstance(overrides, Sequence):
            raise ValueError(f"{place} = {overrides!r} is not a list of overrides: give "
                             "e.g. [glove=dong_air_bladder, tool.speed_bpm=1900] ([] for "
                             "the configuration as it is)")
        seen: dict[str, str] = {}
        for i, item in enumerate(overrides):
            match = _OVERRIDE.match(item) if isinstance(item, str) else None
            if match is None:
                raise ValueError(f"{place}[{i}] = {item!r} is not an override: give "
                                 "key=value, e.g. glove=dong_air_bladder or "
                                 "tool.speed_bpm=1900")
            key = match.group(1)
            if key.startswith(EXECUTION_PREFIXES):
                raise ValueError(f"{place}[{i}] = {item!r}: a variant sets the model of its "
                                 "rows (tool.*, hav.*, glove.*, workpiece.*, sim.*, "
                                 "exposure.* and the groups' options), not how the study "
                                 "runs; give that on the command line")
            if key in seen:
                raise ValueError(f"{place}: {key} is set twice ({seen[key]!r} and {item!r}): "
                                 "keep one")
            seen[key] = item
        out.append(ComparisonVariant(name, tuple(str(o).strip() for o in overrides)))
    return tuple(out)


@dataclass(frozen=True)
class ComparisonPlan:
    """What a comparison's rows are, checked before any of them runs: the factors (the
    same for every variant), the variants in their order, and for each variant's name
    its composed case per combination of the factors' group options (as
    ``study=uncertainty`` composes them, keyed by the options)."""

    factors: tuple[UncertainFactor, ...]
    variants: tuple[ComparisonVariant, ...]
    cases: Mapping[str, Mapping[tuple, Variant]]

    @property
    def names(self) -> list[str]:
        return [v.name for v in self.variants]

    def design_rows(self, sample: UncertainSample) -> list[dict]:
        """The design's rows: row ``s * V + v`` is sample ``s`` (under variant ``v``)."""
        return [row for row in sample.rows for _ in self.variants]


@dataclass
class ComparisonRun:
    """A comparison study that has run: its plan, the sample, one stored row per
    variant and sample (``frame``)."""

    study_id: str
    root: Path
    settings: StudySettings
    study_file: StudyFile
    plan: ComparisonPlan
    sample: UncertainSample
    frame: pd.DataFrame = field(default_factory=pd.DataFrame)
    store: Any = None

    @property
    def factors(self) -> tuple[UncertainFactor, ...]:
        return self.plan.factors


@dataclass
class ComparisonSession(StudySession):
    """The session of a comparison study: the runner and the resume index rows by
    their design row ``s * V + v``; the stored rows carry ``sample_index = s`` and their
    variant's name. ``names`` are the variants in their order, ``variant_groups`` the
    group options each variant's overrides choose."""

    names: tuple[str, ...] = ()
    variant_groups: dict[str, dict[str, str]] = field(default_factory=dict)

    def locate(self, design_index: int) -> tuple[int, str]:
        """The ``(sample index, variant name)`` of a design row."""
        sample, v = divmod(int(design_index), len(self.names))
        return sample, self.names[v]

    def stored_indices(self) -> set[int]:
        """The design rows stored with status ok or weak-regime (what resume skips)."""
        frame = self.frame()
        if frame.empty or VARIANT_COLUMN not in frame:
            return set()
        position = {name: v for v, name in enumerate(self.names)}
        ok = frame["status"].isin(SUCCESS_STATUSES) & frame[VARIANT_COLUMN].isin(position)
        return {int(s) * len(self.names) + position[name] for s, name in
                zip(frame.loc[ok, "sample_index"], frame.loc[ok, VARIANT_COLUMN], strict=True)}

    def records(self, batch: Sequence[Mapping], overrides_of: Callable[[int], list[str]]
                ) -> list[dict]:
        """Store records of a runner batch, each under its sample index and variant (a
        crashed worker's as a failure row with its variant's group options)."""
        out = []
        for rec in batch:
            design = int(rec["sample_index"])
            sample, name = self.locate(design)
            groups = {**self.group_choices, **self.variant_groups.get(name, {})}
            if "run_id" in rec:
                record = {k: v for k, v in rec.items() if k != "kind"}
            else:
                record = record_failure(None, study_id=self.study_id, sample_index=design,
                                        error=rec.get("error") or "worker failed",
                                        kind=rec.get("kind") or "crash",
                                        group_choices=groups, overrides=overrides_of(design))
            record.update({"sample_index": sample, VARIANT_COLUMN: name})
            out.append(record)
        return out


def _evaluate(index: int, row: dict, *, cases: Mapping[str, Mapping[tuple, Variant]],
              names: tuple[str, ...], groups: tuple[str, ...], study_id: str) -> dict:
    """Run design row ``index`` (a worker): the sample's values on its variant's case of
    the row's group options."""
    variant, values = _variant_of(row, cases[names[index % len(names)]], groups)
    return evaluate_row(index, values, base_case=variant.case,
                        base_overrides=variant.overrides, study_id=study_id,
                        group_choices=dict(variant.group_choices))


def comparison_plan(study_file: StudyFile, variants: Sequence[ComparisonVariant],
                    base: Sequence[str], configuration: Any) -> ComparisonPlan:
    """Check a comparison before any row runs and compose every variant's case of
    every combination of the factors' group options (``configuration``: the
    :class:`~hammerstudy.study.configuration.Configuration` the app hands down). One
    ``ValueError`` line naming the field for the first problem:

    * a variant's override of a key a factor draws (``variants.<name>``: the factor
      would overwrite it), or of a parameter of a group whose option a factor draws;
    * a key the study file's overrides or the command line set that every variant sets
      (it would be ignored);
    * a variant that does not compose (its error, under ``variants.<name>``), and the
      factors' own checks under each variant (``study=uncertainty``'s);
    * a factor on a parameter the variants differ in (``factors.<key>``: it would
      overwrite what they differ in);
    * two variants that compose the same model in every combination of options."""
    from .uncertainty import uncertainty_plan

    where = f"study file {study_file.path}"
    variants = tuple(variants)
    if len(variants) < 2:
        raise ValueError(f"{where}: variants: a comparison needs two or more variants, got "
                         f"{len(variants)}")
    drawn = set(study_file.factors)
    groups = set(configuration.groups)
    for v in variants:
        for item in v.overrides:
            key = item.partition("=")[0]
            owner = key.partition(".")[0]
            if key in drawn:
                what = f"the {key} option" if key in groups else key
                raise ValueError(f"{where}: variants.{v.name}: {item} would be overwritten: "
                                 f"factors.{key} draws {what} in every row; drop one of them")
            if owner != key and owner in drawn and owner in groups:
                raise ValueError(f"{where}: variants.{v.name}: {item} sets a parameter of "
                                 f"the {owner} option that factors.{owner} draws in every "
                                 f"row: every drawn option would take it; give each option "
                                 f"its own file (--config-dir), or drop one of them")
    for item in base:
        key = item.partition("=")[0].strip().lstrip("+~")
        if key and all(key in v.keys() for v in variants):
            source = ("its overrides set" if item in study_file.overrides
                      else "the command line sets")
            raise ValueError(f"{where}: {source} {item}, but every variant sets {key}: the "
                             "override would be ignored; drop it (or a variant's)")
    cases: dict[str, Mapping[tuple, Variant]] = {}
    chosen: list[ComparisonVariant] = []
    factors: tuple[UncertainFactor, ...] | None = None
    for v in variants:
        overrides = [*base, *v.overrides]
        try:
            case = configuration.case(overrides)
        except ValueError as error:
            raise ValueError(f"{where}: variants.{v.name}: {error}") from None
        try:
            plan = uncertainty_plan(study_file, overrides, case, configuration)
        except ValueError as error:
            raise ValueError(f"{error} (under variants.{v.name})") from None
        if factors is None:
            factors = plan.factors
        cases[v.name] = plan.variants
        own = {g: configuration.chosen_option(g, overrides) for g in v.keys() if g in groups}
        chosen.append(ComparisonVariant(v.name, v.overrides, own))
    factors = factors or ()
    _check_factors_shared(where, factors, chosen, cases)
    _check_variants_differ(where, chosen, cases)
    return ComparisonPlan(factors, tuple(chosen), cases)


def _check_factors_shared(where: str, factors: Sequence[UncertainFactor],
                          variants: Sequence[ComparisonVariant],
                          cases: Mapping[str, Mapping[tuple, Variant]]) -> None:
    """A factor's parameter must have one value in every variant's cases: a factor on
    a parameter the variants differ in would overwrite their difference."""
    for factor in factors:
        if factor.is_group:
            continue
        values = {v.name: sorted({c.case.numeric(factor.name) for c in cases[v.name].values()})
                  for v in variants}
        if len({tuple(x) for x in values.values()}) > 1:
            shown = ", ".join(f"{name}: {'/'.join(f'{x:g}' for x in xs)}"
                              for name, xs in values.items())
            raise ValueError(f"{where}: factors.{factor.name} draws {factor.name} in every "
                             f"row, but the variants differ in it ({shown}): the factor "
                             "would overwrite what they differ in; drop it from the "
                             "factors, or compare what it does not draw")


def _check_variants_differ(where: str, variants: Sequence[ComparisonVariant],
                           cases: Mapping[str, Mapping[tuple, Variant]]) -> None:
    """Two variants whose cases are the same model in every combination of options
    compare nothing."""
    for j, b in enumerate(variants):
        for a in variants[:j]:
            same = all(cases[a.name][key].case.config_hash == cases[b.name][key].case.config_hash
                       for key in cases[a.name])
            if same:
                what = " ".join(b.overrides) or "no overrides"
                raise ValueError(f"{where}: variants.{b.name} ({what}) composes the same "
                                 f"model as variants.{a.name}: a comparison needs variants "
                                 "that differ; change one of them, or drop it")


def run_comparison_study(
    nominal_case: Case,
    plan: ComparisonPlan,
    settings: StudySettings,
    study_file: StudyFile,
    *,
    base_overrides: Sequence[str],
    group_choices: Mapping[str, str],
    resume: bool,
    force: bool,
    config_yaml: str | None = None,
) -> ComparisonRun:
    """Sample ``settings.n`` rows of the factors (seed ``settings.seed``), run each
    under every variant of ``plan`` unless stored, and collect the store."""
    sample = sample_uncertain(plan.factors, settings.n, settings.seed)
    groups = tuple(f.name for f in plan.factors if f.is_group)
    names = tuple(plan.names)
    study_id = study_id_of(settings, study_file, nominal_case, base_overrides)
    session = ComparisonSession.open(settings, study_id, group_choices=group_choices,
                                     config_yaml=config_yaml)
    session.names = names
    session.variant_groups = {v.name: dict(v.group_choices) for v in plan.variants}
    cases = {name: {key: Variant(c.case, c.overrides,
                                 {**group_choices, **by_name.group_choices, **c.group_choices})
                    for key, c in plan.cases[name].items()}
             for name, by_name in zip(names, plan.variants, strict=True)}
    rows = plan.design_rows(sample)
    evaluate = functools.partial(_evaluate, cases=cases, names=names, groups=groups,
                                 study_id=study_id)

    def overrides_of(index: int) -> list[str]:
        variant, values = _variant_of(rows[index], cases[names[index % len(names)]], groups)
        return [*variant.overrides, *row_overrides(typed_row(variant.case, values))]

    frame = session.run_design_rows(rows, evaluate, overrides_of=overrides_of,
                                    resume=resume, force=force, name=study_file.name)
    if not frame.empty:
        frame = frame.sort_values(["sample_index", VARIANT_COLUMN], key=_variant_order(names)
                                  ).reset_index(drop=True)
    return ComparisonRun(study_id, session.root, settings, study_file, plan, sample, frame,
                         session.store)


def _variant_order(names: Sequence[str]):
    position = {name: v for v, name in enumerate(names)}

    def key(column: pd.Series) -> pd.Series:
        return column.map(position) if column.name == VARIANT_COLUMN else column
    return key


def variant_values(frame: pd.DataFrame, n: int, names: Sequence[str], column: str
                   ) -> dict[str, np.ndarray]:
    """``column`` of the stored rows per variant (in ``names``' order), each an array
    in sample order (NaN for a sample with no stored row under it, or a failed one)."""
    out = {name: np.full(n, np.nan) for name in names}
    if frame.empty or column not in frame or VARIANT_COLUMN not in frame:
        return out
    ok = frame["status"] != "failed"
    for name in names:
        rows = frame[ok & (frame[VARIANT_COLUMN] == name)]
        out[name][rows["sample_index"].to_numpy(dtype=int)] = rows[column].to_numpy(float)
    return out
