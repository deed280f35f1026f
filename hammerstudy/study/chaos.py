"""Sparse polynomial chaos expansions (OpenTURNS): the one expansion every surrogate of
the project uses — the Sobol' indices of ``study.estimator=pce``
(:mod:`hammerstudy.study.chaos_sobol`) and the uncertainty study's surrogate
(:mod:`hammerstudy.study.surrogate`).

A metric ``y`` over factors ``x`` with independent marginals is expanded in the
polynomials orthonormal under those marginals (Legendre for a uniform factor, Hermite
for a normal one), ``y ≈ Σ_α c_α Ψ_α(x)`` (Sudret 2008, Eq. 9). The candidate terms are
those of total degree ``p`` within a hyperbolic truncation, ``(Σ α_i^q)^(1/q) ≤ p``
with ``q`` = :data:`HYPERBOLIC_Q` (few high-order interactions; Blatman & Sudret 2011,
Eq. 33); least-angle regression (LARS) orders them, and the step of the LARS path with
the smallest **corrected leave-one-out error** is kept (Blatman & Sudret 2011, Eqs.
27-29: the PRESS residuals ``r_i / (1 - h_i)`` times the Chapelle small-sample factor
``n/(n-P) (1 + tr(C⁻¹)/n)``, relative to the output's variance). The degree ``p``
rises from 1 while that error falls (:func:`fit_chaos`), as in Blatman & Sudret's
degree-adaptive scheme.

The corrected leave-one-out error of the path step that was selected on it is a little
optimistic (the selection saw every row); :func:`out_of_fold` gives the honest
k-fold error of the whole fit, the selection repeated without the fold.

OpenTURNS does the basis, the LARS path, the corrected leave-one-out error and the
least squares (``FunctionalChaosAlgorithm``, ``LeastSquaresMetaModelSelectionFactory
(LARS(), CorrectedLeaveOneOut())``); this module chooses the degree, holds the result
as arrays and computes nothing by hand but the indices' sums of squared coefficients,
which :func:`ChaosExpansion.sobol` checks against OpenTURNS's
``FunctionalChaosSobolIndices`` in the tests.

Each fit runs with one thread (OpenTURNS's TBB and the BLAS), so a result does not
depend on the machine's cores.

References
----------
* Sudret, B. (2008). Global sensitivity analysis using polynomial chaos expansions.
  Reliab. Eng. Syst. Saf. 93, 964-979.
* Blatman, G., Sudret, B. (2011). Adaptive sparse polynomial chaos expansion based on
  least angle regression. J. Comput. Phys. 230, 2345-2367.
* Chapelle, O., Vapnik, V., Bengio, Y. (2002). Model selection for small sample
  regression. Machine Learning 48, 9-23.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

__all__ = [
    "Marginal",
    "ChaosExpansion",
    "fit_chaos",
    "out_of_fold",
    "cross_validated_r2",
    "fold_indices",
    "HYPERBOLIC_Q",
    "MAX_DEGREE",
    "MAX_CANDIDATE_TERMS",
    "DEGREE_PATIENCE",
    "CV_FOLDS",
    "MIN_ROWS",
]

#: The hyperbolic truncation's q-norm: 1 keeps every term of total degree <= p, smaller
#: values fewer high-order interactions (Blatman & Sudret 2011 use 0.5-1).
HYPERBOLIC_Q = 0.75
#: The highest total degree the degree search tries.
MAX_DEGREE = 20
#: ... and the most candidate terms it hands LARS (9 factors at q = 0.75: degree 6 has
#: 1129, degree 7 has 2074); a degree with more is not tried.
MAX_CANDIDATE_TERMS = 1500
#: The search stops after this many degrees in a row without a smaller corrected
#: leave-one-out error.
DEGREE_PATIENCE = 2
#: Folds of the cross-validation of the whole fit (:func:`out_of_fold`).
CV_FOLDS = 5
#: The fewest rows a fit takes (a 5-fold cross-validation of 10 rows trains on 8).
MIN_ROWS = 8


@dataclass(frozen=True)
class Marginal:
    """One factor's distribution, in the coordinates the expansion is fitted in:
    ``uniform`` on ``[a, b]`` or ``normal`` with mean ``a`` and standard deviation ``b``."""

    kind: Literal["uniform", "normal"]
    a: float
    b: float

    def __post_init__(self) -> None:
        if self.kind not in ("uniform", "normal"):
            raise ValueError(f"marginal kind must be 'uniform' or 'normal', got {self.kind!r}")
        if not (math.isfinite(self.a) and math.isfinite(self.b)):
            raise ValueError(f"marginal {self.kind}: parameters must be finite, got "
                             f"{self.a!r}, {self.b!r}")
        if self.kind == "uniform" and not self.a < self.b:
            raise ValueError(f"uniform marginal: low ({self.a!r}) must be < high ({self.b!r})")
        if self.kind == "normal" and not self.b > 0:
            raise ValueError(f"normal marginal: sd must be > 0, got {self.b!r}")

    def openturns(self):
        import openturns as ot

        if self.kind == "uniform":
            return ot.Uniform(self.a, self.b)
        return ot.Normal(self.a, self.b)


#: The least squares of each LARS step by QR (OpenTURNS's default, SVD, takes twice as
#: long for the same coefficients: measured on 256 rows of 9 factors).
_DECOMPOSITION_KEY = "LeastSquaresMetaModelSelection-DecompositionMethod"


@contextlib.contextmanager
def _one_thread() -> Iterator[None]:
    """OpenTURNS's TBB and the BLAS with one thread (reproducible sums; the machine's
    cores belong to the study's workers) and the QR least squares, restored afterwards."""
    import openturns as ot
    from threadpoolctl import threadpool_limits

    threads = ot.TBB.GetThreadsNumber()
    decomposition = ot.ResourceMap.GetAsString(_DECOMPOSITION_KEY)
    ot.TBB.SetThreadsNumber(1)
    ot.ResourceMap.SetAsString(_DECOMPOSITION_KEY, "QR")
    try:
        with threadpool_limits(1):
            yield
    finally:
        ot.TBB.SetThreadsNumber(threads)
        ot.ResourceMap.SetAsString(_DECOMPOSITION_KEY, decomposition)


@dataclass
class ChaosExpansion:
    """A fitted sparse expansion: its terms' exponents (``terms``, one row of exponents
    per kept term, the constant first when kept), their ``coefficients`` (in the output's
    units: the basis is orthonormal), the total ``degree`` of the candidate basis, and the
    corrected leave-one-out error of the kept LARS step relative to the output's variance
    (``loo_error``; ``1 - loo_error`` is a leave-one-out R²)."""

    marginals: tuple[Marginal, ...]
    degree: int
    q: float
    terms: np.ndarray
    coefficients: np.ndarray
    loo_error: float
    rows: int
    candidate_terms: int
    _result: Any = field(repr=False, default=None)

    @property
    def mean(self) -> float:
        """The expansion's mean, its constant term's coefficient."""
        constant = np.all(self.terms == 0, axis=1)
        return float(self.coefficients[constant].sum())

    @property
    def variance(self) -> float:
        """The expansion's variance: the sum of its non-constant squared coefficients."""
        constant = np.all(self.terms == 0, axis=1)
        return float(np.sum(self.coefficients[~constant] ** 2))

    def predict(self, X: np.ndarray) -> np.ndarray:
        """The expansion at the rows of ``X`` (rows × factors, the fitted coordinates)."""
        import openturns as ot

        X = np.atleast_2d(np.asarray(X, dtype=float))
        with _one_thread():
            return np.asarray(self._result.getMetaModel()(ot.Sample(X)), dtype=float)[:, 0]

    def sobol(self) -> tuple[np.ndarray, np.ndarray]:
        """First-order and total Sobol' indices from the coefficients (Sudret 2008, Eqs.
        43-44): ``S1_i`` is the share of the variance in the terms of factor ``i`` alone,
        ``ST_i`` in every term that has factor ``i``. NaN for a constant expansion."""
        d = len(self.marginals)
        if not self.variance > 0:
            return np.full(d, math.nan), np.full(d, math.nan)
        squares = self.coefficients**2
        active = self.terms > 0
        only = active & (active.sum(axis=1) == 1)[:, None]
        first = np.array([squares[only[:, i]].sum() for i in range(d)]) / self.variance
        total = np.array([squares[active[:, i]].sum() for i in range(d)]) / self.variance
        return first, total


def _basis(marginals: Sequence[Marginal], q: float):
    import openturns as ot

    d = len(marginals)
    enumerate_function = ot.HyperbolicAnisotropicEnumerateFunction(d, q)
    return (ot.OrthogonalProductPolynomialFactory([m.openturns() for m in marginals],
                                                  enumerate_function), enumerate_function)


def _fit_degree(X: np.ndarray, y: np.ndarray, marginals: Sequence[Marginal], degree: int,
                q: float) -> ChaosExpansion:
    import openturns as ot

    basis, enumerate_function = _basis(marginals, q)
    size = int(enumerate_function.getBasisSizeFromTotalDegree(degree))
    distribution = ot.JointDistribution([m.openturns() for m in marginals])
    selection = ot.LeastSquaresMetaModelSelectionFactory(ot.LARS(), ot.CorrectedLeaveOneOut())
    algorithm = ot.FunctionalChaosAlgorithm(
        ot.Sample(X), ot.Sample(y[:, None]), distribution,
        ot.FixedStrategy(basis, size), ot.LeastSquaresStrategy(selection))
    algorithm.run()
    result = algorithm.getResult()
    indices = list(result.getIndices())
    terms = np.array([list(enumerate_function(int(k))) for k in indices], dtype=int)
    coefficients = np.asarray(result.getCoefficients(), dtype=float)[:, 0]
    errors = list(result.getErrorHistory())
    loo = float(min(errors)) if errors else math.nan
    return ChaosExpansion(tuple(marginals), degree, q, terms.reshape(len(indices), len(marginals)),
                          coefficients, loo, len(y), size, result)


def _check(X: Any, y: Any, marginals: Sequence[Marginal]) -> tuple[np.ndarray, np.ndarray]:
    X = np.atleast_2d(np.asarray(X, dtype=float))
    y = np.asarray(y, dtype=float).ravel()
    if X.shape[0] != y.size:
        raise ValueError(f"X has {X.shape[0]} rows, y has {y.size}")
    if X.shape[1] != len(marginals):
        raise ValueError(f"X has {X.shape[1]} columns, {len(marginals)} marginals are given")
    if y.size < MIN_ROWS:
        raise ValueError(f"a polynomial chaos expansion needs at least {MIN_ROWS} rows, got "
                         f"{y.size}")
    if not (np.isfinite(X).all() and np.isfinite(y).all()):
        raise ValueError("X and y must be finite (fit the rows that ran)")
    return X, y


def fit_chaos(X: Any, y: Any, marginals: Sequence[Marginal], *, degree: int | None = None,
              q: float = HYPERBOLIC_Q, max_degree: int = MAX_DEGREE) -> ChaosExpansion:
    """The sparse expansion of ``y`` over the rows of ``X`` (module docstring).

    ``degree`` fixes the candidate basis's total degree; without it the degree rises from
    1 to ``max_degree`` (or the last with at most :data:`MAX_CANDIDATE_TERMS` candidate
    terms) and stops after :data:`DEGREE_PATIENCE` degrees without a smaller corrected
    leave-one-out error; the degree with the smallest is kept. A constant ``y`` gives a
    constant expansion (variance 0)."""
    X, y = _check(X, y, marginals)
    if not 0 < q <= 1:
        raise ValueError(f"q must be in (0, 1], got {q!r}")
    with _one_thread():
        if degree is not None:
            return _fit_degree(X, y, marginals, int(degree), q)
        _, enumerate_function = _basis(marginals, q)
        best: ChaosExpansion | None = None
        since_best = 0
        for p in range(1, max_degree + 1):
            if p > 1 and enumerate_function.getBasisSizeFromTotalDegree(p) > MAX_CANDIDATE_TERMS:
                break
            fit = _fit_degree(X, y, marginals, p, q)
            if best is None or fit.loo_error < best.loo_error:
                best, since_best = fit, 0
            else:
                since_best += 1
                if since_best >= DEGREE_PATIENCE:
                    break
            if not best.loo_error > 0:  # exact (a polynomial of degree p): nothing to gain
                break
        assert best is not None
        return best


def fold_indices(n: int, k: int, seed: int) -> list[np.ndarray]:
    """The rows of each of ``k`` folds of ``n`` rows: a permutation of ``seed``, split."""
    return np.array_split(np.random.default_rng(seed).permutation(n), k)


def out_of_fold(X: Any, y: Any, marginals: Sequence[Marginal], *, seed: int,
                degree: int | None = None, folds: int = CV_FOLDS) -> np.ndarray:
    """Each row's prediction by the expansion fitted without its fold (``folds``-fold
    cross-validation, the folds a permutation of ``seed``): the whole fit, the LARS
    selection (and, without ``degree``, the degree search) repeated on each training
    part."""
    X, y = _check(X, y, marginals)
    out = np.empty_like(y)
    for test in fold_indices(y.size, folds, seed):
        train = np.setdiff1d(np.arange(y.size), test)
        out[test] = fit_chaos(X[train], y[train], marginals, degree=degree).predict(X[test])
    return out


def cross_validated_r2(y: np.ndarray, predictions: np.ndarray) -> float:
    """``1 - Σ (y - ŷ)² / Σ (y - ȳ)²`` of out-of-fold predictions ``ŷ``; NaN for a
    constant ``y``."""
    y, predictions = np.asarray(y, float), np.asarray(predictions, float)
    spread = float(np.sum((y - y.mean()) ** 2))
    if not spread > 0:
        return math.nan
    return 1.0 - float(np.sum((y - predictions) ** 2)) / spread
