"""How a Sobol' study estimates its indices: ``study.estimator``, one
:class:`SobolEstimator` each (the study kind :mod:`hammerstudy.kinds.sobol` runs the
one chosen).

An estimator says which rows it needs (:meth:`~SobolEstimator.sample`), how it turns
their metrics into first-order and total indices with confidence intervals
(:meth:`~SobolEstimator.analyze`, :class:`~hammerstudy.study.sensitivity.
SobolIndices` per metric, as the Sobol report reads them) and how the indices move
with the number of base samples (:meth:`~SobolEstimator.convergence`). Adding one is
its module and its line in :data:`ESTIMATORS`. The study id holds the estimator when
it is not the default (:func:`~hammerstudy.study.execute.study_id_of`): a surrogate's
rows are another design than Saltelli's of the same ``study.n``.

* ``jansen`` (:class:`Jansen`, the default): Saltelli's design of ``N (D + 2)`` rows;
* ``pce`` (:class:`Pce`): a scrambled Sobol' sample of ``N`` rows and a sparse
  polynomial chaos expansion per metric (:mod:`hammerstudy.study.chaos_sobol`).
"""

from __future__ import annotations

import logging
import time
from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

import numpy as np
import pandas as pd

from .chaos import CV_FOLDS
from .design import Factor, sobol_block_size, sobol_design, sobol_points_design
from .sensitivity import SobolIndices, analyze_sobol, convergence

__all__ = ["SobolEstimator", "Jansen", "Pce", "ESTIMATORS", "DEFAULT_ESTIMATOR",
           "MAX_PCE_RESAMPLES"]


class SobolEstimator(ABC):
    """One way to estimate Sobol' indices (module docstring)."""

    #: The ``study.estimator`` value.
    name: ClassVar[str]
    #: One line for the report and the docs.
    summary: ClassVar[str]

    def check(self, *, second_order: bool, impute: str | None) -> None:  # noqa: B027
        """A one-line ValueError naming the ``study.*`` key this estimator cannot take
        (checked before any row runs)."""

    @abstractmethod
    def rows(self, n: int, n_factors: int, *, second_order: bool) -> int:
        """The rows of a design of ``n`` base samples over ``n_factors`` factors."""

    @abstractmethod
    def block(self, n_factors: int, *, second_order: bool) -> int | None:
        """The rows of one block of the design (its rows come in whole blocks), if any."""

    @abstractmethod
    def sample(self, factors: Sequence[Factor], n: int, seed: int, *, second_order: bool
               ) -> tuple[dict[str, Any], np.ndarray, list[dict[str, float]]]:
        """``(problem, samples, rows)`` of ``n`` base samples (a power of two)."""

    @abstractmethod
    def analyze(self, problem: Mapping[str, Any], values: Mapping[str, np.ndarray], *,
                second_order: bool, num_resamples: int, conf_level: float, seed: int,
                impute: str | None, samples: np.ndarray | None = None,
                classes: Mapping[str, Sequence[Any]] | None = None,
                target_half_width: float = 0.1, n_jobs: int = 1
                ) -> dict[str, SobolIndices]:
        """The indices of each metric (values in row order); a one-line ValueError
        for what it cannot use (failed rows without ``impute``). ``samples``: the
        design's sampling-space rows (from :meth:`sample`); ``classes``: each row's
        labels by kind (``{"regime": [...], "orbit": [...]}``); ``target_half_width``
        the CI half-width a verdict asks for; ``n_jobs`` the worker processes an
        estimator may use (Jansen's reads none of the four: SALib rebuilds its design
        from the problem)."""

    @abstractmethod
    def convergence(self, problem: Mapping[str, Any], y: np.ndarray, ns: Sequence[int], *,
                    seed: int, second_order: bool, samples: np.ndarray | None = None
                    ) -> pd.DataFrame:
        """``S1``/``ST`` of one metric from the first ``n`` base samples, per ``n``."""


class Jansen(SobolEstimator):
    """Saltelli's (2002) cross-sampled scrambled Sobol' design of ``N (D + 2)`` rows
    and Jansen's (1999) estimators with bootstrap confidence intervals (SALib)."""

    name = "jansen"
    summary = "Saltelli's design and Jansen's estimators, bootstrap intervals"

    def rows(self, n, n_factors, *, second_order):
        return n * sobol_block_size(n_factors, second_order)

    def block(self, n_factors, *, second_order):
        return sobol_block_size(n_factors, second_order)

    def sample(self, factors, n, seed, *, second_order):
        return sobol_design(factors, n, seed, calc_second_order=second_order)

    def analyze(self, problem, values, *, second_order, num_resamples, conf_level, seed,
                impute, samples=None, classes=None, target_half_width=0.1, n_jobs=1):
        return analyze_sobol(problem, values, calc_second_order=second_order,
                             num_resamples=num_resamples, conf_level=conf_level, seed=seed,
                             impute=impute)

    def convergence(self, problem, y, ns, *, seed, second_order, samples=None):
        return convergence(problem, y, ns, seed=seed, calc_second_order=second_order)


log = logging.getLogger("hammerstudy")

#: The bootstrap of an expansion refits it (LARS included) once per resample, about a
#: second for 256 rows of 9 factors: at most this many resamples, whatever
#: ``study.num_resamples`` (1000 by default, sized for Jansen's cheap bootstrap) says.
MAX_PCE_RESAMPLES = 100


class Pce(SobolEstimator):
    """A scrambled Sobol' sample of ``N`` rows and a sparse polynomial chaos expansion
    per metric, its indices from the coefficients with bootstrap intervals of the whole
    fit and the checks that say whether to trust it
    (:func:`~hammerstudy.study.chaos_sobol.chaos_sobol`)."""

    name = "pce"
    summary = ("a sparse polynomial chaos expansion (OpenTURNS: LARS, corrected "
               "leave-one-out) of N Sobol' points, indices from its coefficients")

    def rows(self, n, n_factors, *, second_order):
        return n

    def block(self, n_factors, *, second_order):
        return None

    def check(self, *, second_order, impute):
        if second_order:
            raise ValueError("study.second_order = true is not available with "
                             "study.estimator=pce: it gives S1 and ST only; use "
                             "study.estimator=jansen for S2")
        if impute is not None:
            raise ValueError(f"study.impute = {impute!r} has no use with "
                             "study.estimator=pce: the expansion is fitted to the rows "
                             "that ran; set study.impute=none")

    def sample(self, factors, n, seed, *, second_order):
        self.check(second_order=second_order, impute=None)
        return sobol_points_design(factors, n, seed)

    def analyze(self, problem, values, *, second_order, num_resamples, conf_level, seed,
                impute, samples=None, classes=None, target_half_width=0.1, n_jobs=1):
        from .chaos_sobol import chaos_sobol

        self.check(second_order=second_order, impute=impute)
        resamples = min(int(num_resamples), MAX_PCE_RESAMPLES)
        out = {}
        for k, (m, y) in enumerate(values.items(), start=1):
            # minutes per metric on a loaded machine: say where it is
            log.info("polynomial chaos: metric %d of %d (%s): expansion, %d-fold "
                     "cross-validation, %d bootstrap refits", k, len(values), m, CV_FOLDS,
                     resamples)
            start = time.perf_counter()
            out[m] = chaos_sobol(m, problem, _rows_of(samples, y, m), y, classes=classes,
                                 target_half_width=target_half_width,
                                 num_resamples=resamples, conf_level=conf_level, seed=seed,
                                 n_jobs=n_jobs)
            log.info("polynomial chaos: %s done in %.0f s", m, time.perf_counter() - start)
        return out

    def convergence(self, problem, y, ns, *, seed, second_order, samples=None):
        """``S1``/``ST`` of the expansion fitted to the first ``n`` rows (the first
        ``n`` points of the same Sobol' sequence, themselves a balanced sample), without
        intervals (``*_conf`` NaN: the bootstrap refits are kept for the full design)."""
        from .chaos import fit_chaos
        from .chaos_sobol import marginals_of

        y = np.asarray(y, dtype=float)
        samples = _rows_of(samples, y, "y")
        records = []
        for n in ns:
            ok = np.isfinite(y[:n])
            first, total = fit_chaos(samples[:n][ok], y[:n][ok], marginals_of(problem)).sobol()
            for i, name in enumerate(problem["names"]):
                records.append({"n": int(n), "factor": name, "S1": first[i],
                                "S1_conf": np.nan, "ST": total[i], "ST_conf": np.nan})
        return pd.DataFrame(records)


def _rows_of(samples: np.ndarray | None, y: np.ndarray, metric: str) -> np.ndarray:
    """The design's sampling-space rows, one per value of ``metric``."""
    size = np.asarray(y).size
    rows = None if samples is None else np.asarray(samples, dtype=float)
    if rows is None or rows.ndim != 2 or rows.shape[0] != size:
        raise ValueError(f"{metric}: the expansion needs the design's sampling-space rows, "
                         f"one per value ({size})")
    return rows


#: The estimators ``study.estimator`` chooses from.
ESTIMATORS: dict[str, SobolEstimator] = {e.name: e for e in (Jansen(), Pce())}
DEFAULT_ESTIMATOR = "jansen"
