"""``study=morris``: Morris elementary-effects screening of the factors of a study file:
``study.trajectories`` trajectories on a grid of ``study.levels`` levels
(``docs/studies.md``)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from ..report.design import write_morris_design_report
from ..study.design import Factor, morris_design
from ..study.execute import Design, DesignRun
from ..study.settings import StudySettings
from .base import FactorRules
from .design import DesignKind

__all__ = ["Morris"]


class Morris(DesignKind):
    name = "morris"
    summary = "Morris screening: study.trajectories x (D + 1) rows"
    keys = ("levels", "trajectories", "seed", "num_resamples", "conf_level", "impute")

    def rules(self, settings: StudySettings) -> FactorRules:
        return FactorRules(levels=settings.levels, even_levels=True, set_in_every_row=True)

    def size(self, settings: StudySettings, n_factors: int) -> tuple[int, str]:
        return (settings.trajectories * (n_factors + 1),
                f"study.trajectories = {settings.trajectories} with {n_factors} factors")

    def block(self, settings: StudySettings, n_factors: int) -> int:
        return n_factors + 1  # a trajectory

    def sample(self, settings: StudySettings, factors: Sequence[Factor]) -> Design:
        return morris_design(factors, settings.trajectories, settings.levels,
                             seed=settings.seed)

    def report(self, run: DesignRun) -> Path:
        return write_morris_design_report(run)
