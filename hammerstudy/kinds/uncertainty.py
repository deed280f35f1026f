"""``study=uncertainty``: propagate the distributions of a study file's factors
(manufacturing tolerances, working conditions, group options drawn with their
probabilities) through the model: a scrambled Sobol' sample of ``study.n`` rows; the
report gives the metrics' distributions, the probability of exceeding the EU exposure
values and of each regime, and what decides an exceedance (``docs/studies.md``)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from ..report.uncertainty import write_uncertainty_report
from ..study.design import check_power_of_two
from ..study.session import check_writable
from ..study.settings import StudySettings
from ..study.study_file import StudyFile
from ..study.uncertainty import (
    UncertaintyPlan,
    UncertaintyRun,
    Variant,
    run_uncertainty_study,
    uncertainty_plan,
)
from .base import StudyInputs, StudyKind, StudyRequest, open_study

__all__ = ["Uncertainty", "UncertaintyStudy"]


@dataclass(frozen=True)
class UncertaintyStudy:
    """An uncertainty study, checked before any row runs: its inputs, its factors and
    the composed case of every combination of group options."""

    inputs: StudyInputs
    plan: UncertaintyPlan


class Uncertainty(StudyKind):
    name = "uncertainty"
    summary = "tolerances and working conditions to P(A(8) > the EU values)"
    keys = ("n", "seed", "num_resamples", "conf_level")
    factor_form = "distribution"

    def planned(self, settings: StudySettings, study_file: StudyFile
                ) -> tuple[int | None, int | None]:
        return settings.n, None

    def plan(self, request: StudyRequest) -> UncertaintyStudy:
        settings = request.settings
        inputs = open_study(request, self)
        check_power_of_two(settings.n, field="study.n")
        plan = uncertainty_plan(inputs.study_file, inputs.base, inputs.case,
                                request.configuration)
        check_writable(settings.store_dir, "study.store_dir")
        return UncertaintyStudy(inputs, plan)

    def run(self, plan: UncertaintyStudy) -> UncertaintyRun:
        inputs, request = plan.inputs, plan.inputs.request
        group_choices = dict(request.group_choices)
        variants = {key: Variant(v.case, v.overrides, {**group_choices, **v.group_choices})
                    for key, v in plan.plan.variants.items()}
        return run_uncertainty_study(inputs.case, variants, inputs.settings,
                                     inputs.study_file, plan.plan.factors,
                                     base_overrides=inputs.base, group_choices=group_choices,
                                     resume=request.resume, force=request.force,
                                     config_yaml=request.config_yaml)

    def report(self, run: UncertaintyRun) -> Path:
        return write_uncertainty_report(run)
