"""Sobol' indices from a sparse polynomial chaos expansion (``study.estimator=pce``):
the indices, their intervals, and whether the expansion can be trusted.

The rows are a scrambled Sobol' sample of the factors
(:func:`~hammerstudy.study.design.sobol_points_design`); :func:`chaos_sobol` fits the
expansion of one metric over the rows that ran (:func:`~hammerstudy.study.chaos.
fit_chaos`: Legendre polynomials of the uniform factors, hyperbolic truncation, LARS,
corrected leave-one-out error) and reads S1 and ST off its coefficients (Sudret 2008).
Beside them:

* **bootstrap intervals of the whole fit**: ``num_resamples`` times the expansion is
  fitted again (its LARS selection included, at the degree the full fit chose) to the
  design's rows with new values, its own prediction plus out-of-fold residuals drawn
  with replacement (the residual bootstrap of a fixed design, Efron & Tibshirani 1993
  §9.5: the rows stay a Sobol' sample, where resampling rows would repeat some and
  leave a third out), and each index's percentile interval is given;
* the **corrected leave-one-out error** of the kept expansion, and a
  :data:`~hammerstudy.study.chaos.CV_FOLDS`-fold **cross-validated R²** of the whole fit
  (the selection repeated without each fold): a bootstrap alone says how much the
  indices move with the rows, not how far the expansion is from the model (its
  truncation).

The expansion is **not trusted** (:class:`TrustFlag`, one named code each) when

* its cross-validated R² is below :data:`MIN_CV_R2` (``low-cv-r2``): the metric is not
  smooth enough in the factors for the rows there are;
* more than :data:`MAX_NOT_WORKING_SHARE` of the rows are not in the working cycle
  (``not-working``: failed, or ended in a weak regime): the metric jumps between
  regimes and a smooth expansion averages the jump away;
* the expansion misses the rows of one regime (or orbit) (``regime-jump``): their
  out-of-fold residuals hold more than :data:`MAX_JUMP_SHARE` of the metric's variance,
  ``Σ_c r_i² / Σ (y - ȳ)²``, and their mean squared residual is at least
  :data:`JUMP_CONCENTRATION` times that of the other rows. A jump the expansion cannot
  follow puts large residuals on the rows past it (a polynomial rings about a step; the
  mean residual of a class stays near 0, so it is the squares that tell); residuals
  without such a pattern spread over the classes in proportion to their rows. The flag
  names the factors that separate the class from the other rows (the regime map's
  Monte Carlo filtering, :func:`~hammerstudy.study.given_data.regime_sensitivity`).

Then the result recommends Saltelli's estimator with the ``study.n`` it would need
(:func:`saltelli_n_needed`), and, when rows are not working, offers the expansion of the
working rows alone (its **conditional indices**, over the same factor ranges) beside
the whole one.

References
----------
* Sudret, B. (2008). Global sensitivity analysis using polynomial chaos expansions.
  Reliab. Eng. Syst. Saf. 93, 964-979 (Eqs. 43-44: indices from the coefficients).
* Blatman, G., Sudret, B. (2011). J. Comput. Phys. 230, 2345-2367.
* Efron, B., Tibshirani, R. J. (1993). An Introduction to the Bootstrap, §9.5 (the
  residual bootstrap) and Ch. 13 (the percentile interval).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from .chaos import (
    CV_FOLDS,
    ChaosExpansion,
    Marginal,
    cross_validated_r2,
    fit_chaos,
    out_of_fold,
)
from .sensitivity import SobolIndices

__all__ = [
    "ChaosSobolIndices",
    "TrustFlag",
    "chaos_sobol",
    "marginals_of",
    "regime_jumps",
    "saltelli_n_needed",
    "LOW_CV_R2",
    "NOT_WORKING",
    "REGIME_JUMP",
    "TRUST_CODES",
    "MIN_CV_R2",
    "MAX_NOT_WORKING_SHARE",
    "MAX_JUMP_SHARE",
    "JUMP_CONCENTRATION",
    "MIN_CONDITIONAL_ROWS",
    "WORKING",
]

#: The expansion is not trusted when its cross-validated R² is below this ...
MIN_CV_R2 = 0.9
#: ... or when more rows than this share are not working ...
MAX_NOT_WORKING_SHARE = 0.05
#: ... or when the out-of-fold residuals of one regime's (or orbit's) rows hold more than
#: this share of the metric's variance (the accuracy asked of an index is 0.02: a
#: misfit of half that, concentrated on one class, is where the indices start to move;
#: measured on steps of Ishigami's box, tests/test_chaos.py) ...
MAX_JUMP_SHARE = 0.01
#: ... and those rows' mean squared residual is at least this many times the others'.
JUMP_CONCENTRATION = 2.0
#: The conditional expansion (over the working rows) needs at least this many rows.
MIN_CONDITIONAL_ROWS = 20
#: The regime label of a row in the working cycle.
WORKING = "working"
#: Saltelli's estimator is recommended at no fewer base samples than this (the Sobol
#: report's convergence curve starts there).
MIN_SALTELLI_N = 16

#: The named trust codes.
LOW_CV_R2 = "low-cv-r2"
NOT_WORKING = "not-working"
REGIME_JUMP = "regime-jump"
TRUST_CODES = (LOW_CV_R2, NOT_WORKING, REGIME_JUMP)


@dataclass(frozen=True)
class TrustFlag:
    """Why an expansion is not trusted: a code of :data:`TRUST_CODES` and one sentence
    (no trailing period) that says what was found."""

    code: str
    text: str


@dataclass
class ChaosSobolIndices(SobolIndices):
    """The Sobol' indices of one metric from its expansion: a
    :class:`~hammerstudy.study.sensitivity.SobolIndices` (``table`` with ``S1, S1_conf,
    ST, ST_conf``, the ``*_conf`` the half-width of the percentile interval) with the
    expansion and its checks.

    ``bounds`` holds each index's interval (``S1_low, S1_high, ST_low, ST_high``: a
    percentile interval need not be symmetric about the estimate); ``rows_used`` the rows
    fitted (those with a finite value); ``not_working_share`` the share of the design's
    rows that are not working (failed included); ``jump_shares`` per class label its
    :func:`regime_jumps` ``(share, concentration)``; ``flags`` why it is not trusted (empty:
    trusted), with ``saltelli_n`` the ``study.n`` Saltelli's estimator would need;
    ``conditional`` the same over the working rows alone (``None`` when every fitted row
    is working, or too few are)."""

    expansion: ChaosExpansion | None = None
    bounds: pd.DataFrame | None = None
    cv_r2: float = math.nan
    cv_folds: int = CV_FOLDS
    rows_used: int = 0
    not_working_share: float = 0.0
    jump_shares: dict[str, tuple[float, float]] = field(default_factory=dict)
    flags: tuple[TrustFlag, ...] = ()
    saltelli_n: int | None = None
    conditional: ChaosSobolIndices | None = None

    @property
    def trusted(self) -> bool:
        return not self.flags

    @property
    def loo_error(self) -> float:
        """The corrected leave-one-out error of the expansion, relative to the metric's
        variance."""
        return self.expansion.loo_error if self.expansion is not None else math.nan


def marginals_of(problem: Mapping[str, Any]) -> tuple[Marginal, ...]:
    """The uniform marginals of a design's SALib ``problem`` (its bounds are in the
    sampling space: ``log10`` of a log-scaled factor's value)."""
    return tuple(Marginal("uniform", float(lo), float(hi)) for lo, hi in problem["bounds"])


def _bootstrap(X: np.ndarray, fitted: np.ndarray, residuals: np.ndarray,
               marginals: Sequence[Marginal], degree: int, num_resamples: int, seed: int,
               n_jobs: int) -> np.ndarray:
    """``(num_resamples, 2, factors)``: S1 and ST of the expansion fitted again (its LARS
    selection repeated) to the values ``fitted + r*``, ``r*`` the centred out-of-fold
    ``residuals`` drawn with replacement, at the design's own rows (one seed per
    resample, so the draws do not depend on ``n_jobs``)."""
    from joblib import Parallel, delayed

    centred = residuals - residuals.mean()
    seeds = np.random.SeedSequence(seed).spawn(num_resamples)
    values = [fitted + np.random.default_rng(s).choice(centred, centred.size) for s in seeds]
    out = Parallel(n_jobs=n_jobs)(delayed(_refitted_indices)(X, v, marginals, degree)
                                  for v in values)
    return np.asarray(out, dtype=float)


def _refitted_indices(X: np.ndarray, y: np.ndarray, marginals: Sequence[Marginal],
                      degree: int) -> np.ndarray:
    return np.asarray(fit_chaos(X, y, marginals, degree=degree).sobol())


def _labels(labels: Sequence[Any]) -> np.ndarray:
    """Labels as an object array, a missing one as ``"unknown"``."""
    return np.asarray(pd.Series(list(labels), dtype=object).fillna("unknown"), dtype=object)


def regime_jumps(y: np.ndarray, residuals: np.ndarray,
                 classes: Mapping[str, Sequence[Any]]) -> dict[str, tuple[float, float]]:
    """Per class label (``"regime=weak_rebound"``, ``"orbit=period-2"``), ``(share,
    concentration)``: the share of ``y``'s variance in that class's squared out-of-fold
    residuals, ``Σ_c r_i² / Σ (y - ȳ)²``, and their mean over the other rows' mean
    (``inf`` when the others fit exactly); labels of one class only (every row alike)
    are left out."""
    y, residuals = np.asarray(y, float), np.asarray(residuals, float)
    spread = float(np.sum((y - y.mean()) ** 2))
    out: dict[str, tuple[float, float]] = {}
    if not spread > 0:
        return out
    squares = residuals**2
    for column, labels in classes.items():
        labels = _labels(labels)
        if labels.size != y.size:
            raise ValueError(f"classes[{column!r}] has {labels.size} labels, y has {y.size}")
        values = list(dict.fromkeys(labels))
        if len(values) < 2:
            continue
        for value in values:
            mask = labels == value
            inside, outside = float(squares[mask].mean()), float(squares[~mask].mean())
            concentration = (inside / outside if outside > 0
                             else (math.inf if inside > 0 else 1.0))
            out[f"{column}={value}"] = (float(squares[mask].sum() / spread), concentration)
    return out


def jumps_flagged(jumps: Mapping[str, tuple[float, float]]) -> list[str]:
    """The labels of :func:`regime_jumps` past both thresholds."""
    return [label for label, (share, concentration) in jumps.items()
            if share > MAX_JUMP_SHARE and concentration >= JUMP_CONCENTRATION]


def _separating_factors(X: np.ndarray, mask: np.ndarray, names: Sequence[str],
                        seed: int) -> list[str]:
    """The factors whose distribution over the rows of ``mask`` differs from that over
    the others (Monte Carlo filtering, p < 0.05), strongest first."""
    from .given_data import regime_sensitivity

    table = regime_sensitivity(X, mask, list(names), num_permutations=199, seed=seed)
    return [f for f, p in table["p_value"].items() if p < 0.05]


def saltelli_n_needed(expansion: ChaosExpansion, residuals: np.ndarray,
                      problem: Mapping[str, Any], *, target_half_width: float, seed: int,
                      probe_n: int = 1024, num_resamples: int = 200) -> int:
    """The ``study.n`` at which Saltelli's estimators (``study.estimator=jansen``)
    would give every S1 and ST of this metric a CI half-width of ``target_half_width``.

    The estimators run on a stand-in of the model, the expansion plus a residual drawn
    with replacement from its out-of-fold ``residuals`` at every row (so the stand-in
    has the metric's whole variance, jumps and noise included as noise), at ``probe_n``
    base samples; the widest half-width ``h`` then scales as ``1/√N``: ``N = probe_n
    (h / target)²``, rounded up to a power of two, at least :data:`MIN_SALTELLI_N`."""
    from .design import Factor, sobol_design
    from .sensitivity import analyze_sobol

    factors = [Factor(name, float(lo), float(hi))
               for name, (lo, hi) in zip(problem["names"], problem["bounds"], strict=True)]
    _, samples, _ = sobol_design(factors, probe_n, seed, calc_second_order=False)
    rng = np.random.default_rng(seed)
    stand_in = expansion.predict(samples) + rng.choice(np.asarray(residuals, float),
                                                       samples.shape[0])
    result = analyze_sobol({"num_vars": len(factors), "names": [f.name for f in factors],
                            "bounds": [list(f.bounds) for f in factors],
                            "calc_second_order": False},
                           {"y": stand_in}, num_resamples=num_resamples, seed=seed)["y"]
    half = float(np.nanmax(result.table[["S1_conf", "ST_conf"]].to_numpy(dtype=float)))
    need = max(probe_n * (half / target_half_width) ** 2, MIN_SALTELLI_N)
    return int(2 ** math.ceil(math.log2(need) - 1e-12))


def _flags(cv_r2: float, not_working_share: float, jumps: Mapping[str, tuple[float, float]],
           jump_factors: Mapping[str, list[str]]) -> tuple[TrustFlag, ...]:
    flags = []
    if not cv_r2 >= MIN_CV_R2:
        flags.append(TrustFlag(LOW_CV_R2, f"its cross-validated R² is {cv_r2:.3f} (below "
                               f"{MIN_CV_R2:g}): the metric is not smooth enough in the "
                               "factors for these rows"))
    if not_working_share > MAX_NOT_WORKING_SHARE:
        flags.append(TrustFlag(NOT_WORKING, f"{100 * not_working_share:.1f} % of the rows are "
                               f"not working (more than {100 * MAX_NOT_WORKING_SHARE:.0f} %): "
                               "the metric jumps between regimes, and a smooth expansion "
                               "averages the jump away"))
    for label in jumps_flagged(jumps):
        share, concentration = jumps[label]
        column, _, value = label.partition("=")
        where = jump_factors.get(label) or []
        along = (f" (which {', '.join(f'`{f}`' for f in where[:3])} separate from the "
                 "others: the regime map's factors)" if where else "")
        flags.append(TrustFlag(REGIME_JUMP, f"the expansion misses the rows of {column} "
                               f"{value}{along}: their residuals hold {100 * share:.1f} % "
                               f"of the metric's variance (more than "
                               f"{100 * MAX_JUMP_SHARE:g} %), {concentration:.1f} times "
                               "the others' per row, a jump it cannot follow"))
    return tuple(flags)


def _indices_frame(names: Sequence[str], estimate: np.ndarray, draws: np.ndarray,
                   conf_level: float) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The ``table`` (estimate and half-width) and the ``bounds`` (percentile interval)."""
    alpha = (1.0 - conf_level) / 2.0
    index = pd.Index(list(names), name="factor")
    table, bounds = {}, {}
    for k, key in enumerate(("S1", "ST")):
        if draws.size:
            low, high = np.nanquantile(draws[:, k, :], [alpha, 1.0 - alpha], axis=0)
        else:
            low = high = np.full(len(names), math.nan)
        table[key] = estimate[k]
        table[f"{key}_conf"] = (high - low) / 2.0
        bounds[f"{key}_low"], bounds[f"{key}_high"] = low, high
    frame = pd.DataFrame(table, index=index)[["S1", "S1_conf", "ST", "ST_conf"]]
    return (frame.sort_values("ST", ascending=False, kind="stable"),
            pd.DataFrame(bounds, index=index))


def chaos_sobol(
    output: str,
    problem: Mapping[str, Any],
    samples: np.ndarray,
    y: np.ndarray,
    *,
    classes: Mapping[str, Sequence[Any]] | None = None,
    target_half_width: float,
    num_resamples: int = 100,
    conf_level: float = 0.95,
    seed: int = 0,
    n_jobs: int = 1,
    conditional: bool = True,
) -> ChaosSobolIndices:
    """The Sobol' indices of ``output`` (values ``y``, one per row of the sampling-space
    matrix ``samples`` of the design ``problem``) from its expansion, with bootstrap
    intervals, the cross-validated R², the trust flags and, when flagged, the Saltelli
    ``study.n`` that would give CI half-widths of ``target_half_width`` (module
    docstring).

    Rows with a non-finite value (failed runs) are left out of the fit and counted as
    not working. ``classes`` gives each row's labels by kind, ``{"regime": [...],
    "orbit": [...]}``: the rows whose ``regime`` is not :data:`WORKING` are not working;
    without a ``regime`` every finite row is. With ``conditional`` and some fitted rows not
    working, the result carries the expansion of the working rows alone
    (:attr:`ChaosSobolIndices.conditional`)."""
    names = list(problem["names"])
    X = np.asarray(samples, dtype=float)
    y = np.asarray(y, dtype=float).ravel()
    if X.shape != (y.size, len(names)):
        raise ValueError(f"samples have shape {X.shape}, expected ({y.size}, {len(names)})")
    if isinstance(num_resamples, bool) or not isinstance(num_resamples, int) \
            or num_resamples < 2:
        raise ValueError(f"num_resamples must be an integer >= 2, got {num_resamples!r}")
    if not 0 < conf_level < 1:
        raise ValueError(f"conf_level must be in (0, 1), got {conf_level!r}")
    classes = {k: _labels(v) for k, v in (classes or {}).items()}
    for k, v in classes.items():
        if v.size != y.size:
            raise ValueError(f"classes[{k!r}] has {v.size} labels, the design {y.size} rows")
    ran = np.isfinite(y) & np.all(np.isfinite(X), axis=1)
    working = ran & (classes["regime"] == WORKING if "regime" in classes else True)
    not_working_share = float(1.0 - working.mean())
    marginals = marginals_of(problem)
    Xr, yr = X[ran], y[ran]
    notes: list[str] = []
    if (~ran).any():
        notes.append(f"{int((~ran).sum())} of {y.size} rows without a finite value are left "
                     "out of the fit")
    expansion = fit_chaos(Xr, yr, marginals)
    if not expansion.variance > 0:
        notes.append("the output is constant over the rows: indices undefined (NaN)")
    residuals = yr - out_of_fold(Xr, yr, marginals, seed=seed, degree=expansion.degree)
    cv_r2 = cross_validated_r2(yr, yr - residuals)
    draws = _bootstrap(Xr, expansion.predict(Xr), residuals, marginals, expansion.degree,
                       num_resamples, seed, n_jobs) \
        if expansion.variance > 0 else np.empty((0, 2, len(names)))
    table, bounds = _indices_frame(names, np.asarray(expansion.sobol()), draws, conf_level)
    jumps = regime_jumps(yr, residuals, {k: v[ran] for k, v in classes.items()})
    jump_factors = {label: _separating_factors(Xr, classes[label.partition("=")[0]][ran]
                                               == label.partition("=")[2], names, seed)
                    for label in jumps_flagged(jumps)}
    flags = _flags(cv_r2, not_working_share, jumps, jump_factors) \
        if expansion.variance > 0 else ()
    saltelli_n = saltelli_n_needed(expansion, residuals, problem,
                                   target_half_width=target_half_width, seed=seed) \
        if flags else None
    result = ChaosSobolIndices(
        output=output, table=table, S2=None, S2_conf=None, n_base=y.size, n_rows=y.size,
        n_failed=int((~ran).sum()), imputed=None, conf_level=conf_level,
        num_resamples=num_resamples, notes=notes, expansion=expansion, bounds=bounds,
        cv_r2=cv_r2, rows_used=int(ran.sum()), not_working_share=not_working_share,
        jump_shares=jumps, flags=flags, saltelli_n=saltelli_n)
    subset = working[ran]
    if conditional and not subset.all() and subset.sum() >= MIN_CONDITIONAL_ROWS:
        result.conditional = chaos_sobol(
            output, problem, Xr[subset], yr[subset], target_half_width=target_half_width,
            num_resamples=num_resamples, conf_level=conf_level, seed=seed, n_jobs=n_jobs,
            conditional=False)
    return result
