"""Designs, the parallel runner and the Sobol'/Morris analysis (fast: no model runs).

The Ishigami function, whose indices are known in closed form, goes through the same
sobol_design -> run_design -> analyze_sobol path as the model: a test of the
pipeline (row order, Saltelli blocks, failure handling), not of SALib.
"""

from __future__ import annotations

import io
import math
import os

import numpy as np
import pytest

from hammerstudy.study.design import (
    Factor,
    factors_from_spec,
    grid_design,
    morris_design,
    row_overrides,
    sobol_design,
)
from hammerstudy.study.runner import Progress, run_design
from hammerstudy.study.sensitivity import (
    ISHIGAMI_ANALYTIC,
    analyze_morris,
    analyze_sobol,
    convergence,
    ishigami,
    ishigami_evaluate,
    outputs_from_records,
    sobol_report,
)

PI = math.pi
ISHIGAMI_FACTORS = [Factor(f"x{i}", -PI, PI) for i in (1, 2, 3)]


# --- module-level (picklable) evaluate functions for the runner -----------------------
def _fails_on_three(index: int, row: dict) -> dict:
    if index == 3:
        raise RuntimeError("boom at row three")
    return {"y": row["a"] * 2.0}


def _dies_on_two(index: int, row: dict) -> dict:
    if index == 2:
        os._exit(3)  # a segfault/OOM stand-in: the worker process vanishes
    return {"y": 1.0}


def _worker_env(index: int, row: dict) -> dict:
    return {"omp": os.environ.get("OMP_NUM_THREADS"), "pid": os.getpid()}


def _ishigami_pipeline(n_jobs: int, n: int = 1024, seed: int = 20240601):
    problem, samples, rows = sobol_design(ISHIGAMI_FACTORS, n, seed=seed, calc_second_order=True)
    streamed: list[dict] = []
    records = run_design(
        rows, ishigami_evaluate, n_jobs=n_jobs, on_result=streamed.extend, progress=False
    )
    return problem, samples, rows, records, streamed


@pytest.fixture(scope="module")
def ishigami_runs():
    return {n_jobs: _ishigami_pipeline(n_jobs) for n_jobs in (1, 2)}


# --- factors and grids -----------------------------------------------------------------
def test_factor_validation_names_the_field():
    with pytest.raises(ValueError, match=r"'tool\.x': low \(2\.0\) must be < high \(1\.0\)"):
        Factor("tool.x", 2.0, 1.0)
    with pytest.raises(ValueError, match="low .* must be < high"):
        Factor("tool.x", 1.0, 1.0)
    with pytest.raises(ValueError, match="scale 'log' needs low > 0"):
        Factor("tool.x", 0.0, 1.0, "log")
    with pytest.raises(ValueError, match="dotted config key"):
        Factor("tool x", 0.0, 1.0)
    with pytest.raises(ValueError, match="duplicate factor name 'a'"):
        grid_design([Factor("a", 0, 1), Factor("a", 1, 2)], 2)
    with pytest.raises(ValueError, match=r"^factors\[1\]: factor 'b': low") as info:
        factors_from_spec([{"name": "a", "low": 0, "high": 1}, {"name": "b", "low": 3, "high": 1}])
    assert "\n" not in str(info.value)
    with pytest.raises(ValueError, match=r"factors\.c\.high: missing"):
        factors_from_spec({"c": {"low": 1}})
    fs = factors_from_spec(
        {"tool.a": [1, 2], "tool.b": {"low": 1e-3, "high": 1e-1, "scale": "log"}}
    )
    assert [f.name for f in fs] == ["tool.a", "tool.b"] and fs[1].scale == "log"


def test_grid_order_and_size():
    fs = [Factor("a", 0.0, 1.0), Factor("b", 10.0, 1000.0, "log"), Factor("c", -1.0, 1.0)]
    rows = grid_design(fs, {"a": 2, "b": 3, "c": 1})
    assert len(rows) == 2 * 3 * 1
    # first factor slowest, last fastest; log levels geometric; one level = centre
    assert [(r["a"], r["b"]) for r in rows] == [
        (0.0, 10.0),
        (0.0, 100.0),
        (0.0, 1000.0),
        (1.0, 10.0),
        (1.0, 100.0),
        (1.0, 1000.0),
    ]
    assert all(r["c"] == 0.0 for r in rows)
    assert list(rows[0]) == ["a", "b", "c"]
    assert grid_design(fs, {"a": 2, "b": 3, "c": 1}) == rows
    assert len(grid_design(fs, 4)) == 64
    with pytest.raises(ValueError, match="no level count for factor"):
        grid_design(fs, {"a": 2})
    with pytest.raises(ValueError, match=r"levels\['a'\]"):
        grid_design(fs, {"a": 0, "b": 1, "c": 1})


def test_row_overrides_use_repr_floats():
    row = {"tool.orifice_diameter_m": np.float64(0.0041), "tool.speed_bpm": 2600.0, "a.b": 1e-5}
    assert row_overrides(row) == [
        "tool.orifice_diameter_m=0.0041",
        "tool.speed_bpm=2600.0",
        "a.b=1e-05",
    ]
    x = 0.1 + 0.2
    assert float(row_overrides({"k": x})[0].split("=")[1]) == x  # round-trips exactly


# --- Sobol' design ---------------------------------------------------------------------
@pytest.mark.parametrize("n", [1000, 0, 1, 3, 2.0, True])
def test_sobol_n_must_be_power_of_two(n):
    with pytest.raises(ValueError, match=r"^n must be a power of two") as info:
        sobol_design(ISHIGAMI_FACTORS, n, seed=1, calc_second_order=False)
    assert "\n" not in str(info.value) and "1024" in str(info.value)


def test_sobol_design_shape_seed_and_log_scale():
    fs = [Factor("tool.a", 0.0, 1.0), Factor("tool.b", 1e-3, 1e-1, "log")]
    p1, s1, r1 = sobol_design(fs, 64, seed=7, calc_second_order=True)
    p2, s2, r2 = sobol_design(fs, 64, seed=7, calc_second_order=True)
    _, s3, _ = sobol_design(fs, 64, seed=8, calc_second_order=True)
    assert s1.shape == (64 * (2 * 2 + 2), 2) and len(r1) == len(s1)
    assert np.array_equal(s1, s2) and r1 == r2 and not np.array_equal(s1, s3)
    assert p1["calc_second_order"] is True and p1["n"] == 64
    b = np.array([r["tool.b"] for r in r1])
    assert b.min() >= 1e-3 and b.max() <= 1e-1
    np.testing.assert_allclose(np.log10(b), s1[:, 1])  # problem space is log10 for log factors
    _, s4, _ = sobol_design(fs, 64, seed=7, calc_second_order=False)
    assert s4.shape == (64 * (2 + 2), 2)


# --- runner ------------------------------------------------------------------------------
def test_ishigami_pipeline_independent_of_n_jobs(ishigami_runs):
    _, _, rows, rec1, streamed1 = ishigami_runs[1]
    _, _, _, rec2, streamed2 = ishigami_runs[2]
    assert rec1 == rec2
    assert [r["sample_index"] for r in rec2] == list(range(len(rows)))
    assert all(r["status"] == "ok" for r in rec2)
    # every row was streamed exactly once, in some completion order
    assert sorted(r["sample_index"] for r in streamed2) == list(range(len(rows)))
    assert sorted(streamed1, key=lambda r: r["sample_index"]) == rec1
    x = np.array([list(r.values()) for r in rows[:5]])
    np.testing.assert_array_equal([r["y"] for r in rec1[:5]], ishigami(x))


def test_ishigami_indices_within_confidence_intervals(ishigami_runs):
    problem, _, _, records, _ = ishigami_runs[2]
    res = analyze_sobol(problem, outputs_from_records(records, ["y"]), seed=1)["y"]
    assert res.n_base == 1024 and res.n_failed == 0 and res.imputed is None
    t = res.table
    assert list(t.index) == ["x1", "x2", "x3"]  # ranked by ST
    for i, name in enumerate(("x1", "x2", "x3")):
        for ix in ("S1", "ST"):
            exact = ISHIGAMI_ANALYTIC[ix][i]
            assert abs(t.loc[name, ix] - exact) <= t.loc[name, f"{ix}_conf"], (name, ix)
    for (a, b), exact in ISHIGAMI_ANALYTIC["S2"].items():
        assert abs(res.S2.loc[a, b] - exact) <= res.S2_conf.loc[a, b], (a, b)
    assert 0.0 < t["ST_conf"].max() < 0.15  # the CIs are informative, not huge


def test_same_seed_gives_identical_study():
    p1, _, _, rec1, _ = _ishigami_pipeline(2, n=128, seed=5)
    p2, _, _, rec2, _ = _ishigami_pipeline(2, n=128, seed=5)
    assert rec1 == rec2
    a1 = analyze_sobol(p1, outputs_from_records(rec1, ["y"]), num_resamples=200, seed=3)["y"]
    a2 = analyze_sobol(p2, outputs_from_records(rec2, ["y"]), num_resamples=200, seed=3)["y"]
    assert a1.table.equals(a2.table) and a1.S2_conf.equals(a2.S2_conf)
    a0 = analyze_sobol(p1, outputs_from_records(rec1, ["y"]), num_resamples=200, seed=0)["y"]
    a0b = analyze_sobol(p1, outputs_from_records(rec1, ["y"]), num_resamples=200, seed=0)["y"]
    assert a0.table.equals(a0b.table)  # seed 0 is a seed too (SALib treats it as None)


@pytest.mark.parametrize("n_jobs", [1, 2])
def test_failure_isolated_to_its_row(n_jobs):
    rows = [{"a": float(i)} for i in range(10)]
    records = run_design(rows, _fails_on_three, n_jobs=n_jobs, batch_size=4, progress=False)
    assert [r["sample_index"] for r in records] == list(range(10))
    bad = records[3]
    assert bad["status"] == "failed" and bad["kind"] == "RuntimeError"
    assert "boom at row three" in bad["error"]
    assert "y" not in bad
    for i, r in enumerate(records):
        if i != 3:
            assert r["status"] == "ok" and r["y"] == 2.0 * i and r["error"] is None
    y = outputs_from_records(records, ["y"])["y"]
    assert np.isnan(y[3]) and np.isfinite(np.delete(y, 3)).all()


def test_worker_crash_fails_unfinished_rows_only():
    streamed: list[dict] = []
    with pytest.warns(RuntimeWarning, match="worker process died"):
        records = run_design(
            [{}] * 6,
            _dies_on_two,
            n_jobs=2,
            batch_size=1,
            progress=False,
            on_result=streamed.extend,
        )
    assert [r["sample_index"] for r in records] == list(range(6))
    assert records[2]["status"] == "failed" and records[2]["kind"] == "WorkerCrash"
    assert sorted(r["sample_index"] for r in streamed) == list(range(6))
    assert all(r["status"] == "ok" for r in records if r["kind"] != "WorkerCrash")


def test_sample_indices_for_reruns():
    rows = [{"a": 1.0}, {"a": 2.0}]
    records = run_design(rows, _fails_on_three, sample_indices=[7, 3], progress=False)
    assert [r["sample_index"] for r in records] == [3, 7]
    assert records[0]["status"] == "failed" and records[1]["y"] == 2.0
    with pytest.raises(ValueError, match="distinct"):
        run_design(rows, _fails_on_three, sample_indices=[1, 1], progress=False)


@pytest.mark.parametrize("n_jobs", [1, 2])
def test_workers_limit_blas_threads(n_jobs):
    records = run_design([{}] * 8, _worker_env, n_jobs=n_jobs, batch_size=1, progress=False)
    assert {r["omp"] for r in records} == {"1"}
    assert os.getpid() not in {r["pid"] for r in records}


def test_progress_line_has_rate_and_eta():
    stream = io.StringIO()
    bar = Progress(100, True, "sobol", stream=stream)
    bar.update(100, failed=2)
    bar.close()
    out = stream.getvalue()
    assert "sobol: 100/100" in out and "run/s" in out and "ETA" in out and "2 failed" in out


# --- analysis of failed rows --------------------------------------------------------------
def test_nan_rows_refused_unless_imputed(ishigami_runs):
    problem, _, _, records, _ = ishigami_runs[1]
    y = outputs_from_records(records, ["y"])["y"].copy()
    y[[5, 17, 400]] = np.nan
    with pytest.raises(ValueError, match=r"^output 'y' has 3 failed/NaN rows of 8192; rerun"):
        analyze_sobol(problem, {"y": y}, num_resamples=100)
    res = analyze_sobol(problem, {"y": y}, num_resamples=100, impute="mean")["y"]
    assert res.imputed == "mean" and res.n_failed == 3
    assert any("imputed 3 failed/NaN rows of 8192" in n for n in res.notes)
    assert "imputed" in sobol_report({"y": res})
    assert np.isfinite(res.table.to_numpy()).all()
    with pytest.raises(ValueError, match="impute must be"):
        analyze_sobol(problem, {"y": y}, impute="zero")


def test_analysis_checks_design_shape(ishigami_runs):
    problem, _, _, records, _ = ishigami_runs[1]
    y = outputs_from_records(records, ["y"])["y"]
    with pytest.raises(ValueError, match="sampled with calc_second_order=True"):
        analyze_sobol(problem, {"y": y}, calc_second_order=False)
    with pytest.raises(ValueError, match="not a multiple of the Saltelli block"):
        analyze_sobol(problem, {"y": y[:-1]})
    const = analyze_sobol(problem, {"c": np.ones_like(y)}, num_resamples=50)["c"]
    assert np.isnan(const.table["ST"]).all() and "constant" in const.notes[0]


def test_convergence_uses_leading_blocks(ishigami_runs):
    problem, _, _, records, _ = ishigami_runs[1]
    y = outputs_from_records(records, ["y"])["y"]
    conv = convergence(problem, y, ns=[64, 256, 1024], num_resamples=100)
    assert sorted(set(conv["n"])) == [64, 256, 1024] and len(conv) == 9
    last = conv[conv["n"] == 1024].set_index("factor")
    full = analyze_sobol(problem, {"y": y}, num_resamples=100)["y"].table
    np.testing.assert_allclose(last.loc[full.index, "ST"], full["ST"])
    # the ST CI shrinks as N grows
    x1 = conv[conv["factor"] == "x1"].set_index("n")["ST_conf"]
    assert x1[1024] < x1[64]


def test_morris_screening_ranks_ishigami():
    """Morris mu* on the 4-level grid against its closed form. The grid's levels are
    -pi, -pi/3, pi/3, pi and the step Delta = 2/3 of the range (SALib's elementary
    effects are per unit of the scaled range), so every step joins -pi with pi/3 or
    -pi/3 with pi:

    * x2: |EE| = 7 |sin²(pi/3) - sin²(pi)| / (2/3) = 7.875 for every step, exactly;
    * x1: |EE| = (1 + 0.1 x3⁴) (sqrt(3)/2) / (2/3), mean over x3's levels 7.704;
    * x3: |EE| = 0.1 |sin x1| (pi⁴ - (pi/3)⁴) / (2/3), mean over x1's levels 6.249.

    So mu* ranks x2 and x1 above x3, as the analytic total indices do (ST = 0.558,
    0.442, 0.244)."""
    problem, samples, rows = morris_design(ISHIGAMI_FACTORS, trajectories=40, levels=4, seed=2)
    assert len(rows) == 40 * 4
    records = run_design(rows, ishigami_evaluate, n_jobs=1, progress=False)
    res = analyze_morris(problem, samples, outputs_from_records(records, ["y"]), seed=2)["y"]
    assert set(res.index) == {"x1", "x2", "x3"}
    delta = 2.0 / 3.0
    mu_x2 = 7.0 * 0.75 / delta
    mu_x1 = (1.0 + 0.1 * (PI**4 + (PI / 3) ** 4) / 2.0) * (math.sqrt(3.0) / 2.0) / delta
    mu_x3 = 0.1 * (math.sqrt(3.0) / 4.0) * (PI**4 - (PI / 3) ** 4) / delta
    assert mu_x2 == pytest.approx(7.875) and mu_x1 == pytest.approx(7.704, abs=1e-3)
    assert mu_x3 == pytest.approx(6.249, abs=1e-3)
    assert res.loc["x2", "mu_star"] == pytest.approx(mu_x2, rel=1e-12)
    for name, exact in (("x1", mu_x1), ("x3", mu_x3)):
        assert abs(res.loc[name, "mu_star"] - exact) <= res.loc[name, "mu_star_conf"], name
    assert list(res.index[:2]) in (["x1", "x2"], ["x2", "x1"]) and res.index[2] == "x3"
    assert res.loc["x3", "mu_star"] < min(res.loc["x1", "mu_star"], res.loc["x2", "mu_star"])
    assert res.loc["x3", "sigma"] > 0  # x3 acts only through its interaction with x1


def test_indices_do_not_change_with_an_offset_of_the_output(ishigami_runs):
    """Sobol' indices are those of the output's variance: y + 1000 (a metric like
    P_UC, large beside its spread) has Ishigami's indices, not the constant output's
    NaN."""
    problem, _, _, records, _ = ishigami_runs[1]
    y = outputs_from_records(records, ["y"])["y"]
    plain = analyze_sobol(problem, {"y": y}, num_resamples=100)["y"].table
    offset = analyze_sobol(problem, {"y": y + 1000.0}, num_resamples=100)["y"]
    assert not offset.notes
    np.testing.assert_allclose(offset.table.loc[plain.index].to_numpy(), plain.to_numpy(),
                               rtol=1e-6, atol=1e-9)


def test_report_states_the_ci_level_and_the_second_order_indices(ishigami_runs):
    problem, _, _, records, _ = ishigami_runs[1]
    y = outputs_from_records(records, ["y"])["y"]
    res = analyze_sobol(problem, {"y": y}, num_resamples=100, conf_level=0.9)
    text = sobol_report(res)
    assert "== y: N=1024 base samples, 8192 runs, 90% bootstrap CI (100 resamples)" in text
    lines = text.splitlines()
    s2 = lines.index("   S2:")  # every pair, the largest first: Ishigami's x1-x3 (0.244)
    assert lines[s2 + 1].startswith("   x1 x x3: 0.2") and len(lines) == s2 + 4
    # the tidy frame: S1 and ST of every factor as in the table, and the three S2 pairs
    long = res["y"].to_long().set_index(["index", "factor"])
    for index in ("S1", "ST"):
        for factor, row in res["y"].table.iterrows():
            assert long.loc[(index, factor), "value"] == row[index]
            assert long.loc[(index, factor), "conf"] == row[f"{index}_conf"]
    assert len(long) == 3 + 3 + 3


def test_a_row_count_that_fits_the_other_block_says_so():
    """Three factors: Saltelli blocks of 8 rows (second order) and 5 (first order)."""
    from hammerstudy.study.sensitivity import _design_size

    with pytest.raises(ValueError, match=r"block 8 for 3 factors with "
                                         r"calc_second_order=True; it fits calc_second_order="
                                         r"False$"):
        _design_size({"num_vars": 3}, 5 * 1001, True)
    with pytest.raises(ValueError, match=r"calc_second_order=True$"):
        _design_size({"num_vars": 3}, 5 * 1001 + 1, True)
    assert _design_size({"num_vars": 3}, 8 * 64, True) == (64, 8)


def test_convergence_takes_every_n_from_2_to_the_design_size(ishigami_runs):
    problem, _, _, records, _ = ishigami_runs[1]
    y = outputs_from_records(records, ["y"])["y"]
    conv = convergence(problem, y, ns=[2, 1024], num_resamples=20)
    assert sorted(set(conv["n"])) == [2, 1024]
    for bad in (1, 2048, 2.0):
        with pytest.raises(ValueError, match=r"each n must be an integer in \[2, 1024\]"):
            convergence(problem, y, ns=[bad], num_resamples=20)


@pytest.mark.parametrize(("n", "half_width", "expected"), [
    (64, 0.2, 256),    # 64 (0.2 / 0.1)^2 = 256
    (100, 0.15, 256),  # 225, up to the next power of two
    (64, 0.05, 128),   # already below the target: the next design, 2 n
    (64, float("nan"), 128),
    (1000, 0.5, 32768),  # 25 000
])
def test_suggested_n_by_hand(n, half_width, expected):
    from hammerstudy.study.sensitivity import suggest_n

    assert suggest_n(n, half_width, target=0.1) == expected


def test_design_sizes_and_rows_by_hand():
    """The runs of each design kind (README's table: a Sobol' study of the nine design
    parameters at N = 1024 is 1024 x (9 + 2) runs, Morris 16 x (9 + 1)), and the rows
    each kind samples: its plan's count and its run's design agree."""
    from types import SimpleNamespace

    from hammerstudy.kinds import kind_of

    def settings(kind, **values):
        base = dict(levels=3, n=1024, second_order=False, trajectories=16, seed=0,
                    estimator="jansen")
        return SimpleNamespace(kind=kind, **{**base, **values})

    def size(chosen, n_factors):
        return kind_of(chosen.kind).size(chosen, n_factors)[0]

    assert size(settings("grid"), 2) == 9
    assert size(settings("grid", levels=5), 3) == 125
    assert size(settings("sobol"), 9) == 11_264
    assert size(settings("sobol", second_order=True), 9) == 1024 * 20
    assert size(settings("morris"), 9) == 160
    factors = ISHIGAMI_FACTORS[:2]
    for kind, expected in (("grid", 9), ("sobol", 16 * 4), ("morris", 16 * 3)):
        chosen = settings(kind, n=16, levels=3 if kind == "grid" else 4)
        problem, samples, rows = kind_of(kind).sample(chosen, factors)
        assert len(rows) == expected == size(chosen, 2), kind
        assert (problem is None) == (kind == "grid") and (samples is None) == (kind == "grid")
    assert not hasattr(kind_of("optimize"), "sample")  # a search samples no design


def test_failure_summary_counts_the_failed_rows_by_kind():
    import pandas as pd

    from hammerstudy.study.execute import failure_summary

    frame = pd.DataFrame({"status": ["ok", "weak-regime", "failed", "failed", "failed", "ok"],
                          "error_kind": [None, None, "diverged", "timeout", "diverged", None]})
    assert failure_summary(frame) == "3 failed: diverged 2, timeout 1"
    assert failure_summary(frame[frame["status"] != "failed"]) == ""
    assert failure_summary(pd.DataFrame()) == ""
