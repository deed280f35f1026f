"""Uncertain factors of ``study=uncertainty``: a probability distribution per parameter,
and the scrambled Sobol' sample that propagates them (``docs/studies.md``).

A factor of an uncertainty study file is a mapping with a ``distribution``::

    tool.mass_striker_kg: {distribution: normal, relative: true, sd: 0.01}   # 1 % of nominal
    tool.orifice_diameter_m: {distribution: truncnormal, mean: 4.0e-3, sd: 2e-5,
                              low: 3.94e-3, high: 4.06e-3}
    workpiece.elastic_stiffness_n_per_m: {distribution: lognormal, relative: true,
                                          sigma: 0.1}                        # median: nominal
    tool.speed_bpm: {distribution: triangular, low: 1750, mode: 1830, high: 1900}
    exposure.daily_hours: {distribution: uniform, low: 2, high: 6}
    hav: {distribution: discrete, options: {adewusi_6dof_p50: 0.5, adewusi_6dof_p75: 0.5}}
    tool.orifice_count: {distribution: discrete, values: {1: 0.1, 2: 0.9}}

========== =============================== ==============================================
name       parameters                      scipy.stats
========== =============================== ==============================================
normal     mean (default: nominal), sd     ``norm(loc=mean, scale=sd)``
lognormal  median (default: nominal),      ``lognorm(s=sigma, scale=median)``; sigma is the
           sigma                           standard deviation of ln x (dimensionless)
truncnormal mean (default: nominal), sd,   ``truncnorm`` of the normal, cut to [low, high]
           low, high
uniform    low, high                       ``uniform(loc=low, scale=high - low)``
triangular low, mode, high                 ``triang(c=(mode-low)/(high-low), ...)``
discrete   options {name: p} (a config     the option (or value) whose cumulative
           group) or values {x: p}         probability first exceeds u
========== =============================== ==============================================

``relative: true`` makes every value of the distribution (mean, median, sd, low, mode,
high; not lognormal's sigma) a multiple of the parameter's configured (nominal) value.

One coordinate of a scrambled Sobol' sequence (:class:`scipy.stats.qmc.Sobol`, seeded)
per factor is mapped through the factor's inverse CDF, so the sample is the same for a
seed whatever the number of workers, and each marginal is reproduced (balanced in
2^m points). Everything is checked before a row runs; each problem is one
``ValueError`` line naming the file and the factor.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import stats
from scipy.stats import qmc

__all__ = [
    "UncertainFactor",
    "DISTRIBUTIONS",
    "parse_uncertain_factor",
    "sample_uncertain",
    "UncertainSample",
    "TAIL_PROBABILITY",
]

#: The parameters each distribution takes (required ones first; see the module table).
DISTRIBUTIONS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "normal": (("sd",), ("mean",)),
    "lognormal": (("sigma",), ("median",)),
    "truncnormal": (("sd", "low", "high"), ("mean",)),
    "uniform": (("low", "high"), ()),
    "triangular": (("low", "mode", "high"), ()),
    "discrete": ((), ("options", "values")),
}
#: Values that scale with the nominal under ``relative: true``.
_SCALED = ("mean", "median", "sd", "low", "mode", "high")
#: An unbounded distribution must stay in its parameter's declared range up to this
#: tail probability (on either side): beyond it, no design of up to 2^20 rows is
#: likely to draw (a row there would fail, not run).
TAIL_PROBABILITY = 1e-7
#: The smallest distance of a sample coordinate from 0 and 1 (scipy's scrambled Sobol'
#: points are multiples of 2^-30, so 0 itself can come up, where a normal's ppf is -inf).
_U_EDGE = 2.0**-31


@dataclass(frozen=True)
class UncertainFactor:
    """One uncertain input: a dotted parameter key with a frozen ``scipy.stats``
    distribution, or a config group (``hav``) or parameter with discrete options.

    ``nominal`` is the configured value (or option) the study file's ``relative``
    values scale, and the point of the conditional estimates of the report."""

    name: str
    distribution: str
    params: dict[str, float]
    nominal: Any
    #: a frozen ``scipy.stats`` distribution (continuous factors)
    frozen: Any = None
    #: discrete factors: the options (names, or values) and their probabilities
    options: tuple = ()
    probabilities: tuple[float, ...] = ()
    #: whether the factor chooses a config group's option (``hav``), not a value
    is_group: bool = False
    text: str = field(default="", compare=False)

    @property
    def is_discrete(self) -> bool:
        return self.distribution == "discrete"

    def value(self, u: np.ndarray) -> np.ndarray:
        """Unit-interval coordinates → values (options for a discrete factor): the
        inverse CDF."""
        u = np.clip(np.asarray(u, dtype=float), _U_EDGE, 1.0 - _U_EDGE)
        if self.is_discrete:
            return np.asarray(self.options, dtype=object)[self.option_index(u)]
        return np.asarray(self.frozen.ppf(u), dtype=float)

    def option_index(self, u: np.ndarray) -> np.ndarray:
        """The index of the option each coordinate draws (discrete factors)."""
        cumulative = np.cumsum(self.probabilities)
        cumulative[-1] = 1.0
        return np.minimum(np.searchsorted(cumulative, u, side="right"),
                          len(self.options) - 1)

    def nominal_coordinate(self) -> float:
        """The CDF at the nominal value (NaN for a discrete factor)."""
        if self.is_discrete:
            return math.nan
        return float(self.frozen.cdf(float(self.nominal)))

    def describe(self) -> str:
        """``normal(mean 0.2, sd 0.002)``: the distribution with its absolute values."""
        if self.is_discrete:
            return "discrete(" + ", ".join(f"{o}: {p:g}" for o, p in
                                           zip(self.options, self.probabilities,
                                               strict=True)) + ")"
        return f"{self.distribution}(" + ", ".join(
            f"{k} {v:.6g}" for k, v in self.params.items()) + ")"


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"{where} = {value!r} is not a number")
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{where} = {value!r} is not a finite number")
    return value


def _probabilities(mapping: Any, where: str) -> tuple[tuple, tuple[float, ...]]:
    if not isinstance(mapping, Mapping) or not mapping:
        raise ValueError(f"{where} must be a mapping of each option to its probability, "
                         "e.g. {a: 0.5, b: 0.5}")
    probabilities = []
    for option, p in mapping.items():
        p = _number(p, f"{where}.{option}")
        if not 0.0 <= p <= 1.0:
            raise ValueError(f"{where}.{option} = {p:g} is not a probability: must be in "
                             "[0, 1]")
        probabilities.append(p)
    total = math.fsum(probabilities)
    if not math.isclose(total, 1.0, rel_tol=0.0, abs_tol=1e-9):
        raise ValueError(f"{where}: the probabilities sum to {total:.12g}, not 1: make "
                         "them add up to 1")
    return tuple(mapping), tuple(probabilities)


def parse_uncertain_factor(name: str, body: Any, *, nominal: Any, is_group: bool,
                           where: str) -> UncertainFactor:
    """The factor ``name`` of a study file from its mapping ``body``.

    ``nominal`` is the configured value (the option, for a group), ``is_group`` whether
    ``name`` is a config group. Raises a one-line ``ValueError`` naming
    ``where.factors.<name>`` for an unknown distribution or field, a missing or
    non-positive parameter, bounds out of order, or probabilities that do not sum to 1.
    (The parameter's declared range and a group's option names are checked by the
    caller, which knows the model.)"""
    place = f"{where}: factors.{name}"
    if isinstance(body, Sequence) and not isinstance(body, str):
        raise ValueError(f"{place} = {list(body)!r}: study=uncertainty needs a "
                         "distribution, not a range: e.g. {distribution: uniform, low: "
                         f"{body[0] if body else 'L'}, high: {body[-1] if body else 'H'}}}")
    if not isinstance(body, Mapping) or "distribution" not in body:
        raise ValueError(f"{place}: give its distribution, e.g. {{distribution: normal, "
                         f"relative: true, sd: 0.01}} (one of {', '.join(DISTRIBUTIONS)})")
    kind = body["distribution"]
    if kind not in DISTRIBUTIONS:
        raise ValueError(f"{place}.distribution = {kind!r} is not known: one of "
                         f"{', '.join(DISTRIBUTIONS)}")
    required, optional = DISTRIBUTIONS[kind]
    allowed = {"distribution", "relative", *required, *optional}
    unknown = sorted(set(body) - allowed, key=str)
    if unknown:
        raise ValueError(f"{place}: {kind} takes no {', '.join(map(str, unknown))}; it takes "
                         f"{', '.join(sorted(allowed - {'distribution'}))}")
    relative = body.get("relative", False)
    if not isinstance(relative, bool):
        raise ValueError(f"{place}.relative = {relative!r} is not allowed: must be true or "
                         "false")
    if kind == "discrete":
        return _discrete(name, body, nominal=nominal, is_group=is_group, place=place,
                         relative=relative)
    if is_group:
        raise ValueError(f"{place}: {name} is a config group: it takes {{distribution: "
                         "discrete, options: {NAME: p, ...}}, not a " + kind)
    missing = [p for p in required if p not in body]
    if missing:
        raise ValueError(f"{place}: {kind} needs {', '.join(missing)} (it takes "
                         f"{', '.join((*required, *optional))})")
    scale = float(nominal) if relative else 1.0
    params: dict[str, float] = {}
    for key in (*optional, *required):
        if key in body:
            value = _number(body[key], f"{place}.{key}")
        elif key in ("mean", "median"):
            value = 1.0 if relative else float(nominal)
        else:
            continue
        params[key] = value * scale if key in _SCALED else value
    for key in ("sd", "sigma"):
        if key in params and not params[key] > 0.0:
            raise ValueError(f"{place}.{key} = {body[key]!r} is not allowed: must be > 0")
    if "median" in params and not params["median"] > 0.0:
        raise ValueError(f"{place}.median = {params['median']:g} is not allowed: a "
                         "lognormal's median must be > 0")
    if "low" in params and not params["low"] < params["high"]:
        raise ValueError(f"{place}: low ({params['low']:g}) must be < high "
                         f"({params['high']:g})")
    if kind == "triangular" and not params["low"] <= params["mode"] <= params["high"]:
        raise ValueError(f"{place}.mode = {params['mode']:g} must lie in [low, high] = "
                         f"[{params['low']:g}, {params['high']:g}]")
    return UncertainFactor(name, kind, params, nominal, frozen=_frozen(kind, params),
                           text=repr(dict(body)))


def _discrete(name: str, body: Mapping, *, nominal: Any, is_group: bool, place: str,
              relative: bool) -> UncertainFactor:
    key = "options" if is_group else "values"
    other = "values" if is_group else "options"
    if other in body:
        what = ("a config group: its options are option names, {options: {NAME: p}}"
                if is_group else "a parameter: its choices are numbers, {values: {X: p}}")
        raise ValueError(f"{place}: {name} is {what}")
    if key not in body:
        raise ValueError(f"{place}: discrete needs {key}: {{...: probability}}")
    if relative:
        raise ValueError(f"{place}: relative does not apply to a discrete factor: give its "
                         f"{key} as they are")
    options, probabilities = _probabilities(body[key], f"{place}.{key}")
    if not is_group:
        options = tuple(_number(v, f"{place}.{key} entry") for v in options)
    elif not all(isinstance(o, str) for o in options):
        raise ValueError(f"{place}.options: option names must be text, got "
                         f"{[o for o in options if not isinstance(o, str)][0]!r}")
    return UncertainFactor(name, "discrete", {}, nominal, options=options,
                           probabilities=probabilities, is_group=is_group,
                           text=repr(dict(body)))


def _frozen(kind: str, p: Mapping[str, float]):
    if kind == "normal":
        return stats.norm(loc=p["mean"], scale=p["sd"])
    if kind == "lognormal":
        return stats.lognorm(s=p["sigma"], scale=p["median"])
    if kind == "truncnormal":
        a, b = (p["low"] - p["mean"]) / p["sd"], (p["high"] - p["mean"]) / p["sd"]
        return stats.truncnorm(a, b, loc=p["mean"], scale=p["sd"])
    if kind == "uniform":
        return stats.uniform(loc=p["low"], scale=p["high"] - p["low"])
    if kind == "triangular":
        width = p["high"] - p["low"]
        return stats.triang((p["mode"] - p["low"]) / width, loc=p["low"], scale=width)
    raise ValueError(f"distribution {kind!r} is not continuous")  # pragma: no cover


def support(factor: UncertainFactor) -> tuple[float, float]:
    """The values a continuous factor can take, up to :data:`TAIL_PROBABILITY` in each
    tail (its bounds, for a bounded distribution); a discrete factor's extreme values."""
    if factor.is_discrete:
        return (min(factor.options), max(factor.options))
    lo, hi = factor.frozen.ppf([TAIL_PROBABILITY, 1.0 - TAIL_PROBABILITY])
    if factor.distribution in ("truncnormal", "uniform", "triangular"):
        lo, hi = factor.params["low"], factor.params["high"]
    return float(lo), float(hi)


@dataclass(frozen=True)
class UncertainSample:
    """A sample of the uncertain factors: the unit-cube coordinates ``u`` (rows ×
    factors), the rows (``{factor: value or option}``), and the index of each discrete
    factor's option (``codes``, rows × factors, NaN for continuous factors)."""

    factors: tuple[UncertainFactor, ...]
    u: np.ndarray
    rows: list[dict[str, Any]]
    codes: np.ndarray

    def rows_with_option(self, j: int, option: Any) -> np.ndarray:
        """Which rows draw ``option`` of the discrete factor ``j``."""
        return self.codes[:, j] == self.factors[j].options.index(option)

    def matrix(self) -> np.ndarray:
        """The sample as numbers (rows × factors): values, and option indices for the
        discrete factors of config groups."""
        out = np.empty(self.u.shape)
        for j, factor in enumerate(self.factors):
            if factor.is_group:
                out[:, j] = self.codes[:, j]
            else:
                out[:, j] = [float(row[factor.name]) for row in self.rows]
        return out


def sobol_unit_sample(dimensions: int, n: int, seed: int) -> np.ndarray:
    """``n`` (a power of two) points of a scrambled Sobol' sequence in ``dimensions``
    (Owen scrambling, seeded): the same points for the same seed."""
    if n < 1 or n & (n - 1):
        raise ValueError(f"study.n = {n} is not a power of two (a Sobol' sample is "
                         "balanced only in 2^m points)")
    return qmc.Sobol(dimensions, scramble=True, rng=np.random.default_rng(seed)
                     ).random_base2(int(math.log2(n)))


def sample_uncertain(factors: Sequence[UncertainFactor], n: int, seed: int) -> UncertainSample:
    """``n`` rows (a power of two) of the factors' joint distribution (independent
    marginals) from a scrambled Sobol' sample seeded by ``seed``."""
    factors = tuple(factors)
    u = sobol_unit_sample(len(factors), n, seed)
    codes = np.full(u.shape, np.nan)
    columns = []
    for j, factor in enumerate(factors):
        uj = np.clip(u[:, j], _U_EDGE, 1.0 - _U_EDGE)
        if factor.is_discrete:
            codes[:, j] = factor.option_index(uj)
        columns.append(factor.value(uj))
    rows = [{factor.name: _plain(columns[j][i]) for j, factor in enumerate(factors)}
            for i in range(u.shape[0])]
    return UncertainSample(factors, u, rows, codes)


def _plain(value: Any) -> Any:
    """A sample value as a plain Python float or str (numpy scalars do not go into
    overrides or records as they are)."""
    if isinstance(value, str):
        return value
    return float(value)
