"""Given-data sensitivity: which factors decide the regime, and PAWN indices on any
sample (e.g. only the working rows of a Saltelli design).

:func:`regime_sensitivity` asks which factors decide whether a row reaches the
working cycle: regional sensitivity analysis by Monte Carlo filtering (Hornberger &
Spear 1981), comparing the distribution of each factor over the working rows with its
distribution over the others (two-sample Kolmogorov-Smirnov distance and the
Cramér-von Mises statistic that ``SALib.analyze.rsa`` uses). ``SALib.analyze.rsa``
itself bins the *output* by quantiles and skips every bin whose output is constant, so
a 0/1 indicator gives it nothing but NaN (``target="Y"``) or bins that never contain
the split (``target="X"``); the filtering here is the same statistic applied to the
one split that matters.

:func:`analyze_pawn` is the given-data, moment-independent PAWN index
(``SALib.analyze.pawn``; Pianosi & Wagener 2015, 2018) with a bootstrap confidence
interval and a dummy factor that shows the index's level for no influence at the
sample size.

Both resample and permute whole clusters of rows where the design has them (Saltelli
blocks, Morris trajectories): rows of one block share all but one coordinate, and
treated as independent they make every factor look influential.

References
----------
* Hornberger, G. M., Spear, R. C. (1981). J. Environ. Manage. 12, 7-18.
* Pianosi, F., Wagener, T. (2015). Environ. Model. Softw. 67, 1-11; (2018) Environ.
  Model. Softw. 108, 197-207.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

__all__ = ["PawnIndices", "analyze_pawn", "pawn_medians", "regime_sensitivity"]


# --------------------------------------------------------------------------------------
# given-data helpers: KS distance, clusters of design rows
# --------------------------------------------------------------------------------------
def _ks_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Two-sample Kolmogorov-Smirnov distance (the statistic of ``scipy.stats.ks_2samp``)."""
    a, b = np.sort(a), np.sort(b)
    pooled = np.concatenate([a, b])
    fa = np.searchsorted(a, pooled, side="right") / a.size
    fb = np.searchsorted(b, pooled, side="right") / b.size
    return float(np.max(np.abs(fa - fb)))


def _clusters(clusters: Any, n: int) -> np.ndarray | None:
    """Row indices grouped by cluster as an ``(n_clusters, size)`` array, or None when
    every row is its own cluster. Clusters must have equal sizes (the blocks of a
    Saltelli design, the trajectories of a Morris design)."""
    if clusters is None:
        return None
    c = np.asarray(clusters).ravel()
    if c.size != n:
        raise ValueError(f"clusters has {c.size} entries, the sample has {n} rows")
    _, inverse, counts = np.unique(c, return_inverse=True, return_counts=True)
    if counts.min() != counts.max():
        raise ValueError("clusters must all have the same size (whole design blocks); got "
                         f"sizes {counts.min()} to {counts.max()}")
    return np.argsort(inverse, kind="stable").reshape(counts.size, counts[0])


def _permuted(groups: np.ndarray | None, n: int, rng: np.random.Generator) -> np.ndarray:
    """A row permutation that moves whole clusters (rows, without clusters)."""
    if groups is None:
        return rng.permutation(n)
    out = np.empty(n, dtype=int)
    out[groups.ravel()] = groups[rng.permutation(groups.shape[0])].ravel()
    return out


def _resampled(groups: np.ndarray | None, n: int, rng: np.random.Generator) -> np.ndarray:
    """Bootstrap row indices: whole clusters drawn with replacement (rows, without)."""
    if groups is None:
        return rng.integers(0, n, n)
    return groups[rng.integers(0, groups.shape[0], groups.shape[0])].ravel()


def _as_matrix(X: Any, names: Sequence[str] | None) -> tuple[np.ndarray, list[str]]:
    if isinstance(X, pd.DataFrame):
        names = list(X.columns) if names is None else list(names)
        X = X.to_numpy(dtype=float)
    X = np.asarray(X, dtype=float)
    if X.ndim != 2:
        raise ValueError(f"X must be a 2-D sample (rows, factors), got shape {X.shape}")
    names = [f"x{i + 1}" for i in range(X.shape[1])] if names is None else list(names)
    if len(names) != X.shape[1]:
        raise ValueError(f"{len(names)} names for {X.shape[1]} factor columns")
    return X, names


# --------------------------------------------------------------------------------------
# regimes: regional sensitivity (Monte Carlo filtering)
# --------------------------------------------------------------------------------------
def regime_sensitivity(
    X: Any,
    behavioural: Any,
    names: Sequence[str] | None = None,
    *,
    valid: Any = None,
    clusters: Any = None,
    num_permutations: int = 999,
    seed: int | None = 0,
) -> pd.DataFrame:
    """Which factors separate the behavioural rows (e.g. the working cycle) from the
    others: regional sensitivity by Monte Carlo filtering (Hornberger & Spear 1981).

    ``X`` is the ``(rows, factors)`` sample (an array, or a frame whose columns are the
    factors), ``behavioural`` a boolean per row, ``valid`` the rows to use (default:
    all; e.g. the rows that ran). For each factor: ``ks``, the two-sample
    Kolmogorov-Smirnov distance between its values over the behavioural rows and over
    the others (0: same distribution, 1: the groups do not overlap); ``p_value``, the
    share of ``num_permutations`` permutations of the labels with a distance at least
    as large (the labels move by whole ``clusters`` — the blocks of a Saltelli design
    or the trajectories of a Morris design, whose rows share coordinates — so the
    test holds for such designs too); ``cvm``, the Cramér-von Mises statistic (the
    measure of ``SALib.analyze.rsa``); and the medians of both groups. Sorted by
    ``ks``, largest first.
    """
    from scipy.stats import cramervonmises_2samp

    X, names = _as_matrix(X, names)
    n = X.shape[0]
    b = np.asarray(behavioural, dtype=bool).ravel()
    if b.size != n:
        raise ValueError(f"behavioural has {b.size} rows, X has {n}")
    v = np.ones(n, dtype=bool) if valid is None else np.asarray(valid, dtype=bool).ravel()
    if v.size != n:
        raise ValueError(f"valid has {v.size} rows, X has {n}")
    groups = _clusters(clusters, n)
    rng = np.random.default_rng(seed)
    perms = [_permuted(groups, n, rng) for _ in range(int(num_permutations))]
    recs = []
    for i, name in enumerate(names):
        x = X[:, i]
        ok = np.isfinite(x) & v
        xb, xo = x[ok & b], x[ok & ~b]
        rec = {"factor": name, "ks": math.nan, "p_value": math.nan, "cvm": math.nan,
               "n_behavioural": int(xb.size), "n_other": int(xo.size),
               "median_behavioural": float(np.median(xb)) if xb.size else math.nan,
               "median_other": float(np.median(xo)) if xo.size else math.nan}
        if xb.size >= 2 and xo.size >= 2 and np.ptp(x[ok]) > 0:
            d = _ks_distance(xb, xo)
            null = []
            for perm in perms:
                bp, vp = b[perm], v[perm]
                okp = np.isfinite(x) & vp
                if (okp & bp).sum() >= 1 and (okp & ~bp).sum() >= 1:
                    null.append(_ks_distance(x[okp & bp], x[okp & ~bp]))
            null = np.asarray(null)
            rec.update(ks=d, p_value=float((1 + np.sum(null >= d - 1e-12)) / (1 + null.size)),
                       cvm=float(cramervonmises_2samp(xb, xo).statistic))
        recs.append(rec)
    out = pd.DataFrame(recs).set_index("factor")
    out.attrs.update(num_permutations=int(num_permutations), clustered=groups is not None)
    return out.sort_values("ks", ascending=False, kind="stable", na_position="last")


# --------------------------------------------------------------------------------------
# PAWN on given data
# --------------------------------------------------------------------------------------
@dataclass
class PawnIndices:
    """PAWN indices (Pianosi & Wagener 2015) of one output on a given-data sample.

    ``table`` has one row per factor (ranked by ``PAWN``, largest first) with columns
    ``PAWN`` (median over the conditioning slides of the Kolmogorov-Smirnov distance,
    ``SALib.analyze.pawn``), ``PAWN_conf`` (half-width of the bootstrap percentile
    interval at ``conf_level``), ``minimum`` and ``maximum`` over the slides, and
    ``noise``: the ``conf_level`` quantile of the factor's index when it has no
    influence at this sample size (the outputs permuted ``num_permutations`` times).
    PAWN is never 0 on a finite sample, and an index at or below its ``noise`` is not
    distinguishable from no influence. ``noise`` and ``noise_median`` of the result
    pool the null over the factors.
    """

    output: str
    table: pd.DataFrame
    noise: float
    noise_median: float
    n_rows: int
    slides: int
    conf_level: float
    num_resamples: int
    num_permutations: int = 0
    clustered: bool = False
    notes: list[str] = field(default_factory=list)


def _slides_fit(slides: int) -> bool:
    """Whether ``SALib.analyze.pawn``'s slide edges, ``np.arange(0, 1 + 1/S, 1/S)``, are
    the ``S + 1`` quantiles of [0, 1]: for S = 6, 9, 21, 24, ... rounding puts one more
    edge past 1, and SALib's quantiles fail ("Quantiles must be in the range [0, 1]")."""
    edges = np.arange(0, 1 + 1 / slides, 1 / slides)
    return edges.size == slides + 1 and edges[-1] <= 1.0


def _pawn_slides(n_rows: int) -> int:
    """``n_rows // 15`` clipped to [3, 10], lowered to the next count whose slide edges
    :func:`_slides_fit`."""
    slides = int(min(10, max(3, n_rows // 15)))
    while not _slides_fit(slides):
        slides -= 1
    return slides


def pawn_medians(X: np.ndarray, y: np.ndarray, slides: int) -> np.ndarray:
    """The PAWN median KS distance of every column of ``X``, as ``SALib.analyze.pawn``
    computes it (quantile slides ``[q_s, q_{s+1})``, KS distance of the output in the
    slide against all of it), vectorised for the bootstrap."""
    X = np.asarray(X, dtype=float)
    y = np.asarray(y, dtype=float)
    ys = np.sort(y)
    n = ys.size
    step = 1 / slides
    seq = np.arange(0, 1 + step, step)
    f_all = np.searchsorted(ys, ys, side="right") / n
    out = np.full(X.shape[1], np.nan)
    for d in range(X.shape[1]):
        x = X[:, d]
        q = np.nanquantile(x, seq)
        stats = []
        for s in range(slides):
            sel = y[(x >= q[s]) & (x < q[s + 1])]
            if sel.size == 0:
                continue
            f_sel = np.searchsorted(np.sort(sel), ys, side="right") / sel.size
            stats.append(np.max(np.abs(f_sel - f_all)))
        if stats:
            out[d] = float(np.median(stats))
    return out


def analyze_pawn(
    X: Any,
    y: Any,
    names: Sequence[str] | None = None,
    *,
    subset: Any = None,
    clusters: Any = None,
    output: str = "y",
    slides: int | None = None,
    num_resamples: int = 100,
    num_permutations: int = 50,
    conf_level: float = 0.95,
    seed: int | None = 0,
) -> PawnIndices:
    """PAWN indices of ``y`` over the given sample ``X`` with bootstrap CIs and the
    index's noise level; any sample will do, e.g. only the working rows of a design.

    ``subset`` (boolean per row, default all) picks the rows analysed; rows with a
    non-finite output or factor value are dropped too (and counted in ``notes``).
    ``clusters`` (an id per row of the *whole* sample, equal-sized: the blocks of a
    Saltelli design, the trajectories of a Morris design) makes the bootstrap draw and
    the null permute whole clusters, with the ``subset`` label moving with its row's
    output, since rows of one block share coordinates and are not independent.
    ``slides`` (conditioning intervals per factor) defaults to ``n // 15`` clipped to
    [3, 10] (6 and 9 lowered to 5 and 8: :func:`_slides_fit`). The point estimates are
    ``SALib.analyze.pawn``'s medians.
    """
    from SALib.analyze import pawn as pawn_analyze

    X, names = _as_matrix(X, names)
    y = np.asarray(y, dtype=float).ravel()
    n_all = X.shape[0]
    if y.size != n_all:
        raise ValueError(f"X has {n_all} rows, y has {y.size}")
    if not 0 < conf_level < 1:
        raise ValueError(f"conf_level must be in (0, 1), got {conf_level!r}")
    for what, k, least in (("num_resamples", num_resamples, 2),
                           ("num_permutations", num_permutations, 1)):
        if isinstance(k, bool) or not isinstance(k, int) or k < least:
            raise ValueError(f"{what} must be an integer >= {least}, got {k!r}")
    sub = np.ones(n_all, dtype=bool) if subset is None else np.asarray(subset, bool).ravel()
    if sub.size != n_all:
        raise ValueError(f"subset has {sub.size} rows, X has {n_all}")
    groups = _clusters(clusters, n_all)
    finite_rows = np.isfinite(y) & np.all(np.isfinite(X), axis=1)
    use = sub & finite_rows
    notes = []
    if (sub & ~finite_rows).any():
        notes.append(f"{int((sub & ~finite_rows).sum())} rows with a non-finite value left out")
    n = int(use.sum())
    if n < 6:
        raise ValueError(f"PAWN needs at least 6 rows with finite values, got {n}")
    slides = _pawn_slides(n) if slides is None else int(slides)
    if slides < 2:
        raise ValueError(f"slides must be >= 2, got {slides!r}")
    if not _slides_fit(slides):
        raise ValueError(f"slides = {slides} is not allowed: SALib's PAWN slide edges round "
                         f"past 1 for it; choose {slides - 1} or {slides + 1}")
    D = len(names)
    index = pd.Index(names, name="factor")
    yu = y[use]
    if np.ptp(yu) <= np.finfo(float).eps * max(1.0, float(np.max(np.abs(yu)))):
        notes.append("output is constant over these rows: indices undefined (NaN)")
        nan = np.full(D, np.nan)
        table = pd.DataFrame({"PAWN": nan, "PAWN_conf": nan, "minimum": nan, "maximum": nan},
                             index=index)
        return PawnIndices(output, table, math.nan, math.nan, n, slides, conf_level,
                           num_resamples, num_permutations, groups is not None, notes)
    rng = np.random.default_rng(seed)
    problem = {"num_vars": D, "names": [f"f{i}" for i in range(D)], "bounds": [[0.0, 1.0]] * D}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        S = pawn_analyze.analyze(problem, X[use], yu, S=slides, print_to_console=False)
        boot = np.full((num_resamples, D), np.nan)
        for k in range(num_resamples):
            idx = _resampled(groups, n_all, rng)
            idx = idx[use[idx]]
            if idx.size >= slides:
                boot[k] = pawn_medians(X[idx], y[idx], slides)
        null = []
        for _ in range(num_permutations):
            perm = _permuted(groups, n_all, rng)
            yp, up = y[perm], sub[perm] & finite_rows[perm] & np.all(np.isfinite(X), axis=1)
            if up.sum() >= slides:
                null.append(pawn_medians(X[up], yp[up], slides))
    alpha = 100 * (1 - conf_level) / 2
    lo, hi = np.nanpercentile(boot, [alpha, 100 - alpha], axis=0)
    table = pd.DataFrame(
        {"PAWN": np.asarray(S["median"], float), "PAWN_conf": (hi - lo) / 2,
         "minimum": np.asarray(S["minimum"], float),
         "maximum": np.asarray(S["maximum"], float)},
        index=index,
    ).sort_values("PAWN", ascending=False, kind="stable", na_position="last")
    null = np.asarray(null, dtype=float).reshape(-1, D)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        table["noise"] = pd.Series(np.nanquantile(null, conf_level, axis=0) if len(null)
                                   else np.full(D, np.nan), index=index)
    pooled = null[np.isfinite(null)]
    noise = float(np.quantile(pooled, conf_level)) if pooled.size else math.nan
    noise_median = float(np.median(pooled)) if pooled.size else math.nan
    return PawnIndices(output, table, noise, noise_median, n, slides, conf_level,
                       num_resamples, num_permutations, groups is not None, notes)
