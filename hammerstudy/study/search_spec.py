"""The search part of a study file: objectives, constraints and the sampler of a
``study=optimize`` search, and the targets of a ``study=calibrate`` fit.

Parsed from plain YAML data; every problem is one ``ValueError`` line naming the file
and the entry (``docs/studies.md``)::

    objectives:
      - {metric: handle_acc_hw_rms_m_s2, direction: minimize}
      - {metric: blow_energy_j, direction: maximize}
    constraints:
      - regime == working
      - cutting_force_peak_n >= 3500
    search: {sampler: nsga2, trials: 200, seed: 1, batch: 8}
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from ..sim.catalogue import known_metrics

__all__ = [
    "Objective",
    "Constraint",
    "SearchSpec",
    "SAMPLERS",
    "LABEL_COLUMNS",
    "parse_objectives",
    "parse_constraints",
    "parse_search",
]

#: Optuna samplers a search may use.
SAMPLERS = ("nsga2", "tpe", "random", "qmc")
#: Row labels a constraint may test for (in)equality with a name.
LABEL_COLUMNS = ("regime", "orbit")
_OPERATORS = (">=", "<=", "==", "!=", ">", "<")
#: The violation of a strict bound (``>``, ``<``) met with equality: positive, so that
#: Optuna (feasible at <= 0) and :meth:`Constraint.holds` agree.
STRICT_AT_BOUND = 1e-12
#: The highest seed Optuna's samplers take.
MAX_SEED = 2**32 - 1
#: The most trials a search may ask for (as ``study.trials``).
MAX_TRIALS = 1_000_000
_CONSTRAINT = re.compile(r"^\s*([A-Za-z_][\w]*)\s*(>=|<=|==|!=|>|<)\s*(\S+)\s*$")


@dataclass(frozen=True)
class Objective:
    """A metric to minimise or maximise."""

    metric: str
    direction: str


@dataclass(frozen=True)
class Constraint:
    """``left op right``: a metric against a number, or ``regime``/``orbit`` against a
    label (``==``, ``!=`` only)."""

    left: str
    op: str
    right: float | str
    text: str

    def violation(self, row: Mapping[str, Any]) -> float:
        """How far ``row`` is from satisfying this (<= 0: satisfied), Optuna's
        convention; relative to ``|right|`` for numbers, 1 for a wrong label."""
        value = row.get(self.left)
        if isinstance(self.right, str):
            holds = (value == self.right) if self.op == "==" else (value != self.right)
            return 0.0 if holds else 1.0
        if value is None or not isinstance(value, int | float) or not math.isfinite(value):
            return math.inf
        scale = abs(self.right) if self.right else 1.0
        gap = {"<=": value - self.right, "<": value - self.right,
               ">=": self.right - value, ">": self.right - value,
               "==": abs(value - self.right), "!=": 0.0 if value != self.right else 1.0}
        violation = gap[self.op] / scale
        if self.op in (">", "<") and violation == 0.0:
            return STRICT_AT_BOUND  # a strict bound is broken at equality
        return violation

    def holds(self, row: Mapping[str, Any]) -> bool:
        return self.violation(row) <= 0


@dataclass(frozen=True)
class SearchSpec:
    """The sampler, the trial budget, its seed and how many trials run per round (fixed,
    so the search is the same whatever the number of workers)."""

    sampler: str = "nsga2"
    trials: int = 100
    seed: int = 0
    batch: int = 8
    population: int = 16
    #: ``study=calibrate`` only: the most least-squares iterations after the search.
    polish: int = 20


def _labels(column: str) -> tuple[str, ...]:
    """The values a label column takes: the regimes, or the orbit kinds."""
    from ..sim.measure import REGIMES
    from ..sim.orbit import ORBITS

    return REGIMES if column == "regime" else ORBITS


def parse_objectives(data: Any, where: str, *, required: bool) -> tuple[Objective, ...]:
    if data is None:
        if required:
            raise ValueError(f"{where}: no objectives: a search needs at least one, e.g. "
                             "objectives: [{metric: handle_acc_hw_rms_m_s2, direction: "
                             "minimize}]")
        return ()
    if not isinstance(data, list) or not data:
        raise ValueError(f"{where}: objectives must be a non-empty list of "
                         "{metric, direction}")
    out = []
    known = known_metrics()
    for i, item in enumerate(data):
        if not isinstance(item, Mapping) or set(item) - {"metric", "direction"} \
                or "metric" not in item:
            raise ValueError(f"{where}: objectives[{i}] = {item!r} must be "
                             "{metric: <name>, direction: minimize|maximize}")
        metric, direction = item["metric"], item.get("direction", "minimize")
        if metric not in known:
            raise ValueError(f"{where}: objectives[{i}].metric = {metric!r} is unknown: "
                             f"available metrics are {', '.join(known)}")
        if direction not in ("minimize", "maximize"):
            raise ValueError(f"{where}: objectives[{i}].direction = {direction!r} is not "
                             "allowed: must be 'minimize' or 'maximize'")
        out.append(Objective(metric, direction))
    if len({o.metric for o in out}) != len(out):
        raise ValueError(f"{where}: objectives name a metric twice")
    return tuple(out)


def parse_constraints(data: Any, where: str) -> tuple[Constraint, ...]:
    if data is None:
        return ()
    if not isinstance(data, list):
        raise ValueError(f"{where}: constraints must be a list of '<metric> <op> <value>' "
                         "strings")
    known = known_metrics()
    out = []
    for i, item in enumerate(data):
        match = _CONSTRAINT.match(item) if isinstance(item, str) else None
        if match is None:
            raise ValueError(f"{where}: constraints[{i}] = {item!r} is not '<metric> <op> "
                             f"<value>' with an op of {', '.join(_OPERATORS)} (e.g. "
                             "'cutting_force_peak_n >= 3500' or 'regime == working')")
        left, op, right = match.groups()
        if left in LABEL_COLUMNS:
            if op not in ("==", "!="):
                raise ValueError(f"{where}: constraints[{i}] = {item!r}: {left} is a label: "
                                 "compare it with == or !=")
            labels = _labels(left)
            if right not in labels:
                raise ValueError(f"{where}: constraints[{i}] = {item!r}: {right!r} is not a "
                                 f"{left}: allowed are {', '.join(labels)}")
            out.append(Constraint(left, op, right, item))
            continue
        if left not in known:
            raise ValueError(f"{where}: constraints[{i}] names the unknown metric {left!r}: "
                             f"available are {', '.join((*LABEL_COLUMNS, *known))}")
        try:
            number = float(right)
        except ValueError:
            raise ValueError(f"{where}: constraints[{i}] = {item!r}: {right!r} is not a "
                             "number") from None
        out.append(Constraint(left, op, number, item))
    return tuple(out)


def parse_search(data: Any, where: str) -> SearchSpec:
    if data is None:
        return SearchSpec()
    if not isinstance(data, Mapping):
        raise ValueError(f"{where}: search must be a mapping like {{sampler: nsga2, trials: "
                         "100, seed: 0}")
    allowed = ("sampler", "trials", "seed", "batch", "population", "polish")
    unknown = sorted(set(data) - set(allowed))
    if unknown:
        raise ValueError(f"{where}: search: unknown field(s) {unknown}; allowed: "
                         f"{', '.join(allowed)}")
    spec = SearchSpec(**data)
    if spec.sampler not in SAMPLERS:
        raise ValueError(f"{where}: search.sampler = {spec.sampler!r} is not allowed: must "
                         f"be one of {', '.join(SAMPLERS)}")
    for name, low, high in (("trials", 1, MAX_TRIALS), ("batch", 1, MAX_TRIALS),
                            ("population", 2, MAX_TRIALS), ("seed", 0, MAX_SEED),
                            ("polish", 0, MAX_TRIALS)):
        value = getattr(spec, name)
        if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
            raise ValueError(f"{where}: search.{name} = {value!r} is out of range: must be an "
                             f"integer from {low} to {high}")
    return spec
