"""Breakdowns of a study's rows by factor, and the interactions they show.

A marginal statistic averages an effect over everything else, and an effect that
reverses with another factor averages away: an anti-vibration glove that lowers A(8)
at one push force and raises it at another can look as if it did nothing. So the
uncertainty and comparison reports break their rows down:

* every discrete factor (a config group's options, a parameter's discrete values)
  gets, per option, its rows' mean with Student's t interval and
  P(metric > each threshold) with its Wilson interval (:func:`option_breakdown`);
* every *effect* — of a variant against another (paired: the same samples under
  both, :mod:`.comparison_analysis`), or of a discrete factor's option against its
  reference option (unpaired: different rows) — is estimated within each stratum of
  every other factor: a discrete factor's options, the variants, and the two halves of
  a continuous factor's distribution (the samples below and above its median, which a
  scrambled Sobol' sample splits evenly) (:func:`interactions`);
* an effect *reverses* when its interval lies above 0 in one stratum and below 0 in
  another (:attr:`Interaction.reverses`); the report says so in words. Requiring both
  intervals to exclude 0 keeps the sentence from an additive effect whose point
  estimates straddle 0 by chance: with the effect of one sign, an interval on the
  other side happens in at most ``(1 - conf_level) / 2`` of the strata.

Everything takes each variant's values as one array per sample, in sample order (NaN
for a sample that did not run), with one variant for an uncertainty study.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from .comparison_analysis import (
    Difference,
    independent_proportion_difference,
    mean_interval,
    paired_mean_difference,
    paired_proportion_difference,
    unpaired_mean_difference,
)
from .distributions import UncertainSample
from .uncertainty_analysis import wilson_interval

__all__ = [
    "Split",
    "Statistic",
    "Interaction",
    "VARIANT",
    "LOWER_HALF",
    "UPPER_HALF",
    "splits_of",
    "option_breakdown",
    "interactions",
    "effect",
]

#: The name of the split by variant (a comparison study's variants as a factor).
VARIANT = "variant"
#: The strata of a continuous factor: its samples below and at or above its median.
LOWER_HALF, UPPER_HALF = "lower half", "upper half"


@dataclass(frozen=True)
class Split:
    """How one factor splits the samples: ``levels`` in order, ``codes`` each sample's
    level index. A discrete factor's levels are its options (``options`` as drawn:
    names, or numbers), its ``reference`` the option the others are compared with
    (the configured one when it is an option, else the first); a continuous factor's
    are :data:`LOWER_HALF` and :data:`UPPER_HALF`, split at ``median`` (its
    distribution's)."""

    name: str
    levels: tuple[str, ...]
    codes: np.ndarray
    discrete: bool
    options: tuple = ()
    reference: int = 0
    median: float = math.nan
    #: whether the factor chooses a config group's option (``hav``)
    group: bool = False

    def mask(self, level: int) -> np.ndarray:
        return self.codes == level


def _option_text(option) -> str:
    return option if isinstance(option, str) else f"{float(option):g}"


def splits_of(sample: UncertainSample) -> list[Split]:
    """A :class:`Split` per factor of ``sample``, in the factors' order."""
    out = []
    for j, factor in enumerate(sample.factors):
        if factor.is_discrete:
            options = tuple(factor.options)
            reference = options.index(factor.nominal) if factor.nominal in options else 0
            out.append(Split(factor.name, tuple(_option_text(o) for o in options),
                             sample.codes[:, j].astype(int), True, options, reference,
                             group=factor.is_group))
        else:
            median = float(factor.frozen.ppf(0.5))
            out.append(Split(factor.name, (LOWER_HALF, UPPER_HALF),
                             (sample.u[:, j] >= 0.5).astype(int), False, median=median))
    return out


@dataclass(frozen=True)
class Statistic:
    """What an effect is measured on: the mean of ``metric``, or with ``threshold`` the
    probability that it exceeds that value."""

    metric: str
    threshold: float | None = None

    @property
    def is_probability(self) -> bool:
        return self.threshold is not None


def effect(statistic: Statistic, reference: np.ndarray, other: np.ndarray, *, paired: bool,
           conf_level: float) -> Difference:
    """``other``'s statistic minus ``reference``'s with its interval: paired (one value
    per sample in each, the same samples) or unpaired (each its own rows)."""
    if statistic.is_probability:
        how = paired_proportion_difference if paired else independent_proportion_difference
        return how(reference, other, statistic.threshold, conf_level)
    how = paired_mean_difference if paired else unpaired_mean_difference
    return how(reference, other, conf_level)


def option_breakdown(values: Mapping[str, np.ndarray], splits: Sequence[Split],
                     thresholds: Sequence[float], conf_level: float = 0.95) -> pd.DataFrame:
    """Per discrete factor, per option and per variant (the keys of ``values``, each
    an array over the samples): ``rows`` that ran, ``mean`` with ``mean_low`` /
    ``mean_high`` (Student's t), and per threshold ``t``: ``exceeding_<t>``, ``p_<t>``,
    ``low_<t>``, ``high_<t>`` (Wilson)."""
    records = []
    for split in splits:
        if not split.discrete:
            continue
        for level, option in enumerate(split.levels):
            mask = split.mask(level)
            for variant, x in values.items():
                x = np.asarray(x, dtype=float)[mask]
                ran = x[np.isfinite(x)]
                mean, low, high, n = mean_interval(ran, conf_level)
                record = {"factor": split.name, "option": option, "variant": variant,
                          "reference": level == split.reference, "rows": n,
                          "mean": mean, "mean_low": low, "mean_high": high}
                for t in thresholds:
                    k = int(np.sum(ran > t))
                    lo, hi = wilson_interval(k, n, conf_level)
                    record.update({f"exceeding_{t:g}": k, f"p_{t:g}": k / n if n else math.nan,
                                   f"low_{t:g}": lo, f"high_{t:g}": hi})
                records.append(record)
    return pd.DataFrame(records)


@dataclass(frozen=True)
class Interaction:
    """One effect, within each stratum of another factor: ``option`` against
    ``reference`` of ``treatment`` (a factor's name, or :data:`VARIANT`) on
    ``statistic``, in every level of ``across`` (a factor's name, or :data:`VARIANT`),
    among the rows of variant ``within`` (None: a paired effect of variants, or an
    uncertainty study's only variant), and over all those rows (``overall``)."""

    treatment: str
    reference: str
    option: str
    across: str
    statistic: Statistic
    paired: bool
    strata: tuple[tuple[str, Difference], ...]
    overall: Difference
    within: str | None = None

    @property
    def reverses(self) -> bool:
        """Whether the effect's interval lies above 0 in one stratum and below 0 in
        another."""
        signs = {d.sign for _, d in self.strata}
        return 1 in signs and -1 in signs

    def record(self) -> list[dict]:
        """One flat record per stratum (for a CSV)."""
        base = {"treatment": self.treatment, "reference": self.reference,
                "option": self.option, "within": self.within or "", "across": self.across,
                "metric": self.statistic.metric,
                "statistic": ("mean" if self.statistic.threshold is None
                              else f"P(> {self.statistic.threshold:g})"),
                "paired": self.paired, "reverses": self.reverses,
                "overall": self.overall.estimate, "overall_low": self.overall.low,
                "overall_high": self.overall.high}
        return [{**base, "level": level, "rows": d.rows, "reference_value": d.reference,
                 "option_value": d.other, "effect": d.estimate, "low": d.low,
                 "high": d.high} for level, d in self.strata]


def interactions(values: Mapping[str, Mapping[str, np.ndarray]], splits: Sequence[Split],
                 statistics: Sequence[Statistic], conf_level: float = 0.95
                 ) -> list[Interaction]:
    """Every effect within the strata of every other factor (module docstring).

    ``values`` maps each metric of ``statistics`` to ``{variant: array over the
    samples}`` (the variants in their order; one for an uncertainty study). The effects:
    each later variant against each earlier one (paired), across every factor's
    levels; each discrete factor's option against its reference option (unpaired),
    within each variant, across every other factor's levels and, with two variants or
    more, across the variants."""
    out: list[Interaction] = []
    for statistic in statistics:
        by_variant = {v: np.asarray(x, dtype=float)
                      for v, x in values[statistic.metric].items()}
        variants = list(by_variant)
        for i, j in itertools.combinations(range(len(variants)), 2):
            ref, other = by_variant[variants[i]], by_variant[variants[j]]
            for split in splits:
                strata = tuple(
                    (level, effect(statistic, ref[split.mask(k)], other[split.mask(k)],
                                   paired=True, conf_level=conf_level))
                    for k, level in enumerate(split.levels))
                out.append(Interaction(VARIANT, variants[i], variants[j], split.name,
                                       statistic, True, strata,
                                       effect(statistic, ref, other, paired=True,
                                              conf_level=conf_level)))
        for treatment in splits:
            if not treatment.discrete:
                continue
            r = treatment.reference
            for k in range(len(treatment.levels)):
                if k == r:
                    continue
                out += _option_effects(treatment, r, k, by_variant, splits, statistic,
                                       conf_level)
    return out


def _option_effects(treatment: Split, r: int, k: int, by_variant: Mapping[str, np.ndarray],
                    splits: Sequence[Split], statistic: Statistic, conf_level: float
                    ) -> list[Interaction]:
    """The effect of option ``k`` of ``treatment`` against option ``r``, unpaired."""
    def diff(x: np.ndarray, where: np.ndarray) -> Difference:
        return effect(statistic, x[where & treatment.mask(r)], x[where & treatment.mask(k)],
                      paired=False, conf_level=conf_level)

    everywhere = np.ones(treatment.codes.shape, dtype=bool)
    name_r, name_k = treatment.levels[r], treatment.levels[k]
    variants = list(by_variant)
    within = (lambda v: v) if len(variants) > 1 else (lambda v: None)
    out = []
    for variant, x in by_variant.items():
        for split in splits:
            if split.name == treatment.name:
                continue
            strata = tuple((level, diff(x, split.mask(m))) for m, level in
                           enumerate(split.levels))
            out.append(Interaction(treatment.name, name_r, name_k, split.name, statistic,
                                   False, strata, diff(x, everywhere), within(variant)))
    if len(variants) > 1:
        strata = tuple((v, diff(by_variant[v], everywhere)) for v in variants)
        # the variants share their samples: no interval treats the pooled rows as
        # independent, so the overall is the effect averaged over the variants, alone
        estimates = [d.estimate for _, d in strata]
        overall = Difference(float(np.mean(estimates)), math.nan, math.nan,
                             sum(d.rows for _, d in strata), math.nan, math.nan, conf_level,
                             False)
        out.append(Interaction(treatment.name, name_r, name_k, VARIANT, statistic, False,
                               strata, overall))
    return out
