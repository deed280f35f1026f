"""Experimental designs over model factors: full-factorial grids, Sobol'/Saltelli
samples for variance-based sensitivity analysis, and Morris screening trajectories.

A *factor* is a dotted configuration key (``"tool.orifice_diameter_m"``) with a range.
Each design returns *rows*: one ``{factor name: value}`` dict per model run, in a
deterministic order, which :func:`row_overrides` turns into Hydra override strings.
This module knows nothing about Hydra or the model; it only builds the rows.

Sampling schemes
----------------
* :func:`grid_design` — full factorial, last factor varying fastest.
* :func:`sobol_design` — the Saltelli (2002) cross-sampling of a scrambled Sobol'
  (2001) sequence, ``N (D + 2)`` rows (``N (2D + 2)`` with second-order indices),
  analysed with the Saltelli et al. (2010) / Jansen (1999) estimators in
  :mod:`hammerstudy.study.sensitivity`. Drawn with :func:`SALib.sample.sobol.sample`
  (the successor of the deprecated ``SALib.sample.saltelli``).
* :func:`sobol_points_design` — ``N`` points of a scrambled Sobol' sequence, the
  rows of a surrogate's fit (``study.estimator=pce``:
  :mod:`hammerstudy.study.chaos_sobol`).
* :func:`morris_design` — Morris (1991) one-at-a-time elementary-effect trajectories,
  ``r (D + 1)`` rows, for cheap screening before a Sobol' study.

Log-scaled factors are sampled uniformly in ``log10`` of the value (log-uniform), so
the SALib ``problem`` and the ``samples`` array live in that transformed space while
the rows carry the physical values. Sobol' indices are a property of the input
distribution, so they are the same whichever way the factor is labelled.

References
----------
* Morris, M. D. (1991). Factorial sampling plans for preliminary computational
  experiments. Technometrics 33(2), 161-174.
* Sobol', I. M. (2001). Global sensitivity indices for nonlinear mathematical models
  and their Monte Carlo estimates. Math. Comput. Simul. 55, 271-280.
* Saltelli, A. (2002). Making best use of model evaluations to compute sensitivity
  indices. Comput. Phys. Commun. 145, 280-297.
* Saltelli, A., Annoni, P., Azzini, I., Campolongo, F., Ratto, M., Tarantola, S.
  (2010). Variance based sensitivity analysis of model output. Design and estimator
  for the total sensitivity index. Comput. Phys. Commun. 181, 259-270.
* Jansen, M. J. W. (1999). Analysis of variance designs for model output. Comput.
  Phys. Commun. 117, 35-43.
"""

from __future__ import annotations

import itertools
import math
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

__all__ = [
    "Factor",
    "factors_from_spec",
    "problem_from_factors",
    "grid_design",
    "sobol_design",
    "sobol_points_design",
    "morris_design",
    "samples_to_rows",
    "row_overrides",
    "sobol_block_size",
    "check_power_of_two",
    "check_design_size",
    "MAX_DESIGN_ROWS",
]

Scale = Literal["linear", "log"]

_KEY = re.compile(r"^[A-Za-z_]\w*(\.[A-Za-z_]\w*)*$")


@dataclass(frozen=True)
class Factor:
    """One varied model input: a dotted config key and its range ``[low, high]``.

    ``scale="log"`` spaces grid levels geometrically and samples log-uniformly
    (requires ``low > 0``). Validation errors are one-line ``ValueError``s naming
    the factor and field.
    """

    name: str
    low: float
    high: float
    scale: Scale = "linear"

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not _KEY.match(self.name):
            raise ValueError(
                f"factor name {self.name!r} is not a dotted config key like "
                "'tool.orifice_diameter_m'"
            )
        for field in ("low", "high"):
            value = getattr(self, field)
            if isinstance(value, bool) or not isinstance(value, int | float | np.number):
                raise ValueError(f"factor {self.name!r}: {field} must be a number, got {value!r}")
            value = float(value)
            if not math.isfinite(value):
                raise ValueError(f"factor {self.name!r}: {field} must be finite, got {value!r}")
            object.__setattr__(self, field, value)
        if not self.low < self.high:
            raise ValueError(
                f"factor {self.name!r}: low ({self.low!r}) must be < high ({self.high!r})"
            )
        if self.scale not in ("linear", "log"):
            raise ValueError(
                f"factor {self.name!r}: scale must be 'linear' or 'log', got {self.scale!r}"
            )
        if self.scale == "log" and self.low <= 0.0:
            raise ValueError(
                f"factor {self.name!r}: scale 'log' needs low > 0, got low={self.low!r}"
            )

    # -- transformed (sampling) space -------------------------------------------------
    @property
    def bounds(self) -> tuple[float, float]:
        """Bounds in sampling space (``log10`` of the value for log factors)."""
        if self.scale == "log":
            return (math.log10(self.low), math.log10(self.high))
        return (self.low, self.high)

    def to_value(self, u: np.ndarray | float) -> np.ndarray | float:
        """Sampling-space coordinate(s) → physical value(s)."""
        if self.scale == "log":
            return np.power(10.0, u)
        return u

    def levels(self, n: int) -> np.ndarray:
        """``n`` grid levels from ``low`` to ``high`` inclusive (geometric for log)."""
        if n == 1:
            # A single level: the centre of the range (geometric centre for log).
            return np.array([float(self.to_value(0.5 * sum(self.bounds)))])
        if self.scale == "log":
            return np.geomspace(self.low, self.high, n)
        return np.linspace(self.low, self.high, n)


def _check_factors(factors: Sequence[Factor]) -> list[Factor]:
    factors = list(factors)
    if not factors:
        raise ValueError("factors: a design needs at least one factor")
    for i, f in enumerate(factors):
        if not isinstance(f, Factor):
            raise ValueError(f"factors[{i}]: expected a Factor, got {type(f).__name__}")
    seen: set[str] = set()
    for f in factors:
        if f.name in seen:
            raise ValueError(f"factors: duplicate factor name {f.name!r}")
        seen.add(f.name)
    return factors


def factors_from_spec(spec: Mapping[str, Any] | Sequence[Mapping[str, Any]]) -> list[Factor]:
    """Factors from a plain (already YAML-loaded) study-file section.

    Accepts either a list of ``{name, low, high[, scale]}`` mappings or a mapping
    ``{name: {low, high[, scale]}}`` / ``{name: [low, high]}``. Errors are one line
    and name the offending entry, e.g. ``factors[1] ('tool.x').low: ...``.
    """
    entries: list[tuple[str, Any, Any]] = []  # (label, name, body)
    if isinstance(spec, Mapping):
        for name, body in spec.items():
            entries.append((f"factors.{name}", name, body))
    elif isinstance(spec, Sequence) and not isinstance(spec, str | bytes):
        for i, body in enumerate(spec):
            name = body.get("name") if isinstance(body, Mapping) else None
            entries.append((f"factors[{i}]", name, body))
    else:
        raise ValueError(f"factors: expected a list or mapping, got {type(spec).__name__}")

    factors = []
    for label, name, body in entries:
        if isinstance(body, Sequence) and not isinstance(body, str | bytes):
            if len(body) != 2:
                raise ValueError(f"{label}: expected [low, high], got {list(body)!r}")
            body = {"low": body[0], "high": body[1]}
        if not isinstance(body, Mapping):
            raise ValueError(f"{label}: expected a mapping with low/high, got {body!r}")
        unknown = set(body) - {"name", "low", "high", "scale"}
        if unknown:
            raise ValueError(f"{label}: unknown field(s) {sorted(unknown)}")
        for key in ("low", "high"):
            if key not in body:
                raise ValueError(f"{label}.{key}: missing")
        try:
            factors.append(Factor(name, body["low"], body["high"], body.get("scale", "linear")))
        except ValueError as exc:
            raise ValueError(f"{label}: {exc}") from None
    return _check_factors(factors)


def problem_from_factors(factors: Sequence[Factor]) -> dict[str, Any]:
    """The SALib problem dict (bounds in sampling space, see :attr:`Factor.bounds`)."""
    factors = _check_factors(factors)
    return {
        "num_vars": len(factors),
        "names": [f.name for f in factors],
        "bounds": [list(f.bounds) for f in factors],
        "scales": [f.scale for f in factors],
    }


def samples_to_rows(factors: Sequence[Factor], samples: np.ndarray) -> list[dict[str, float]]:
    """Sampling-space matrix (one row per run) → physical ``{name: value}`` rows."""
    factors = _check_factors(factors)
    samples = np.asarray(samples, dtype=float)
    cols = [np.asarray(f.to_value(samples[:, j]), dtype=float) for j, f in enumerate(factors)]
    values = np.column_stack(cols)
    names = [f.name for f in factors]
    return [dict(zip(names, map(float, r), strict=True)) for r in values]


def grid_design(
    factors: Sequence[Factor], levels: int | Mapping[str, int]
) -> list[dict[str, float]]:
    """Full-factorial grid; the first factor varies slowest, the last fastest.

    ``levels`` is one count for every factor or a ``{name: count}`` mapping (every
    factor must appear). Levels span ``[low, high]`` inclusive (geometric for log
    factors); a count of 1 takes the centre of the range.
    """
    factors = _check_factors(factors)
    if isinstance(levels, Mapping):
        unknown = set(levels) - {f.name for f in factors}
        if unknown:
            raise ValueError(f"levels: unknown factor(s) {sorted(unknown)}")
        missing = [f.name for f in factors if f.name not in levels]
        if missing:
            raise ValueError(f"levels: no level count for factor(s) {missing}")
        counts = [levels[f.name] for f in factors]
    else:
        counts = [levels] * len(factors)
    for f, n in zip(factors, counts, strict=True):
        if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
            raise ValueError(f"levels[{f.name!r}]: must be an integer >= 1, got {n!r}")
    check_design_size(math.prod(int(n) for n in counts),
                      f"a grid of {' x '.join(str(int(n)) for n in counts)} levels")
    axes = [[float(v) for v in f.levels(int(n))] for f, n in zip(factors, counts, strict=True)]
    names = [f.name for f in factors]
    return [dict(zip(names, combo, strict=True)) for combo in itertools.product(*axes)]


#: The most rows a design may have (each row is held in memory as a dict).
MAX_DESIGN_ROWS = 1_000_000


def check_design_size(rows: int, what: str) -> None:
    """A one-line ValueError when ``rows`` exceeds :data:`MAX_DESIGN_ROWS`."""
    if rows > MAX_DESIGN_ROWS:
        raise ValueError(f"{what} gives {rows:,} runs; a design holds at most "
                         f"{MAX_DESIGN_ROWS:,}: use fewer levels or samples")


def check_power_of_two(n: Any, field: str = "n") -> int:
    """``n`` as an int if it is a power of two ≥ 2, else a one-line ``ValueError``."""
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 2 or (n & (n - 1)):
        raise ValueError(
            f"{field} must be a power of two >= 2 (e.g. 64, 128, 256, 512, 1024, 2048), got {n!r}"
        )
    return int(n)


def sobol_block_size(num_vars: int, calc_second_order: bool) -> int:
    """Rows per base sample in the Saltelli scheme: ``2D + 2`` or ``D + 2``."""
    return 2 * num_vars + 2 if calc_second_order else num_vars + 2


def sobol_design(
    factors: Sequence[Factor],
    n: int,
    seed: int,
    calc_second_order: bool = True,
) -> tuple[dict[str, Any], np.ndarray, list[dict[str, float]]]:
    """Saltelli (2002) cross-sampled scrambled Sobol' (2001) design.

    ``n`` base samples (a power of two, so the Sobol' points stay balanced) give
    ``n (D + 2)`` rows, or ``n (2D + 2)`` with ``calc_second_order``. Row ``k`` belongs
    to base sample ``k // block`` (see :func:`sobol_block_size`), so the first ``m``
    blocks form a valid smaller design (used by the convergence check).

    Returns ``(problem, samples, rows)``: the SALib problem dict (plus
    ``calc_second_order``, ``n`` and ``seed`` for the analysis), the sampling-space
    matrix, and the physical rows. Same ``seed`` → identical design.
    """
    from SALib.sample import sobol as sobol_sample

    factors = _check_factors(factors)
    n = check_power_of_two(n, "n")
    check_design_size(n * sobol_block_size(len(factors), calc_second_order),
                      f"N = {n} base samples over {len(factors)} factors")
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer):
        raise ValueError(f"seed must be an integer, got {seed!r}")
    problem = problem_from_factors(factors)
    samples = sobol_sample.sample(
        {k: problem[k] for k in ("num_vars", "names", "bounds")},
        n,
        calc_second_order=bool(calc_second_order),
        scramble=True,
        seed=int(seed),
    )
    problem.update(calc_second_order=bool(calc_second_order), n=n, seed=int(seed))
    return problem, samples, samples_to_rows(factors, samples)


def sobol_points_design(
    factors: Sequence[Factor], n: int, seed: int
) -> tuple[dict[str, Any], np.ndarray, list[dict[str, float]]]:
    """``n`` points (a power of two, so they stay balanced) of a scrambled Sobol' (2001)
    sequence over the factors' sampling-space bounds (:func:`scipy.stats.qmc.Sobol`,
    Owen scrambling seeded by ``seed``): one row per point, a sample of the factors'
    uniform distributions spread more evenly than a random one.

    Returns ``(problem, samples, rows)`` like :func:`sobol_design` (the problem with
    ``n`` and ``seed``). Same ``seed`` → identical design."""
    from scipy.stats import qmc

    factors = _check_factors(factors)
    n = check_power_of_two(n, "n")
    check_design_size(n, f"N = {n} points over {len(factors)} factors")
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer):
        raise ValueError(f"seed must be an integer, got {seed!r}")
    problem = problem_from_factors(factors)
    unit = qmc.Sobol(len(factors), scramble=True, seed=int(seed)).random(n)
    low = np.array([f.bounds[0] for f in factors])
    high = np.array([f.bounds[1] for f in factors])
    samples = low + unit * (high - low)
    problem.update(n=n, seed=int(seed))
    return problem, samples, samples_to_rows(factors, samples)


def morris_design(
    factors: Sequence[Factor],
    trajectories: int,
    levels: int = 4,
    seed: int = 0,
    optimal_trajectories: int | None = None,
) -> tuple[dict[str, Any], np.ndarray, list[dict[str, float]]]:
    """Morris (1991) elementary-effect trajectories: ``trajectories (D + 1)`` rows.

    ``levels`` is the (even) number of grid levels ``p``; ``optimal_trajectories``
    selects that many most-spread trajectories out of ``trajectories``
    (Campolongo et al. 2007). Returns ``(problem, samples, rows)`` like
    :func:`sobol_design`; analyse with :func:`hammerstudy.study.sensitivity.analyze_morris`.
    """
    from SALib.sample import morris as morris_sample

    factors = _check_factors(factors)
    if isinstance(trajectories, bool) or not isinstance(trajectories, int) or trajectories < 2:
        raise ValueError(f"trajectories must be an integer >= 2, got {trajectories!r}")
    if isinstance(levels, bool) or not isinstance(levels, int) or levels < 2 or levels % 2:
        raise ValueError(f"levels must be an even integer >= 2, got {levels!r}")
    if optimal_trajectories is not None and not 2 <= optimal_trajectories < trajectories:
        raise ValueError(
            f"optimal_trajectories must be in [2, trajectories), got {optimal_trajectories!r}"
        )
    problem = problem_from_factors(factors)
    samples = morris_sample.sample(
        {k: problem[k] for k in ("num_vars", "names", "bounds")},
        trajectories,
        num_levels=levels,
        optimal_trajectories=optimal_trajectories,
        seed=int(seed),
    )
    problem.update(trajectories=trajectories, levels=levels, seed=int(seed))
    return problem, samples, samples_to_rows(factors, samples)


def _format_value(value: Any) -> str:
    if isinstance(value, bool | np.bool_):
        return "true" if value else "false"
    if isinstance(value, int | np.integer):
        return str(int(value))
    if isinstance(value, float | np.floating):
        value = float(value)
        if not math.isfinite(value):
            raise ValueError(f"cannot write non-finite value {value!r} as an override")
        return repr(value)  # shortest round-trip form: 0.0041, 1e-05
    if isinstance(value, str):
        return value
    raise ValueError(f"cannot write {type(value).__name__} value {value!r} as an override")


def row_overrides(row: Mapping[str, Any], keys: Iterable[str] | None = None) -> list[str]:
    """One design row → Hydra override strings, e.g. ``["tool.orifice_diameter_m=0.0041"]``.

    Floats are written with ``repr`` (shortest string that round-trips exactly), so a
    row and its overrides name the same number. ``keys`` restricts/orders the output
    (default: every key of ``row`` in order).
    """
    keys = list(row) if keys is None else list(keys)
    out = []
    for key in keys:
        if not _KEY.match(key):
            raise ValueError(f"row key {key!r} is not a dotted config key")
        out.append(f"{key}={_format_value(row[key])}")
    return out
