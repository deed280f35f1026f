"""``study=grid``: a full-factorial grid over the factors of a study file,
``study.levels`` levels per factor (``docs/studies.md``)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from ..report.design import write_grid_design_report
from ..study.design import Factor, grid_design
from ..study.execute import Design, DesignRun
from ..study.settings import StudySettings
from .base import FactorRules
from .design import DesignKind

__all__ = ["Grid"]


class Grid(DesignKind):
    name = "grid"
    summary = "a full-factorial grid: study.levels levels per factor"
    keys = ("levels",)

    def rules(self, settings: StudySettings) -> FactorRules:
        return FactorRules(levels=settings.levels, set_in_every_row=True)

    def size(self, settings: StudySettings, n_factors: int) -> tuple[int, str]:
        levels = settings.levels
        return levels**n_factors, (f"study.levels = {levels} with {n_factors} factors "
                                   f"({levels}^{n_factors})")

    def sample(self, settings: StudySettings, factors: Sequence[Factor]) -> Design:
        return None, None, grid_design(factors, settings.levels)

    def report(self, run: DesignRun) -> Path:
        return write_grid_design_report(run)
