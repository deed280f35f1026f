"""What the three design kinds share (:mod:`.grid`, :mod:`.sobol`, :mod:`.morris`): a
fixed design of rows, sampled before any row runs, each row applied to the base case.

A :class:`DesignKind` declares, beside its keys and its report, how it sets its
factors' values (:meth:`~DesignKind.rules`), how many rows it has
(:meth:`~DesignKind.size`) and how it samples them (:meth:`~DesignKind.sample`); the
plan and the run are the same for all three (the run through
:func:`hammerstudy.study.execute.run_design_study`).
"""

from __future__ import annotations

from abc import abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass

from ..study.design import Factor, check_design_size
from ..study.execute import Design, DesignRun, run_design_study
from ..study.session import check_writable
from ..study.settings import StudySettings
from ..study.study_file import StudyFile
from .base import FactorRules, StudyInputs, StudyKind, StudyRequest, open_study

__all__ = ["DesignKind", "DesignPlan"]


@dataclass(frozen=True)
class DesignPlan:
    """A design study, checked before any row runs: its inputs (with its factors) and
    the number of its rows."""

    inputs: StudyInputs
    rows: int

    @property
    def settings(self) -> StudySettings:
        return self.inputs.settings

    @property
    def factors(self) -> list[Factor]:
        return self.inputs.factors


class DesignKind(StudyKind):
    """A study of a fixed design (module docstring)."""

    @abstractmethod
    def rules(self, settings: StudySettings) -> FactorRules:
        """How the design sets its factors' values (what :func:`~.base.open_study`
        refuses as rounded or ignored)."""

    @abstractmethod
    def size(self, settings: StudySettings, n_factors: int) -> tuple[int, str]:
        """The number of rows over ``n_factors`` factors, and the settings that make it
        (``"study.n = 64 with 9 factors"``, for the message when it is too many)."""

    @abstractmethod
    def sample(self, settings: StudySettings, factors: Sequence[Factor]) -> Design:
        """The design: ``(problem, samples, rows)``."""

    def check(self, settings: StudySettings) -> None:  # noqa: B027 - most kinds have none
        """What the design asks of the settings beyond their declared ranges."""

    def block(self, settings: StudySettings, n_factors: int) -> int | None:
        """Rows of one block of the design (its rows come in whole blocks), if any."""
        return None

    def planned(self, settings: StudySettings, study_file: StudyFile
                ) -> tuple[int | None, int | None]:
        n_factors = len(study_file.factors)
        return self.size(settings, n_factors)[0], self.block(settings, n_factors)

    def plan(self, request: StudyRequest) -> DesignPlan:
        settings = request.settings
        inputs = open_study(request, self, self.rules(settings))
        self.check(settings)
        rows, what = self.size(settings, len(inputs.factors))
        check_design_size(rows, what)
        check_writable(settings.store_dir, "study.store_dir")
        return DesignPlan(inputs, rows)

    def run(self, plan: DesignPlan) -> DesignRun:
        inputs, request = plan.inputs, plan.inputs.request
        return run_design_study(inputs.case, inputs.settings, inputs.study_file,
                                plan.factors, self.sample(inputs.settings, plan.factors),
                                base_overrides=inputs.base,
                                group_choices=dict(request.group_choices),
                                resume=request.resume, force=request.force,
                                config_yaml=request.config_yaml)
