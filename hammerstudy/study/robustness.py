"""Do labels and metrics depend on how long the transient was?

:func:`compare_settings` runs the same seeded random sample of a design twice, with two
sets of ``sim.*`` values (e.g. ``sim.transient_s`` and three times it), and reports for
how many points the regime and orbit labels agree and every analysed metric agrees
within a relative tolerance. A label must mean the same thing whatever run length
produced it; this is how that is checked (tests/test_steady_state.py, and
``benchmarks/bench_steady.py`` for the speed).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from ..sim.case import Case
from ..sim.run import simulate_case
from .design import Factor
from .runner import run_design
from .study_file import typed_row

__all__ = ["Agreement", "compare_settings", "random_rows"]


def random_rows(factors: Sequence[Factor], n: int, seed: int) -> list[dict[str, float]]:
    """``n`` points drawn uniformly (log-uniformly for log factors) in the factors'
    ranges with ``numpy.random.default_rng(seed)``."""
    rng = np.random.default_rng(seed)
    rows = []
    for _ in range(n):
        row = {}
        for f in factors:
            lo, hi = f.bounds
            row[f.name] = float(f.to_value(rng.uniform(lo, hi)))
        rows.append(row)
    return rows


def _evaluate(index: int, row: dict, *, case: Case, settings: Mapping[str, object],
              metrics: tuple[str, ...]) -> dict:
    run_case = case.with_values({**typed_row(case, row), **settings})
    result = simulate_case(run_case)
    out = {"regime": result.regime, "orbit": result.orbit,
           "period_revs": result.period_revs}
    out.update({m: float(result.metrics.get(m, math.nan)) for m in metrics})
    out.update({f"stat.{k}": float(v) for k, v in result.stats.items()})
    return out


@dataclass
class Agreement:
    """How two runs of the same points compare."""

    points: int
    labels_agree: int
    metrics_agree: int
    failed: int
    disagreements: list[dict] = field(default_factory=list)
    mean_simulated_s: tuple[float, float] = (math.nan, math.nan)
    mean_stage_revs: tuple[dict, dict] = ({}, {})

    @property
    def label_share(self) -> float:
        return self.labels_agree / self.points if self.points else math.nan

    @property
    def metric_share(self) -> float:
        return self.metrics_agree / self.points if self.points else math.nan


def compare_settings(
    case: Case,
    factors: Sequence[Factor],
    metrics: Sequence[str],
    first: Mapping[str, object],
    second: Mapping[str, object],
    *,
    n: int = 64,
    seed: int = 8,
    rel_tol: float = 0.005,
    n_jobs: int = 2,
    progress: bool = False,
) -> Agreement:
    """Run ``n`` random points of ``factors`` (around ``case``) with the ``sim.*``
    values ``first`` and ``second`` and count the agreements."""
    rows = random_rows(factors, n, seed)
    metrics = tuple(metrics)
    outcomes = []
    for settings in (first, second):
        evaluate = functools.partial(_evaluate, case=case, settings=dict(settings),
                                     metrics=metrics)
        outcomes.append(run_design(rows, evaluate, n_jobs=n_jobs, progress=progress,
                                   desc="robustness"))
    a, b = outcomes
    labels = metric_count = failed = 0
    disagreements = []
    for i, (ra, rb) in enumerate(zip(a, b, strict=True)):
        if ra.get("status") == "failed" or rb.get("status") == "failed":
            failed += 1
            disagreements.append({"index": i, "row": rows[i], "failed": True,
                                  "errors": (ra.get("error"), rb.get("error"))})
            continue
        same_labels = ra["regime"] == rb["regime"] and ra["orbit"] == rb["orbit"]
        worst = max(abs(rb[m] / ra[m] - 1.0) if ra[m] else abs(rb[m]) for m in metrics)
        labels += same_labels
        metric_count += worst <= rel_tol
        if not same_labels or worst > rel_tol:
            disagreements.append({
                "index": i, "row": rows[i], "labels": ((ra["regime"], ra["orbit"],
                                                        ra["period_revs"]),
                                                       (rb["regime"], rb["orbit"],
                                                        rb["period_revs"])),
                "worst_metric_change": worst,
            })

    def mean_stats(records):
        ok = [r for r in records if r.get("status") != "failed"]
        simulated = float(np.mean([r["stat.simulated_s"] for r in ok])) if ok else math.nan
        stages = {}
        for stage in ("transient", "shooting", "measurement"):
            key = f"stat.{stage}_revs"
            stages[stage] = float(np.mean([r.get(key, 0.0) for r in ok])) if ok else math.nan
        return simulated, stages

    (sim_a, stages_a), (sim_b, stages_b) = mean_stats(a), mean_stats(b)
    return Agreement(n, labels, metric_count, failed, disagreements, (sim_a, sim_b),
                     (stages_a, stages_b))
