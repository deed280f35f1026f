"""The statistics of an uncertainty study: moments and quantiles with bootstrap CIs,
the empirical CDF with its band, exceedance and regime probabilities with Wilson
intervals, how many rows a probability needs, and which factor decides an exceedance.

Every estimate treats the rows as a random sample of the factors' joint distribution.
A scrambled Sobol' sample is one (each point is uniformly distributed, Owen 1997), and
its estimates of smooth quantities vary less than a plain Monte Carlo sample's, so the
intervals here, which are those of independent rows, are if anything conservative.

References
----------
* Wilson, E. B. (1927). Probable inference, the law of succession, and statistical
  inference. J. Am. Stat. Assoc. 22, 209-212.
* Dvoretzky, A., Kiefer, J., Wolfowitz, J. (1956); Massart, P. (1990): the simultaneous
  band ``sqrt(ln(2/alpha) / (2 n))`` of an empirical CDF.
* Efron, B., Tibshirani, R. (1993). An Introduction to the Bootstrap (percentile
  intervals).
* Owen, A. B. (1997). Scrambled net variance for integrals of smooth functions. Ann.
  Statist. 25, 1541-1562.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy import stats

from .distributions import UncertainSample
from .given_data import regime_sensitivity

__all__ = [
    "STATISTICS",
    "bootstrap_statistics",
    "wilson_interval",
    "dkw_halfwidth",
    "Exceedance",
    "exceedance",
    "rows_needed",
    "PROBABILITY_ABS_TOLERANCE",
    "PROBABILITY_REL_TOLERANCE",
    "category_probabilities",
    "exceedance_ranking",
    "option_distance",
    "conditional_at_nominal",
    "NOMINAL_BAND",
    "PERMUTATIONS",
]

#: The statistics of every output metric, in report order.
STATISTICS = ("mean", "sd", "q05", "q50", "q95")
#: A probability is converged when its CI half-width is within both of these (the
#: relative one only once a row exceeds).
PROBABILITY_ABS_TOLERANCE = 0.02
PROBABILITY_REL_TOLERANCE = 0.20
#: The conditional estimate at a factor's nominal value takes the rows whose
#: coordinate (the factor's CDF) lies within this of the nominal's: the 20 % of the
#: distribution around it.
NOMINAL_BAND = 0.10
#: Relabellings of the permutation test of :func:`exceedance_ranking`.
PERMUTATIONS = 999


def _statistic(sample: np.ndarray, name: str, axis: int = -1) -> np.ndarray:
    if name == "mean":
        return np.mean(sample, axis=axis)
    if name == "sd":
        return np.std(sample, axis=axis, ddof=1)
    return np.quantile(sample, int(name[1:]) / 100.0, axis=axis)


def bootstrap_statistics(values: np.ndarray, *, num_resamples: int, conf_level: float,
                         seed: int) -> pd.DataFrame:
    """Mean, sd and the 5/50/95 % quantiles of the finite ``values`` with percentile
    bootstrap intervals (``num_resamples`` resamples, seeded): a frame indexed by
    :data:`STATISTICS` with columns ``estimate``, ``low``, ``high``."""
    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x)]
    out = pd.DataFrame(index=list(STATISTICS), columns=["estimate", "low", "high"],
                       dtype=float)
    if x.size < 2:
        return out
    rng = np.random.default_rng(seed)
    resamples = x[rng.integers(0, x.size, (int(num_resamples), x.size))]
    alpha = 1.0 - conf_level
    for name in STATISTICS:
        boot = _statistic(resamples, name, axis=1)
        out.loc[name] = [float(_statistic(x, name)),
                         float(np.quantile(boot, alpha / 2)),
                         float(np.quantile(boot, 1 - alpha / 2))]
    return out


def wilson_interval(k: int, n: int, conf_level: float = 0.95) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion ``k / n`` (Wilson 1927)."""
    if n <= 0:
        return (math.nan, math.nan)
    z = float(stats.norm.ppf(0.5 + conf_level / 2))
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return (max(0.0, centre - half), min(1.0, centre + half))


def dkw_halfwidth(n: int, conf_level: float = 0.95) -> float:
    """The half-width of the simultaneous confidence band of an empirical CDF of ``n``
    values (Dvoretzky-Kiefer-Wolfowitz, Massart's constant)."""
    return math.sqrt(math.log(2.0 / (1.0 - conf_level)) / (2.0 * n)) if n > 0 else math.nan


def rows_needed(k: int, n: int, conf_level: float = 0.95) -> int | None:
    """The power of two of rows at which the probability ``k / n`` would be converged
    (:data:`PROBABILITY_ABS_TOLERANCE`, :data:`PROBABILITY_REL_TOLERANCE`), or None
    when it already is. The CI half-width shrinks as 1/sqrt(n)."""
    lo, hi = wilson_interval(k, n, conf_level)
    half = (hi - lo) / 2
    p = k / n
    target = PROBABILITY_ABS_TOLERANCE
    if k > 0:
        target = min(target, PROBABILITY_REL_TOLERANCE * p)
    if half <= target:
        return None
    needed = n * (half / target) ** 2
    return int(2 ** math.ceil(math.log2(needed)))


@dataclass(frozen=True)
class Exceedance:
    """The probability that a metric exceeds ``threshold``, over the rows that ran.

    ``low``/``high`` are its Wilson interval. ``bound_low``/``bound_high`` bound it
    over every row of the design when each failed row, and each row whose value is
    within its own measurement half-width of the threshold (a chaotic row's long-run
    mean), could go either way."""

    threshold: float
    exceeding: int
    ran: int
    total: int
    p: float
    low: float
    high: float
    undecided: int
    bound_low: float
    bound_high: float
    rows_needed: int | None

    @property
    def converged(self) -> bool:
        return self.rows_needed is None


def exceedance(values: np.ndarray, ci95: np.ndarray | None, threshold: float, *,
               conf_level: float = 0.95) -> Exceedance:
    """:class:`Exceedance` of ``values`` (one per design row, NaN for a failed row)
    over ``threshold``; ``ci95`` the rows' own 95 % half-widths (None: exact values)."""
    x = np.asarray(values, dtype=float)
    ran = np.isfinite(x)
    half = np.zeros_like(x) if ci95 is None else np.nan_to_num(np.asarray(ci95, float))
    k, n = int(np.sum(x[ran] > threshold)), int(ran.sum())
    lo, hi = wilson_interval(k, n, conf_level)
    surely = int(np.sum(ran & (x - half > threshold)))
    undecided = int(np.sum(ran & (np.abs(x - threshold) <= half))) + int(np.sum(~ran))
    total = x.size
    return Exceedance(threshold, k, n, total, k / n if n else math.nan, lo, hi, undecided,
                      surely / total, (surely + undecided) / total,
                      rows_needed(k, n, conf_level) if n else None)


def category_probabilities(labels: Sequence[str], conf_level: float = 0.95) -> pd.DataFrame:
    """The share of each label (a regime, an orbit kind) with its Wilson interval,
    most frequent first: columns ``rows``, ``p``, ``low``, ``high``."""
    series = pd.Series(list(labels), dtype=object).fillna("failed")
    counts = series.value_counts()
    n = int(counts.sum())
    records = []
    for label, k in counts.items():
        lo, hi = wilson_interval(int(k), n, conf_level)
        records.append({"label": label, "rows": int(k), "p": k / n, "low": lo, "high": hi})
    return pd.DataFrame(records).set_index("label") if records else pd.DataFrame()


def exceedance_ranking(sample: UncertainSample, event: np.ndarray, valid: np.ndarray, *,
                       num_permutations: int = PERMUTATIONS, seed: int = 0) -> pd.DataFrame:
    """Which factors decide the event (e.g. A(8) > 2.5 m/s²), over the rows that ran:
    for each factor the ``distance`` between its values over the exceeding rows and
    over the others, with its permutation ``p_value`` (``num_permutations``
    relabellings of the event, seeded), largest distance first. ``test`` says which:

    * ``KS``, for a factor with numbers (a continuous one, or discrete values): the
      two-sample Kolmogorov-Smirnov distance, the regional sensitivity of
      :func:`~hammerstudy.study.given_data.regime_sensitivity`;
    * ``options``, for a config group's options, which have no order: the total
      variation distance of the two option distributions, ½ Σ |P(o | event) -
      P(o | not)|. It is the largest KS distance over every order of the options (a
      KS distance is a difference of the shares of a set of options), so it does not
      depend on the order the study file lists them in, and equals the KS distance
      for two options."""
    names = [f.name for f in sample.factors]
    event, valid = np.asarray(event, bool), np.asarray(valid, bool)
    table = regime_sensitivity(sample.matrix(), event, names, valid=valid,
                               num_permutations=num_permutations, seed=seed)
    table = table.rename(columns={"ks": "distance"})
    table.insert(1, "test", "KS")
    for j, factor in enumerate(sample.factors):
        if factor.is_group:
            distance, p = option_distance(sample.codes[:, j], len(factor.options), event,
                                          valid, num_permutations=num_permutations,
                                          seed=seed + j)
            table.loc[factor.name, ["distance", "p_value", "test", "cvm"]] = \
                [distance, p, "options", math.nan]
            table.loc[factor.name, ["median_behavioural", "median_other"]] = math.nan
    return table.sort_values("distance", ascending=False, kind="stable",
                             na_position="last")


def option_distance(codes: np.ndarray, options: int, event: np.ndarray, valid: np.ndarray,
                    *, num_permutations: int = PERMUTATIONS, seed: int = 0
                    ) -> tuple[float, float]:
    """The total variation distance between the option shares (``codes``, 0 ..
    ``options`` - 1) of the event rows and of the other rows that ran, and its
    permutation p-value: the share of ``num_permutations`` relabellings of the event
    among those rows (seeded) at least as far apart, counting the observed one (NaN
    for both when either group is empty)."""
    ran = np.asarray(valid, bool)
    codes = np.asarray(codes)[ran].astype(int)
    labels = np.asarray(event, bool)[ran]
    if labels.all() or not labels.any():
        return math.nan, math.nan

    def distance(b: np.ndarray) -> float:
        a = np.bincount(codes[b], minlength=options) / b.sum()
        o = np.bincount(codes[~b], minlength=options) / (~b).sum()
        return 0.5 * float(np.abs(a - o).sum())

    observed = distance(labels)
    rng = np.random.default_rng(seed)
    null = np.array([distance(rng.permutation(labels)) for _ in range(int(num_permutations))])
    return observed, float((1 + np.sum(null >= observed - 1e-12)) / (1 + null.size))


def conditional_at_nominal(sample: UncertainSample, event: np.ndarray, valid: np.ndarray,
                           conf_level: float = 0.95) -> pd.DataFrame:
    """The event's probability if each factor sat at its nominal value, estimated from
    the rows near it (a conditional estimate, not a re-weighting): for a continuous
    factor the rows whose coordinate (the factor's CDF) lies within
    :data:`NOMINAL_BAND` of the nominal's (the band slid inside [0, 1] at an edge), for
    a discrete one the rows with the nominal option. Columns: ``nominal``, ``rows``,
    ``p``, ``low``, ``high`` and ``note`` (why there is no estimate)."""
    event = np.asarray(event, bool)
    valid = np.asarray(valid, bool)
    records = []
    for j, factor in enumerate(sample.factors):
        record = {"factor": factor.name, "nominal": factor.nominal, "rows": 0,
                  "p": math.nan, "low": math.nan, "high": math.nan, "note": ""}
        if factor.is_discrete:
            if factor.nominal not in factor.options:
                record["note"] = "the nominal is not one of its options"
                records.append(record)
                continue
            near = sample.rows_with_option(j, factor.nominal)
        else:
            centre = factor.nominal_coordinate()
            if not 0.0 < centre < 1.0:
                record["note"] = "the nominal lies outside the distribution"
                records.append(record)
                continue
            centre = min(max(centre, NOMINAL_BAND), 1.0 - NOMINAL_BAND)
            near = np.abs(sample.u[:, j] - centre) <= NOMINAL_BAND
        rows = near & valid
        k, n = int(np.sum(event[rows])), int(rows.sum())
        record.update(rows=n)
        if n:
            lo, hi = wilson_interval(k, n, conf_level)
            record.update(p=k / n, low=lo, high=hi)
        else:
            record["note"] = "no row near the nominal ran"
        records.append(record)
    return pd.DataFrame(records).set_index("factor")
