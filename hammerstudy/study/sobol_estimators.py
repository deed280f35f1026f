"""How a Sobol' study estimates its indices: ``study.estimator``, one
:class:`SobolEstimator` each (the study kind :mod:`hammerstudy.kinds.sobol` runs the
one chosen).

An estimator says which rows it needs (:meth:`~SobolEstimator.sample`), how it turns
their metrics into first-order and total indices with confidence intervals
(:meth:`~SobolEstimator.analyze`, :class:`~hammerstudy.study.sensitivity.
SobolIndices` per metric, as the Sobol report reads them) and how the indices move
with the number of base samples (:meth:`~SobolEstimator.convergence`). Adding one (a
polynomial-chaos surrogate, say) is its module and its line in :data:`ESTIMATORS`; its
rows are the same study's rows when it samples the same design (the study id holds
the design, not the estimator).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

import numpy as np
import pandas as pd

from .design import Factor, sobol_design
from .sensitivity import SobolIndices, analyze_sobol, convergence

__all__ = ["SobolEstimator", "Jansen", "ESTIMATORS", "DEFAULT_ESTIMATOR"]


class SobolEstimator(ABC):
    """One way to estimate Sobol' indices (module docstring)."""

    #: The ``study.estimator`` value.
    name: ClassVar[str]
    #: One line for the report and the docs.
    summary: ClassVar[str]

    @abstractmethod
    def sample(self, factors: Sequence[Factor], n: int, seed: int, *, second_order: bool
               ) -> tuple[dict[str, Any], np.ndarray, list[dict[str, float]]]:
        """``(problem, samples, rows)`` of ``n`` base samples (a power of two)."""

    @abstractmethod
    def analyze(self, problem: Mapping[str, Any], values: Mapping[str, np.ndarray], *,
                second_order: bool, num_resamples: int, conf_level: float, seed: int,
                impute: str | None) -> dict[str, SobolIndices]:
        """The indices of each metric (values in row order); a one-line ValueError
        for what it cannot use (failed rows without ``impute``)."""

    @abstractmethod
    def convergence(self, problem: Mapping[str, Any], y: np.ndarray, ns: Sequence[int], *,
                    seed: int, second_order: bool) -> pd.DataFrame:
        """``S1``/``ST`` of one metric from the first ``n`` base samples, per ``n``."""


class Jansen(SobolEstimator):
    """Saltelli's (2002) cross-sampled scrambled Sobol' design of ``N (D + 2)`` rows
    and Jansen's (1999) estimators with bootstrap confidence intervals (SALib)."""

    name = "jansen"
    summary = "Saltelli's design and Jansen's estimators, bootstrap intervals"

    def sample(self, factors, n, seed, *, second_order):
        return sobol_design(factors, n, seed, calc_second_order=second_order)

    def analyze(self, problem, values, *, second_order, num_resamples, conf_level, seed,
                impute):
        return analyze_sobol(problem, values, calc_second_order=second_order,
                             num_resamples=num_resamples, conf_level=conf_level, seed=seed,
                             impute=impute)

    def convergence(self, problem, y, ns, *, seed, second_order):
        return convergence(problem, y, ns, seed=seed, calc_second_order=second_order)


#: The estimators ``study.estimator`` chooses from.
ESTIMATORS: dict[str, SobolEstimator] = {e.name: e for e in (Jansen(),)}
DEFAULT_ESTIMATOR = "jansen"
