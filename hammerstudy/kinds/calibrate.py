"""``study=calibrate``: fit the factors of a study file to the target values of its
targets CSV by weighted least squares (a global Optuna search, then a polish), fitted
on its ``fit_groups`` and validated on the others (``docs/studies.md``)."""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from ..report.calibrate import write_calibration_report
from ..sim.case import Case
from ..study.calibrate import Calibration, Target, calibrate, check_fit, target_cases
from ..study.execute import study_id_of
from ..study.session import check_writable
from ..study.settings import StudySettings
from ..study.study_file import StudyFile
from .base import FactorRules, StudyInputs, StudyKind, StudyRequest, open_study

__all__ = ["Calibrate", "CalibrationPlan"]

log = logging.getLogger("hammerstudy")


@dataclass(frozen=True)
class CalibrationPlan:
    """A calibration, checked before any case runs: its inputs, its targets and the
    composed case of each target case name."""

    inputs: StudyInputs
    targets: Sequence[Target]
    cases: Mapping[str, Case]


class Calibrate(StudyKind):
    name = "calibrate"
    summary = "a weighted least-squares fit of the factors to a targets CSV"
    keys = ("trials",)
    fields = ("description", "overrides", "factors", "search", "targets", "fit_groups",
              "change_weight")

    def planned(self, settings: StudySettings, study_file: StudyFile
                ) -> tuple[int | None, int | None]:
        return settings.trials or study_file.search.trials, None

    def plan(self, request: StudyRequest) -> CalibrationPlan:
        inputs = open_study(request, self, FactorRules(continuous="a calibration fits"))
        targets, cases = target_cases(inputs.study_file, inputs.base, request.configuration)
        check_fit(inputs.study_file, targets, inputs.factors)
        check_writable(inputs.settings.store_dir, "study.store_dir")
        return CalibrationPlan(inputs, targets, cases)

    def run(self, plan: CalibrationPlan) -> Calibration:
        inputs, request = plan.inputs, plan.inputs.request
        settings, study_file = inputs.settings, inputs.study_file
        study_id = study_id_of(settings, study_file, inputs.case, inputs.base,
                               extra=study_file.target_text()[1])
        return calibrate(plan.cases, plan.targets, inputs.factors, settings, study_file,
                         study_id=study_id, base_overrides=inputs.base,
                         group_choices=dict(request.group_choices),
                         config_yaml=request.config_yaml,
                         progress=(lambda line: log.info("calibration: %s", line))
                         if settings.progress else None,
                         reuse=request.resume and not request.force)

    def report(self, run: Calibration) -> Path:
        return write_calibration_report(run)
