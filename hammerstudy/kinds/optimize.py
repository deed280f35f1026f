"""``study=optimize``: a multi-objective design search with Optuna over the factors of
a study file, its objectives, constraints and sampler (``search``), the nominal design
first; the Pareto front is re-run at the converged tolerance and reported
(``docs/studies.md``)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from ..report.search import VERIFY_OVERRIDES, write_search_report
from ..study.execute import study_id_of
from ..study.search import SearchRun, designs_of, open_storage, pareto_front, run_search
from ..study.search_spec import parse_objectives
from ..study.session import check_writable
from ..study.settings import StudySettings
from ..study.study_file import StudyFile
from .base import DESIGN_FIELDS, FactorRules, StudyInputs, StudyKind, StudyRequest, open_study

__all__ = ["Optimize", "SearchPlan", "Search"]


@dataclass(frozen=True)
class SearchPlan:
    """A search, checked before any trial runs."""

    inputs: StudyInputs


@dataclass
class Search:
    """A search that has run: its trials, its Pareto front, and each front design
    re-run at the converged tolerance (None: the re-run failed)."""

    run: SearchRun
    front: pd.DataFrame
    verification: dict[int, dict | None] = field(default_factory=dict)

    @property
    def root(self) -> Path:
        return self.run.root


class Optimize(StudyKind):
    name = "optimize"
    summary = "a multi-objective Optuna search: the Pareto front of the objectives"
    keys = ("trials", "optuna_storage")
    # ``outputs`` are allowed: the shipped design_optimization.yaml names them
    fields = (*DESIGN_FIELDS, "objectives", "constraints", "search")

    def planned(self, settings: StudySettings, study_file: StudyFile
                ) -> tuple[int | None, int | None]:
        return settings.trials or study_file.search.trials, None

    def plan(self, request: StudyRequest) -> SearchPlan:
        settings = request.settings
        inputs = open_study(request, self, FactorRules())
        if not inputs.study_file.objectives:
            parse_objectives(None, inputs.where, required=True)
        if settings.optuna_storage:
            open_storage(settings.optuna_storage)
        check_writable(settings.store_dir, "study.store_dir")
        return SearchPlan(inputs)

    def run(self, plan: SearchPlan) -> Search:
        inputs, request = plan.inputs, plan.inputs.request
        study_file = inputs.study_file
        study_id = study_id_of(inputs.settings, study_file, inputs.case, inputs.base)
        run = run_search(inputs.case, inputs.settings, study_file, inputs.factors,
                         study_id=study_id, base_overrides=inputs.base,
                         group_choices=dict(request.group_choices), resume=request.resume,
                         force=request.force, config_yaml=request.config_yaml)
        front = pareto_front(run.frame, study_file)
        objectives = [o.metric for o in study_file.objectives]
        verification: dict[int, dict | None] = {}
        designs = [] if front.empty else list(zip(front["sample_index"], designs_of(front),
                                                  strict=True))
        for index, overrides in designs:
            try:  # from the stored overrides, as a user would, at the converged tolerance
                result = request.configuration.simulate([*overrides, *VERIFY_OVERRIDES])
            except (RuntimeError, ValueError):  # a re-run that fails is a finding, not a stop
                verification[int(index)] = None
                continue
            verification[int(index)] = {
                **{m: result.metrics[m] for m in objectives},
                **{f"{m}_ci95": result.metrics.get(f"{m}_ci95", 0.0) for m in objectives},
                "orbit": result.orbit}
        return Search(run, front, verification)

    def report(self, run: Search) -> Path:
        return write_search_report(run.run, run.front, run.verification)
