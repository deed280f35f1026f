"""The tolerance ladder of ``benchmarks/bench_convergence.py``, short.

The agreement rule on constructed rows (labels: (regime, orbit) equal, periodic and
neutral apart, chaotic and quasi_periodic apart; metrics: 0.5 % where both rows are
periodic, the combined 95 % interval plus 0.5 % otherwise), the per-rung summary and
the recommendation on a constructed frame, and a few real points of
``design_sensitivity`` at rtol 1e-5 and 1e-8: the rows periodic and working at both,
with the same period, agree within 0.5 % (the issue measured <= 0.2 % at every rung).
"""

from __future__ import annotations

import importlib.util
import math
import os
import sys
from pathlib import Path

import pandas as pd
import pytest

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"
METRIC = "handle_acc_hw_rms_m_s2"
#: Seeded candidate points of the real ladder, and how many of its periodic working
#: ones run at both rungs.
CANDIDATES, EXAMINED = 10, 5


@pytest.fixture(scope="module")
def bench():
    """``benchmarks/bench_convergence.py`` as a module (the folder is not a package; the
    script imports ``_common`` from it). Loaded by path and not entered in
    ``sys.modules``, so that the workers get its functions by value; the thread
    variables its import sets are removed again."""
    before = {name: os.environ.get(name) for name in
              ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
               "VECLIB_MAXIMUM_THREADS", "NUMEXPR_NUM_THREADS", "NUMBA_NUM_THREADS")}
    sys.path.insert(0, str(BENCHMARKS))
    try:
        spec = importlib.util.spec_from_file_location("bench_convergence_under_test",
                                                      BENCHMARKS / "bench_convergence.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    finally:
        sys.path.remove(str(BENCHMARKS))
        for name, value in before.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value
    return module


def _row(orbit: str, value: float, ci: float = 0.0, regime: str = "working", **extra):
    return {"status": "ok", "regime": regime, "orbit": orbit, "period_revs": 1,
            METRIC: value, f"{METRIC}_ci95": ci, **extra}


def test_periodic_pair_agrees_within_half_a_percent(bench):
    ref = _row("periodic", 10.0)
    near = bench.agreement(_row("periodic", 10.03), ref, [METRIC])  # 0.3 %
    far = bench.agreement(_row("periodic", 10.07), ref, [METRIC])  # 0.7 %
    assert near["labels"] and near["metrics"]
    assert near["max_rel_diff"] == pytest.approx(0.003)
    assert far["labels"] and not far["metrics"]
    assert far["worst_metric"] == METRIC
    assert far["worst_ratio"] == pytest.approx(0.7 / 0.5)
    # a CI on a periodic row would be 0; a stray one must not widen the 0.5 %
    assert not bench.agreement(_row("periodic", 10.07, ci=1.0), ref, [METRIC])["metrics"]
    # metrics below: the 0.5 % per metric, every metric must agree
    two = ["cutting_force_peak_n", METRIC]
    ref2 = _row("periodic", 10.0, cutting_force_peak_n=4000.0)
    assert bench.agreement(_row("periodic", 10.03, cutting_force_peak_n=4010.0), ref2,
                           two)["metrics"]
    assert not bench.agreement(_row("periodic", 10.03, cutting_force_peak_n=4030.0), ref2,
                               two)["metrics"]


def test_non_periodic_pair_agrees_within_its_confidence_interval(bench):
    ref = _row("chaotic", 10.0, ci=0.5)
    # allowed: hypot(0.5, 0.5) + 0.5 % of 10 = 0.757
    assert bench.agreement(_row("chaotic", 10.6, ci=0.5), ref, [METRIC])["metrics"]
    assert bench.agreement(_row("chaotic", 10.75, ci=0.5), ref, [METRIC])["metrics"]
    assert not bench.agreement(_row("chaotic", 10.8, ci=0.5), ref, [METRIC])["metrics"]
    assert not bench.agreement(_row("chaotic", 11.0, ci=0.5), ref, [METRIC])["metrics"]
    # one row periodic (CI 0), the other not: the other's CI alone, plus 0.5 %
    mixed = bench.agreement(_row("periodic", 10.5), _row("quasi_periodic", 10.0, ci=0.5),
                            [METRIC])
    assert mixed["metrics"] and not mixed["labels"]
    # a NaN CI counts as 0
    assert not bench.agreement(_row("chaotic", 10.2, ci=math.nan),
                               _row("chaotic", 10.0, ci=math.nan), [METRIC])["metrics"]


def test_label_mismatches_count(bench):
    agree = bench.agreement
    assert not agree(_row("neutral", 10.0), _row("periodic", 10.0), [METRIC])["labels"]
    assert agree(_row("neutral", 10.0), _row("periodic", 10.0), [METRIC])["metrics"]
    apart = agree(_row("chaotic", 10.0, ci=0.5), _row("quasi_periodic", 10.0, ci=0.5),
                  [METRIC])
    assert not apart["labels"] and apart["metrics"]
    assert bench.labels_agree(_row("chaotic", 1.0), _row("quasi_periodic", 1.0),
                              merge_aperiodic=True)
    assert not agree(_row("periodic", 10.0, regime="sealed"), _row("periodic", 10.0),
                     [METRIC])["labels"]
    failed = agree({"status": "failed", "error": "boom"}, _row("periodic", 10.0), [METRIC])
    assert not failed["labels"] and not failed["metrics"]
    # a metric missing in one row only disagrees; missing in both is left out
    assert not agree(_row("periodic", math.nan), _row("periodic", 10.0), [METRIC])["metrics"]
    assert agree(_row("periodic", math.nan), _row("periodic", math.nan), [METRIC])["metrics"]


def test_summary_and_recommendation(bench):
    """Three points at three rungs: the loosest rung misses a label and a metric, the
    middle one agrees on everything and is recommended; failures count against a rung."""
    def frame_row(point, rtol, orbit, value, ci=0.0, status="ok", k=1, regime="working"):
        return {"study": "s", "point": point, "rtol": rtol, "status": status,
                "regime": regime, "orbit": orbit, "period_revs": k, "wall_s": rtol ** -0.1,
                "simulated_s": 1.0, "rhs_calls": 1e4 / rtol ** 0.2, METRIC: value,
                f"{METRIC}_ci95": ci}

    rows = [
        frame_row(0, 1e-4, "periodic", 10.1), frame_row(0, 1e-6, "periodic", 10.01),
        frame_row(0, 1e-8, "periodic", 10.0),
        frame_row(1, 1e-4, "chaotic", 5.0, 0.2), frame_row(1, 1e-6, "quasi_periodic", 5.1,
                                                           0.2),
        frame_row(1, 1e-8, "quasi_periodic", 5.0, 0.2),
        frame_row(2, 1e-4, "periodic", 7.0, k=2), frame_row(2, 1e-6, "periodic", 7.01, k=2),
        frame_row(2, 1e-8, "periodic", 7.0, k=2),
    ]
    compared = bench.compare(pd.DataFrame(rows), {"s": [METRIC]})
    summary = bench.rung_summary(compared).set_index("rtol")
    assert list(summary.index) == [1e-4, 1e-6, 1e-8]
    assert summary.loc[1e-4, "label_share"] == pytest.approx(2 / 3)
    assert summary.loc[1e-4, "label_share_merged"] == pytest.approx(1.0)
    assert summary.loc[1e-4, "metric_share"] == pytest.approx(2 / 3)
    assert summary.loc[1e-6, "label_share"] == summary.loc[1e-6, "metric_share"] == 1.0
    assert summary.loc[1e-4, "label_share_next"] == pytest.approx(2 / 3)  # against 1e-6
    assert summary.loc[1e-6, "label_share_next"] == 1.0
    assert math.isnan(summary.loc[1e-8, "label_share_next"])
    assert summary.loc[1e-6, "periodic_working"] == 2
    assert summary.loc[1e-6, "periodic_working_max_rel"] == pytest.approx(0.01 / 7)
    assert bench.recommend(summary.reset_index())["rtol"] == 1e-6

    rows[4] = {"study": "s", "point": 1, "rtol": 1e-6, "status": "failed",
               "error": "step-size underflow", "kind": "SimulationError"}
    summary = bench.rung_summary(bench.compare(pd.DataFrame(rows), {"s": [METRIC]}))
    middle = summary.set_index("rtol").loc[1e-6]
    assert middle["failed"] == 1 and middle["label_share"] == pytest.approx(2 / 3)
    assert bench.recommend(summary) is None


def test_rung_settings_scale_the_orbit_tolerance(bench):
    assert bench.rung_settings(1e-5, 0.1) == {"sim.rtol": 1e-5, "sim.orbit_tolerance": 1e-3,
                                              "sim.mean_tolerance": 0.1}
    assert bench.orbit_tolerance_of(1e-8) == pytest.approx(1e-6)
    assert bench.orbit_tolerance_of(1e-10) == 1e-8  # the floor
    assert bench.orbit_tolerance_of(1e-12) == 1e-8
    assert bench.orbit_tolerance_of(1e-10, per_rtol=100.0, floor=1e-6) == 1e-6
    assert bench.rung_settings(1e-7, 0.05, 10.0, 1e-8)["sim.orbit_tolerance"] == \
        pytest.approx(1e-6)


@pytest.mark.slow
def test_periodic_working_rows_agree_at_1e5_and_1e8(bench):
    """Seeded points of design_sensitivity at rtol 1e-5 and 1e-8, on 2 workers: every
    row periodic and working at both rungs with the same period agrees within 0.5 % on
    every output metric of the study file.

    The points examined are chosen by the loose rung: of 10 seeded candidates, the
    first five periodic and working at 1e-5 run at 1e-8 as well; the rows compared are
    those still periodic, working and of the same period there, at least two. (A fixed
    four points held only one at the leak-free default: two of them are chaotic or
    quasi-periodic, one changes its period between the rungs.)"""
    [(name, overrides, factors, metrics, rows)], skipped = bench.study_points(
        ["design_sensitivity"], CANDIDATES, seed=0)
    assert not skipped
    first = bench.run_ladder([(name, overrides, factors, metrics, rows)], [1e-5], 0.1,
                             jobs=2, progress=False)
    assert (first["status"] == "ok").all(), first.loc[first["status"] != "ok", "error"]
    chosen = first[first["orbit"].isin(bench.PERIODIC) & (first["regime"] == "working")]
    chosen = sorted(chosen["point"])[:EXAMINED]
    assert len(chosen) >= 2, first[["point", "regime", "orbit"]]
    studies = [(name, overrides, factors, metrics, [rows[i] for i in chosen])]
    frame = bench.run_ladder(studies, [1e-5, 1e-8], 0.1, jobs=2, progress=False)
    assert len(frame) == 2 * len(chosen)
    assert (frame["status"] == "ok").all(), frame.loc[frame["status"] != "ok", "error"]
    # the same configuration gives the same row, bit for bit, in either run
    again = frame[frame["rtol"] == 1e-5].sort_values("point")
    assert list(again["orbit"]) == list(first.set_index("point").loc[chosen, "orbit"])
    assert list(again[METRIC]) == list(first.set_index("point").loc[chosen, METRIC])
    compared = bench.compare(frame, {n: m for n, _, _, m, _ in studies})
    loose = compared[compared["rtol"] == 1e-5]
    periodic = loose[loose["orbit"].isin(bench.PERIODIC) & loose["ref_orbit"].isin(
        bench.PERIODIC) & (loose["regime"] == "working") & (loose["ref_regime"] == "working")
        & (loose["period_revs"] == loose["ref_period_revs"])]
    assert len(periodic) >= 2, loose[["regime", "orbit", "ref_regime", "ref_orbit"]]
    assert periodic["metrics_agree"].all(), periodic[["point", "worst_metric", "max_rel_diff"]]
    assert (periodic["max_rel_diff"] <= 0.005).all()
    summary = bench.rung_summary(compared).set_index("rtol")
    assert summary.loc[1e-8, "label_share"] == summary.loc[1e-8, "metric_share"] == 1.0
