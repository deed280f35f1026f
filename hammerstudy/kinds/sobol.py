"""``study=sobol``: Sobol' indices of the metrics over the factors of a study file, with
confidence intervals and their convergence over N, by the estimator ``study.estimator``
(:mod:`hammerstudy.study.sobol_estimators`: Saltelli's cross-sampled scrambled Sobol'
design of ``study.n`` base samples and Jansen's estimators, or ``pce``: a sparse
polynomial chaos expansion of ``study.n`` Sobol' points) (``docs/studies.md``)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from ..report.design import write_sobol_design_report
from ..study.design import Factor, check_power_of_two
from ..study.execute import Design, DesignRun
from ..study.settings import StudySettings
from ..study.sobol_estimators import ESTIMATORS, SobolEstimator
from .base import FactorRules
from .design import DesignKind

__all__ = ["Sobol"]


class Sobol(DesignKind):
    name = "sobol"
    summary = ("Sobol' indices: N (D + 2) Saltelli rows (study.estimator=pce: N points and "
               "a polynomial chaos expansion), N = study.n")
    keys = ("n", "second_order", "estimator", "seed", "num_resamples", "conf_level",
            "impute")

    def rules(self, settings: StudySettings) -> FactorRules:
        return FactorRules(continuous="a Sobol design samples", set_in_every_row=True)

    def check(self, settings: StudySettings) -> None:
        check_power_of_two(settings.n, field="study.n")
        self.estimator(settings).check(
            second_order=settings.second_order,
            impute=None if settings.impute == "none" else settings.impute)

    @staticmethod
    def estimator(settings: StudySettings) -> SobolEstimator:
        """The estimator ``study.estimator`` names; a one-line ValueError otherwise."""
        if settings.estimator not in ESTIMATORS:
            raise ValueError(f"study.estimator = {settings.estimator!r} is not allowed: must "
                             f"be one of {', '.join(map(repr, ESTIMATORS))}")
        return ESTIMATORS[settings.estimator]

    def size(self, settings: StudySettings, n_factors: int) -> tuple[int, str]:
        return (self.estimator(settings).rows(settings.n, n_factors,
                                              second_order=settings.second_order),
                f"study.n = {settings.n} with {n_factors} factors")

    def block(self, settings: StudySettings, n_factors: int) -> int | None:
        return self.estimator(settings).block(n_factors, second_order=settings.second_order)

    def sample(self, settings: StudySettings, factors: Sequence[Factor]) -> Design:
        return self.estimator(settings).sample(factors, settings.n, settings.seed,
                                               second_order=settings.second_order)

    def report(self, run: DesignRun) -> Path:
        return write_sobol_design_report(run, self.estimator(run.settings))
