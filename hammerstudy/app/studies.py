"""Studies inside one Hydra job: every ``study=`` option that runs a study file
(``grid``, ``sobol``, ``morris``, ``optimize``, ``calibrate``, ``uncertainty``, ``compare``).

A row is not a Hydra job (Hydra costs 0.1-0.5 s a job, more than a run): this module
turns the composed configuration into a :class:`~hammerstudy.kinds.base.StudyRequest`
once (the validated ``study.*`` settings, the command line's overrides, and a
:class:`HydraConfiguration` that composes the cases the study asks for, the study
file's ``overrides`` first, then the command line's) and hands it to its kind
(:mod:`hammerstudy.kinds`), which checks, runs and reports it. Study files:
``docs/studies.md``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import yaml
from omegaconf import DictConfig, OmegaConf

from .. import kinds
from ..kinds.base import StudyRequest
from ..models.hand_arm import hand_arm_kind
from ..sim.case import Case
from ..sim.run import SimulationResult
from .build import (
    CHOICE_GROUPS,
    GRIP_KINDS,
    build_case,
    build_study_settings,
    check_group_choices,
    compose_checked,
    grip_message,
    reference_overrides,
    simulate,
)
from .compose import available_options, config_dirs, package_conf

__all__ = ["HydraConfiguration", "study_request", "prepare_study", "run_study"]


class HydraConfiguration:
    """The package's configuration (with ``--config-dir``'s), as a study asks for it
    (:class:`hammerstudy.study.configuration.Configuration`): cases composed from
    overrides, the options of a group, the option the overrides choose."""

    groups = CHOICE_GROUPS

    @property
    def extra_dirs(self) -> list[Path]:
        return config_dirs()

    def case(self, overrides: Sequence[str], *, labels: Mapping[str, str] | None = None
             ) -> Case:
        check_group_choices(overrides)
        return build_case(compose_checked(overrides),
                          reference_cfg=compose_checked(reference_overrides(overrides)),
                          labels=labels)

    def options(self, group: str) -> list[str]:
        return available_options(group)

    def chosen_option(self, group: str, overrides: Sequence[str]) -> str:
        """The option of ``group`` that ``overrides`` (the last ``group=...``) or else the
        package's ``config.yaml`` chooses."""
        chosen = [o.partition("=")[2].strip() for o in overrides
                  if o.partition("=")[0].lstrip("+") == group]
        if chosen:
            return chosen[-1]
        defaults = yaml.safe_load(package_conf().joinpath("config.yaml").read_text())
        for entry in defaults["defaults"]:
            if isinstance(entry, dict) and group in entry:
                return str(entry[group])
        return ""  # pragma: no cover - every option group has a default

    def no_grip(self, case: Case) -> str | None:
        kind = hand_arm_kind(case.hand_arm)
        return None if kind in GRIP_KINDS else grip_message(kind)

    def simulate(self, overrides: Sequence[str]) -> SimulationResult:
        return simulate(list(overrides))


def study_request(cfg: DictConfig, overrides: Sequence[str],
                  group_choices: Mapping[str, str] | None = None) -> StudyRequest:
    """The study of the composed ``cfg`` (with the command line's ``overrides``), as its
    kind takes it."""
    settings = build_study_settings(cfg)
    return StudyRequest(settings=settings, overrides=tuple(overrides),
                        configuration=HydraConfiguration(),
                        group_choices=dict(group_choices or {}), resume=bool(cfg.resume),
                        force=bool(cfg.force), config_yaml=OmegaConf.to_yaml(cfg))


def prepare_study(cfg: DictConfig, overrides: Sequence[str]):
    """Check everything the study of ``cfg`` needs before a row runs (one ValueError
    line for the first problem); its plan."""
    request = study_request(cfg, overrides)
    return kinds.check_study(request)


def run_study(cfg: DictConfig, overrides: list[str], group_choices: dict) -> Path:
    """Run the study of ``cfg.study`` and write its store and report; returns the store
    directory."""
    request = study_request(cfg, overrides, group_choices)
    return kinds.run_study(request)
