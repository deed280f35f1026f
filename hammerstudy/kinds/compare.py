"""``study=compare``: is option A better than option B? A study file names two or more
variants (each a list of overrides or group options) and the factors of an
uncertainty study; every sample of the factors runs under every variant (common random
numbers), and the report gives the paired differences beside the ones two separate
studies would give, P(A(8) > the EU values) and the regimes per variant, and the
breakdown by option with the effects that reverse (``docs/studies.md``)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from ..report.compare import write_comparison_report
from ..study.compare import (
    ComparisonPlan,
    ComparisonRun,
    comparison_plan,
    parse_variants,
    run_comparison_study,
)
from ..study.design import check_power_of_two
from ..study.session import check_writable
from ..study.settings import StudySettings
from ..study.study_file import StudyFile
from .base import DESIGN_FIELDS, StudyInputs, StudyKind, StudyRequest, open_study

__all__ = ["Compare", "ComparisonStudy"]


@dataclass(frozen=True)
class ComparisonStudy:
    """A comparison study, checked before any row runs: its inputs and its plan (the
    factors, the variants and every variant's composed cases)."""

    inputs: StudyInputs
    plan: ComparisonPlan


class Compare(StudyKind):
    name = "compare"
    summary = "two or more variants on the same samples: paired differences, exceedances"
    keys = ("n", "seed", "num_resamples", "conf_level")
    fields = (*DESIGN_FIELDS, "variants")
    parsers = {"variants": parse_variants}
    factor_form = "distribution"

    def planned(self, settings: StudySettings, study_file: StudyFile
                ) -> tuple[int | None, int | None]:
        variants = study_file.own.get("variants") or ()
        return (settings.n * len(variants), len(variants)) if variants else (None, None)

    def plan(self, request: StudyRequest) -> ComparisonStudy:
        settings = request.settings
        inputs = open_study(request, self)
        variants = inputs.study_file.own.get("variants")
        if variants is None:
            raise ValueError(f"{inputs.where}: variants is missing: a comparison names two "
                             "or more variants, e.g. {bare hand: [glove=none], air-bladder "
                             "glove: [glove=dong_air_bladder]}")
        check_power_of_two(settings.n, field="study.n")
        plan = comparison_plan(inputs.study_file, variants, inputs.base,
                               request.configuration)
        check_writable(settings.store_dir, "study.store_dir")
        return ComparisonStudy(inputs, plan)

    def run(self, plan: ComparisonStudy) -> ComparisonRun:
        inputs, request = plan.inputs, plan.inputs.request
        return run_comparison_study(inputs.case, plan.plan, inputs.settings,
                                    inputs.study_file, base_overrides=inputs.base,
                                    group_choices=dict(request.group_choices),
                                    resume=request.resume, force=request.force,
                                    config_yaml=request.config_yaml)

    def report(self, run: ComparisonRun) -> Path:
        return write_comparison_report(run)
