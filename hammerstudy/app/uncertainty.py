"""``study=uncertainty``: check an uncertainty study file against the configuration,
compose a case per combination of its discrete group options, run it and write its
report (the study layer: :mod:`hammerstudy.study.uncertainty`)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import yaml
from omegaconf import DictConfig, OmegaConf

from ..sim.case import Case
from ..study.distributions import UncertainFactor
from ..study.settings import StudySettings
from ..study.study_file import StudyFile
from ..study.uncertainty import (
    Variant,
    run_uncertainty_study,
    uncertain_factors,
    variant_keys,
)
from .build import (
    CHOICE_GROUPS,
    GRIP_KINDS,
    build_case,
    check_group_choices,
    compose_checked,
    grip_message,
    reference_overrides,
)
from .compose import available_options, package_conf

__all__ = ["UncertaintyPlan", "uncertainty_plan", "run_uncertainty"]

#: The config groups whose option a factor may draw (``study`` and ``solver`` say how a
#: row is run, not what is built or used).
OPTION_GROUPS = tuple(g for g in CHOICE_GROUPS if g not in ("study", "solver"))


@dataclass(frozen=True)
class UncertaintyPlan:
    """What an uncertainty study's rows vary: its factors and the composed
    :class:`Variant` of every combination of group options."""

    factors: tuple[UncertainFactor, ...]
    variants: Mapping[tuple, Variant]


def configured_option(group: str, overrides: Sequence[str]) -> str:
    """The option of ``group`` that ``overrides`` (the last ``group=...``) or else the
    package's ``config.yaml`` chooses."""
    chosen = [o.partition("=")[2].strip() for o in overrides
              if o.partition("=")[0].lstrip("+") == group]
    if chosen:
        return chosen[-1]
    defaults = yaml.safe_load(package_conf().joinpath("config.yaml").read_text())["defaults"]
    for entry in defaults:
        if isinstance(entry, dict) and group in entry:
            return str(entry[group])
    return ""  # pragma: no cover - every option group has a default


def uncertainty_plan(settings: StudySettings, study_file: StudyFile, base: Sequence[str],
                     case: Case) -> UncertaintyPlan:
    """Check the factors of ``study_file`` (distributions, declared ranges, option
    names, what the command line also fixes) and compose every variant, before any row
    runs; one ``ValueError`` line for the first problem."""
    where = f"study file {study_file.path}"
    groups = [k for k in study_file.factors if k in OPTION_GROUPS]
    for key in study_file.factors:
        if key in CHOICE_GROUPS and key not in OPTION_GROUPS:
            raise ValueError(f"{where}: factors.{key}: the {key} group says how a row is run, "
                             f"not what it simulates; choose it on the command line "
                             f"(factors may draw the options of {', '.join(OPTION_GROUPS)})")
    nominals = {g: configured_option(g, base) for g in groups}
    factors = uncertain_factors(study_file, case, group_nominals=nominals)
    for factor in factors:
        if factor.is_group:
            known = available_options(factor.name)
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
            check_group_choices(overrides)
            composed = compose_checked(overrides)
            variant_case = build_case(
                composed, reference_cfg=compose_checked(reference_overrides(overrides)))
        except ValueError as error:
            raise ValueError(f"{where}: with {' '.join(chosen)}: {error}") from None
        if any(f.name == "hav.grip_n" for f in factors) \
                and str(composed.hav.kind) not in GRIP_KINDS:
            raise ValueError(f"{where}: factors.hav.grip_n: {grip_message(str(composed.hav.kind))}")
        variants[key] = Variant(variant_case, tuple(overrides), dict(zip(groups, key,
                                                                         strict=True)))
    return UncertaintyPlan(factors, variants)


def run_uncertainty(cfg: DictConfig, settings: StudySettings, study_file: StudyFile,
                    base: Sequence[str], case: Case, plan: UncertaintyPlan,
                    group_choices: Mapping[str, str]) -> Path:
    """Run the uncertainty study and write its report; returns the store directory."""
    from ..report.uncertainty import write_uncertainty_report

    variants = {key: Variant(v.case, v.overrides, {**group_choices, **v.group_choices})
                for key, v in plan.variants.items()}
    run = run_uncertainty_study(case, variants, settings, study_file, plan.factors,
                                base_overrides=base, group_choices=group_choices,
                                resume=bool(cfg.resume), force=bool(cfg.force),
                                config_yaml=OmegaConf.to_yaml(cfg))
    write_uncertainty_report(run)
    return run.root
