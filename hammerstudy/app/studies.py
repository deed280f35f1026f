"""Design studies inside one Hydra job: ``study=grid``, ``study=sobol``, ``study=morris``.

A design row is not a Hydra job (Hydra costs 0.1-0.5 s a job, more than a run): this
module composes the configuration once — the study file's ``overrides`` first, then
the command line's — into a :class:`~hammerstudy.sim.case.Case`, and hands it with the
study settings to :func:`hammerstudy.study.execute.run_design_study`, which applies
every row to that case on the workers; :func:`hammerstudy.report.design.
write_design_report` analyses the result. Study files: ``docs/studies.md``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from ..report.design import write_design_report
from ..sim.case import Case
from ..study.execute import run_design_study
from ..study.settings import DESIGN_KINDS, StudySettings
from ..study.study_file import StudyFile, design_factors, load_study_file
from .build import (
    build_case,
    build_study_settings,
    check_group_choices,
    compose_checked,
    reference_overrides,
)
from .compose import config_dirs

__all__ = ["prepare_study", "run_study", "EXECUTION_PREFIXES"]

#: Overrides that say how a job runs, not what a row simulates.
EXECUTION_PREFIXES = ("study", "rerun", "resume", "force", "hydra")


def _base_overrides(study_file: StudyFile, overrides: Sequence[str]) -> tuple[str, ...]:
    user = tuple(o for o in overrides if not o.lstrip("+~").startswith(EXECUTION_PREFIXES))
    return (*study_file.overrides, *user)


def prepare_study(
    cfg: DictConfig, overrides: Sequence[str]
) -> tuple[StudySettings, StudyFile, tuple[str, ...], Case, list]:
    """Check everything a design study needs before a row runs: its settings, study
    file, overrides and factors. Returns ``(settings, study file, base overrides, base
    case, factors)``."""
    settings = build_study_settings(cfg)
    if settings.kind not in DESIGN_KINDS:
        raise ValueError(f"study.kind = {settings.kind!r} is not a design study")
    if settings.kind == "sobol":
        from ..study.design import check_power_of_two

        check_power_of_two(settings.n, field="study.n")
    study_file = load_study_file(settings.design, config_dirs())
    base = _base_overrides(study_file, overrides)
    try:
        check_group_choices(base)
        base_cfg = compose_checked(base)
        case = build_case(base_cfg, reference_cfg=compose_checked(reference_overrides(base)))
    except ValueError as error:
        if any(o in study_file.overrides for o in base):
            raise ValueError(f"{error} (with the overrides of study file "
                             f"{study_file.path})") from None
        raise
    factors = design_factors(study_file, case)
    return settings, study_file, base, case, factors


def run_study(cfg: DictConfig, overrides: list[str], group_choices: dict) -> Path:
    """Run the design study of ``cfg.study`` and write its store and report; returns the
    store directory."""
    settings, study_file, base, case, factors = prepare_study(cfg, overrides)
    run = run_design_study(
        case, settings, study_file, factors,
        base_overrides=base, group_choices=group_choices,
        resume=bool(cfg.resume), force=bool(cfg.force),
        config_yaml=OmegaConf.to_yaml(cfg),
    )
    write_design_report(run)
    return run.root
