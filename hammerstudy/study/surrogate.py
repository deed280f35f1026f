"""A checked surrogate of an uncertainty study's output, for probabilities too small for
its rows: fitted on the working rows, chosen by cross-validation, flagged when it
cannot be trusted.

Two candidates are fitted to the (log of a positive) output over the standardised
inputs, and the one with the smaller k-fold cross-validated error is kept:

* **polynomial chaos** — the project's one sparse expansion (:mod:`hammerstudy.study.
  chaos`, OpenTURNS: hyperbolic truncation, least-angle regression, the degree by the
  corrected leave-one-out error; Blatman & Sudret 2011) in Hermite polynomials of the
  standardised inputs (a regression basis: the inputs' own distributions need not be
  normal, and a group's option is a 0/1 column); its cross-validation repeats the LARS
  selection without each fold at the degree chosen over every row;
* **Gaussian process** — scikit-learn's :class:`~sklearn.gaussian_process.
  GaussianProcessRegressor` with an anisotropic Matérn 5/2 kernel and a fitted white
  noise term (a chaotic row is a long-run mean with an error, not an exact value),
  fitted to at most :data:`GP_MAX_ROWS` rows; its cross-validated error is over every
  row all the same.

A surrogate is smooth; the model has regime jumps. :func:`surrogate_exceedance` says
why a surrogate estimate is not to be trusted: more than :data:`MAX_NOT_WORKING_SHARE`
of the rows not working, a cross-validated R² under :data:`MIN_CV_R2`, more of the
fitted rows put on the wrong side of the threshold by their out-of-fold predictions
than the accuracy asked of a probability (:data:`~hammerstudy.study.
uncertainty_analysis.PROBABILITY_ABS_TOLERANCE`: a jump in the output shows there), or an
estimate that the direct Monte Carlo one's interval does not meet.

References
----------
* Blatman, G., Sudret, B. (2011). Adaptive sparse polynomial chaos expansion based on
  least angle regression. J. Comput. Phys. 230, 2345-2367.
* Rasmussen, C. E., Williams, C. K. I. (2006). Gaussian Processes for Machine
  Learning, MIT Press (Ch. 4, the Matérn class).
"""

from __future__ import annotations

import functools
import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from sklearn.exceptions import ConvergenceWarning

from .chaos import CV_FOLDS, Marginal, fit_chaos, fold_indices
from .chaos_sobol import MAX_NOT_WORKING_SHARE, MIN_CV_R2
from .uncertainty_analysis import PROBABILITY_ABS_TOLERANCE

__all__ = [
    "Surrogate",
    "fit_surrogate",
    "SurrogateExceedance",
    "surrogate_exceedance",
    "MAX_NOT_WORKING_SHARE",
    "MIN_CV_R2",
    "CV_FOLDS",
    "CANDIDATES",
    "GP_MAX_ROWS",
]

# The surrogate is not trusted when more rows than MAX_NOT_WORKING_SHARE are not
# `working`, nor when its cross-validated R² is below MIN_CV_R2: the thresholds of the
# Sobol' estimator's expansion (hammerstudy.study.chaos_sobol), one value each; and
# CV_FOLDS its folds (hammerstudy.study.chaos).
CANDIDATES = ("polynomial chaos", "Gaussian process")


def _polynomial_chaos(z: np.ndarray, y: np.ndarray, seed: int,  # noqa: ARG001
                      degree: int | None = None):
    """The sparse expansion of :mod:`~hammerstudy.study.chaos` over the standardised
    inputs, in Hermite polynomials (a standard normal marginal per input): the degree
    by its corrected leave-one-out error unless ``degree`` is given."""
    expansion = fit_chaos(z, y, _hermite_marginals(z.shape[1]), degree=degree)
    return expansion.predict


def _hermite_marginals(dimensions: int) -> tuple[Marginal, ...]:
    return (Marginal("normal", 0.0, 1.0),) * dimensions


#: The Gaussian process is fitted to at most this many rows (the first of the fitted
#: rows: a prefix of a Sobol' sample is itself spread over the space). Its cost grows as
#: the cube of the rows: 28 s for 512 rows of 11 factors, 11 s for 256 (one thread, a
#: loaded 2-core machine), and a cross-validation fits it six times.
GP_MAX_ROWS = 256


def _gaussian_process(z: np.ndarray, y: np.ndarray, seed: int):
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import ConstantKernel, Matern, WhiteKernel

    kernel = (ConstantKernel(1.0, (1e-3, 1e3))
              * Matern(length_scale=np.ones(z.shape[1]), length_scale_bounds=(1e-2, 1e3),
                       nu=2.5)
              + WhiteKernel(1e-4, (1e-10, 1.0)))
    model = GaussianProcessRegressor(kernel=kernel, normalize_y=True, random_state=seed)
    model.fit(z[:GP_MAX_ROWS], y[:GP_MAX_ROWS])
    return model.predict


def _cv_predictions(fit: Callable, z: np.ndarray, y: np.ndarray, seed: int) -> np.ndarray:
    """Out-of-fold predictions of ``fit`` (k-fold cross-validation)."""
    out = np.empty_like(y)
    for test in fold_indices(len(y), CV_FOLDS, seed):
        train = np.setdiff1d(np.arange(len(y)), test)
        out[test] = fit(z[train], y[train], seed)(z[test])
    return out


@dataclass
class Surrogate:
    """A fitted surrogate: ``predict(X)`` in the output's units, its kind, and its
    cross-validated error (``cv_rmse``, in the output's units, and ``cv_r2``)."""

    kind: str
    predict_fitted: Callable[[np.ndarray], np.ndarray] = field(repr=False)
    mean: np.ndarray = field(repr=False)
    scale: np.ndarray = field(repr=False)
    log_output: bool
    cv_rmse: float
    cv_r2: float
    #: the fitted values (the log of the output, if positive) and their out-of-fold
    #: predictions
    cv_targets: np.ndarray = field(repr=False)
    cv_predictions: np.ndarray = field(repr=False)
    #: the cross-validated RMSE of every candidate
    candidates: dict[str, float] = field(default_factory=dict)
    rows: int = 0

    @property
    def cv_residuals(self) -> np.ndarray:
        return self.cv_targets - self.cv_predictions

    def fitted(self, X: np.ndarray) -> np.ndarray:
        """The prediction in the fitted space (the log of the output, if positive)."""
        return self.predict_fitted((np.asarray(X, float) - self.mean) / self.scale)

    def predict(self, X: np.ndarray) -> np.ndarray:
        out = self.fitted(X)
        return np.exp(out) if self.log_output else out

    def why(self) -> str:
        """Which candidate was kept and by how much."""
        ranked = sorted(self.candidates.items(), key=lambda kv: kv[1])
        shown = ", ".join(f"{k} {v:.3g}" for k, v in ranked)
        return (f"the {self.kind} is kept: its {CV_FOLDS}-fold cross-validated RMSE is "
                f"the smaller ({shown})")


def fit_surrogate(X: np.ndarray, y: np.ndarray, *, seed: int = 0) -> Surrogate:
    """Fit both candidates to ``y`` over ``X`` (rows × inputs, the rows that are fitted)
    and keep the one with the smaller cross-validated RMSE (:class:`Surrogate`). A
    positive output is fitted in logs; a constant input is standardised with a unit
    scale."""
    from threadpoolctl import threadpool_limits

    # The Gaussian process's many small linear-algebra calls run 5-10 times slower on
    # a loaded machine with a BLAS thread per core than with one (measured: 29.7 s
    # against 2.2 s for 64 rows): one thread, as the study's workers use.
    with threadpool_limits(1):
        return _fit_surrogate(X, y, seed)


def _fit_surrogate(X: np.ndarray, y: np.ndarray, seed: int) -> Surrogate:
    X, y = np.asarray(X, float), np.asarray(y, float)
    if X.shape[0] < 2 * CV_FOLDS:
        raise ValueError(f"a surrogate needs at least {2 * CV_FOLDS} rows, got {X.shape[0]}")
    mean, scale = X.mean(axis=0), X.std(axis=0)
    scale[scale == 0] = 1.0
    z = (X - mean) / scale
    log_output = bool(np.all(y > 0))
    target = np.log(y) if log_output else y

    def rmse_of(pred_fitted: np.ndarray) -> float:
        pred = np.exp(pred_fitted) if log_output else pred_fitted
        return float(np.sqrt(np.mean((pred - y) ** 2)))

    fits: dict[str, tuple[Callable, np.ndarray]] = {}
    # the degree the corrected leave-one-out error chose over every row; each fold
    # repeats the LARS selection at that degree
    degree = fit_chaos(z, target, _hermite_marginals(z.shape[1])).degree
    chaos = functools.partial(_polynomial_chaos, degree=degree)
    fits["polynomial chaos"] = (chaos, _cv_predictions(chaos, z, target, seed))
    with warnings.catch_warnings():
        # the optimiser's convergence notes on a CV fold are not the user's concern: the
        # cross-validated error below is the measure of the fit
        warnings.simplefilter("ignore", ConvergenceWarning)
        fits["Gaussian process"] = (_gaussian_process,
                                    _cv_predictions(_gaussian_process, z, target, seed))
    candidates = {k: rmse_of(cv) for k, (_, cv) in fits.items()}
    kind = min(candidates, key=candidates.get)
    fit, cv = fits[kind]
    pred = np.exp(cv) if log_output else cv
    r2 = 1.0 - float(np.sum((pred - y) ** 2) / np.sum((y - y.mean()) ** 2)) \
        if np.ptp(y) > 0 else math.nan
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        model = fit(z, target, seed)
    return Surrogate(kind, model, mean, scale, log_output, candidates[kind],
                     r2, target, cv, candidates, len(y))


@dataclass(frozen=True)
class SurrogateExceedance:
    """A surrogate's estimate of P(output > threshold) over ``samples`` fresh points.

    ``p`` counts the predictions above the threshold; ``band_low``/``band_high`` shift
    every prediction by the 2.5 and 97.5 % quantiles of the cross-validated residuals
    (the surrogate's own error, which dominates the sampling error of 1e5 points).
    ``flags`` say why it is not trusted (empty: trusted)."""

    threshold: float
    samples: int
    p: float
    #: the share of fitted rows whose out-of-fold prediction is across the threshold
    wrong_side: float
    band_low: float
    band_high: float
    flags: tuple[str, ...]

    @property
    def trusted(self) -> bool:
        return not self.flags


def surrogate_exceedance(surrogate: Surrogate, X_new: np.ndarray, threshold: float, *,
                         direct_interval: tuple[float, float], not_working_share: float
                         ) -> SurrogateExceedance:
    """P(output > ``threshold``) by ``surrogate`` over the points ``X_new``, checked
    against the direct estimate's interval ``direct_interval`` (over every row of the
    design) and the share of rows that are not working."""
    fitted = surrogate.fitted(X_new)
    cut = math.log(threshold) if surrogate.log_output else threshold
    if surrogate.log_output and threshold <= 0:
        cut = -math.inf
    lo_res, hi_res = np.quantile(surrogate.cv_residuals, [0.025, 0.975])
    p = float(np.mean(fitted > cut))
    band = (float(np.mean(fitted + lo_res > cut)), float(np.mean(fitted + hi_res > cut)))
    flags = []
    wrong_side = float(np.mean((surrogate.cv_targets > cut) != (surrogate.cv_predictions > cut)))
    if not_working_share > MAX_NOT_WORKING_SHARE:
        flags.append(f"{100 * not_working_share:.1f} % of the rows are not working (more "
                     f"than {100 * MAX_NOT_WORKING_SHARE:.0f} %): a smooth surrogate "
                     "fitted on the working rows does not know the regime jumps")
    if not surrogate.cv_r2 >= MIN_CV_R2:
        flags.append(f"its cross-validated R² is {surrogate.cv_r2:.3f} (< {MIN_CV_R2}): "
                     "the output is not smooth enough in the factors to be fitted")
    if wrong_side > PROBABILITY_ABS_TOLERANCE:
        flags.append(f"its cross-validated predictions put {100 * wrong_side:.1f} % of the "
                     "fitted rows on the wrong side of the threshold (more than "
                     f"{100 * PROBABILITY_ABS_TOLERANCE:.0f} %, the accuracy asked of a "
                     "probability): the output jumps, or varies faster than the rows "
                     "resolve, near the threshold")
    # (a Wilson bound of 0 or 1 comes out a rounding error short of it)
    if band[1] < direct_interval[0] - 1e-9 or band[0] > direct_interval[1] + 1e-9:
        flags.append(f"its estimate [{band[0]:.4f}, {band[1]:.4f}] and the direct one "
                     f"[{direct_interval[0]:.4f}, {direct_interval[1]:.4f}] do not overlap")
    return SurrogateExceedance(threshold, int(np.asarray(X_new).shape[0]), p, wrong_side,
                               band[0], band[1], tuple(flags))
