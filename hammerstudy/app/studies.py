"""Studies inside one Hydra job: ``study=grid|sobol|morris`` (designs),
``study=optimize`` (an Optuna search) and ``study=calibrate`` (a fit to targets).

A row is not a Hydra job (Hydra costs 0.1-0.5 s a job, more than a run): this module
composes the configuration once — the study file's ``overrides`` first, then the
command line's — into a :class:`~hammerstudy.sim.case.Case` (a calibration: one per
target case), and hands it with the study settings to the study layer
(:func:`hammerstudy.study.execute.run_design_study`,
:func:`hammerstudy.study.search.run_search`, :func:`hammerstudy.study.calibrate.
calibrate`), which applies every row to that case on the workers; the report layer
writes the report. Study files: ``docs/studies.md``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from ..report.design import write_design_report
from ..sim.case import Case
from ..study.execute import check_size, run_design_study, study_id_of
from ..study.search import open_storage
from ..study.search_spec import parse_objectives
from ..study.session import cannot_write
from ..study.settings import (
    DESIGN_KINDS,
    STUDY_FILE_KINDS,
    UNCERTAINTY_KIND,
    StudySettings,
)
from ..study.study_file import (
    StudyFile,
    check_fields_read,
    check_integer_factors,
    design_factors,
    load_study_file,
)
from .build import (
    GRIP_KINDS,
    build_case,
    build_study_settings,
    check_group_choices,
    compose_checked,
    grip_message,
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
    if settings.kind not in STUDY_FILE_KINDS:
        raise ValueError(f"study.kind = {settings.kind!r} is not a design study")
    if settings.kind in ("sobol", UNCERTAINTY_KIND):
        from ..study.design import check_power_of_two

        check_power_of_two(settings.n, field="study.n")
    study_file = load_study_file(settings.design, config_dirs())
    check_fields_read(study_file, settings.kind)
    for i, item in enumerate(study_file.overrides):
        if item.lstrip("+~").startswith(EXECUTION_PREFIXES):
            raise ValueError(f"study file {study_file.path}: overrides[{i}] = {item!r} would "
                             "be ignored: a study file's overrides set the model of every "
                             "row (tool.*, hav.*, glove.*, workpiece.*, sim.*, exposure.*); "
                             "give how the study runs on the command line")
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
    if settings.kind == UNCERTAINTY_KIND:
        from .uncertainty import uncertainty_plan

        plan = uncertainty_plan(settings, study_file, base, case)
        _check_writable(Path(settings.store_dir), "study.store_dir")
        return settings, study_file, base, case, plan
    factors = design_factors(study_file, case)
    _check_factors_take_effect(settings, study_file, factors, case, base)
    if settings.kind in DESIGN_KINDS:
        check_size(settings, len(factors))
    elif settings.kind == "optimize":
        if not study_file.objectives:
            parse_objectives(None, f"study file {study_file.path}", required=True)
        if settings.optuna_storage:
            open_storage(settings.optuna_storage)
    else:
        from ..study.calibrate import check_fit

        check_fit(study_file, target_cases(study_file, base)[0], factors)
    _check_writable(Path(settings.store_dir), "study.store_dir")
    return settings, study_file, base, case, factors


def _check_factors_take_effect(settings: StudySettings, study_file: StudyFile, factors: list,
                               case: Case, base: Sequence[str]) -> None:
    """Refuse what the factors would silently override or round: a value the study file's
    ``overrides`` (or the command line) fixes for a factor with absolute bounds of a
    design (every row sets it), an integer parameter's values between integers, and
    ``hav.grip_n`` on a hand without a grip."""
    from ..models.hand_arm import hand_arm_kind

    where = f"study file {study_file.path}"
    check_integer_factors(study_file, factors, case, settings.kind, settings.levels)
    kind = hand_arm_kind(case.hand_arm)
    if kind not in GRIP_KINDS and any(f.name == "hav.grip_n" for f in factors):
        raise ValueError(f"{where}: factors.hav.grip_n: {grip_message(kind)}")
    if settings.kind not in DESIGN_KINDS:
        return  # a search's first trial and a fit's start are the configured values
    for factor in factors:
        body = study_file.factors.get(factor.name)
        if isinstance(body, dict) and "relative" in body:
            continue  # an override sets the value the range is relative to
        span = f"[{factor.low:g}, {factor.high:g}]"
        for item in base:
            if item.partition("=")[0].strip().lstrip("+") != factor.name:
                continue
            if item in study_file.overrides:
                raise ValueError(f"{where}: overrides sets {item}, but factors.{factor.name} "
                                 f"varies it over {span} in every row: the override would "
                                 "be ignored; drop one of them")
            raise ValueError(f"{item} has no effect: {where} varies {factor.name} over "
                             f"{span} in every row; drop it (a relative range, "
                             f"{{relative: [low, high]}}, would scale the value you give)")


def _check_writable(directory: Path, key: str) -> None:
    """One line naming ``key`` when ``directory`` cannot be created or written."""
    reason = cannot_write(directory)
    if reason:
        raise ValueError(f"{key} = {str(directory)!r}: cannot write there ({reason})")


def run_study(cfg: DictConfig, overrides: list[str], group_choices: dict) -> Path:
    """Run the design study of ``cfg.study`` and write its store and report; returns the
    store directory."""
    settings, study_file, base, case, factors = prepare_study(cfg, overrides)
    if settings.kind == UNCERTAINTY_KIND:
        from .uncertainty import run_uncertainty

        return run_uncertainty(cfg, settings, study_file, base, case, factors, group_choices)
    if settings.kind == "optimize":
        return _optimize(cfg, settings, study_file, base, case, factors, group_choices)
    if settings.kind == "calibrate":
        return _calibrate(cfg, settings, study_file, base, case, factors, group_choices)
    run = run_design_study(
        case, settings, study_file, factors,
        base_overrides=base, group_choices=group_choices,
        resume=bool(cfg.resume), force=bool(cfg.force),
        config_yaml=OmegaConf.to_yaml(cfg),
    )
    write_design_report(run)
    return run.root


def _optimize(cfg, settings, study_file, base, case, factors, group_choices) -> Path:
    from ..report.search import VERIFY_OVERRIDES, write_search_report
    from ..study.search import designs_of, pareto_front, run_search
    from .build import simulate

    study_id = study_id_of(settings, study_file, case, base)
    run = run_search(case, settings, study_file, factors, study_id=study_id,
                     base_overrides=base, group_choices=group_choices,
                     resume=bool(cfg.resume), force=bool(cfg.force),
                     config_yaml=OmegaConf.to_yaml(cfg))
    front = pareto_front(run.frame, study_file)
    objectives = [o.metric for o in study_file.objectives]
    verification: dict[int, dict[str, float] | None] = {}
    designs = [] if front.empty else list(zip(front["sample_index"], designs_of(front),
                                              strict=True))
    for index, overrides in designs:
        try:  # from the stored overrides, as a user would, at the converged tolerance
            result = simulate([*overrides, *VERIFY_OVERRIDES])
        except (RuntimeError, ValueError):  # a re-run that fails is a finding, not a stop
            verification[int(index)] = None
            continue
        verification[int(index)] = {
            **{m: result.metrics[m] for m in objectives},
            **{f"{m}_ci95": result.metrics.get(f"{m}_ci95", 0.0) for m in objectives},
            "orbit": result.orbit}
    write_search_report(run, front, verification)
    return run.root


_TARGET_CASES: dict[tuple, tuple] = {}


def target_cases(study_file: StudyFile, base: Sequence[str]):
    """The calibration targets of ``study_file`` and a composed :class:`Case` per target
    case (the base overrides, then the case's own), checked before any run; composed
    once per process (the check and the run ask for the same)."""
    from ..study.calibrate import read_targets

    where, text = study_file.target_text()
    key = (study_file.text, text, tuple(base), tuple(config_dirs()))
    if key in _TARGET_CASES:
        return _TARGET_CASES[key]
    targets = read_targets(text, where)
    cases = {}
    for target in targets:
        if target.case in cases:
            continue
        overrides = [*base, *target.overrides]
        try:
            check_group_choices(overrides)
            composed = build_case(compose_checked(overrides),
                                  reference_cfg=compose_checked(reference_overrides(overrides)),
                                  labels={"overrides": " ".join(target.overrides)})
        except ValueError as error:
            raise ValueError(f"{where}: case {target.case!r}: {error}") from None
        cases[target.case] = composed
    _TARGET_CASES[key] = (targets, cases)
    return targets, cases


def _calibrate(cfg, settings, study_file, base, case, factors, group_choices) -> Path:
    import logging

    from ..report.calibrate import write_calibration_report
    from ..study.calibrate import calibrate

    targets, cases = target_cases(study_file, base)
    study_id = study_id_of(settings, study_file, case, base,
                           extra=study_file.target_text()[1])
    log = logging.getLogger("hammerstudy")
    result = calibrate(cases, targets, factors, settings, study_file, study_id=study_id,
                       base_overrides=base, group_choices=group_choices,
                       config_yaml=OmegaConf.to_yaml(cfg),
                       progress=(lambda line: log.info("calibration: %s", line))
                       if settings.progress else None,
                       reuse=bool(cfg.resume) and not bool(cfg.force))
    write_calibration_report(result)
    return result.root
