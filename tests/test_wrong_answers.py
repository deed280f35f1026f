"""Wrong answers that other tests let through: each behaviour here is checked against a
value the test computes itself (a closed form, a standard's formula, a synthetic orbit,
the analytic Sobol indices), so that a one-line slip in the code under test fails.

* ISO 5349-1 Annex C, ``D_y = 31.8 · A(8)^-1.06``, applied to the run's A(8);
* the measured period of an orbit: a period-2 orbit first found as period 4 is
  reduced to 2, and a period that does not close is labelled ``not_converged``;
* Ishigami's analytic Sobol indices through the real run store and the analysis of a
  Sobol report;
* the value imputed for failed rows: the mean / median of the others;
* resume skips ``weak-regime`` rows;
* the stability verdict on a synthetic period-2 map (multiplier M²), and the
  ``unstable`` label of a known unstable orbit of the model;
* the W_h filter's periodic warm-up on a short record (ISO 5349-1 Table A.2).
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

import hammerstudy as hs
from hammerstudy.kernel.pack import new_record

ROOT = Path(__file__).resolve().parents[1]

#: ISO 5349-1:2001 Annex C, Eq. (C.1): years to 10 % prevalence of finger blanching.
ANNEX_C_COEFFICIENT = 31.8
ANNEX_C_EXPONENT = -1.06

#: Ishigami (a = 7, b = 0.1) analytic indices, Sobol' & Levitan (1999).
ISHIGAMI_S1 = {"x1": 0.3139, "x2": 0.4424, "x3": 0.0}
ISHIGAMI_ST = {"x1": 0.5576, "x2": 0.4424, "x3": 0.2437}


def _annex_c_years(a8: float) -> float:
    return ANNEX_C_COEFFICIENT * a8**ANNEX_C_EXPONENT


def _ishigami(x1, x2, x3, a=7.0, b=0.1):
    return np.sin(x1) + a * np.sin(x2) ** 2 + b * x3**4 * np.sin(x1)


def _study_settings(store_dir: Path, **values):
    from hammerstudy.study.settings import StudySettings

    base = dict(kind="sobol", design="test", name="test", n=8, second_order=False,
                levels=3, trajectories=16, seed=20141, n_jobs=1, num_resamples=100,
                conf_level=0.95, impute="none", store_dir=str(store_dir), progress=False,
                executor="loky", dask_address="", trials=0, optuna_storage="")
    base.update(values)
    return StudySettings(**base)


# --------------------------------------------------------------------------------------
# ISO 5349-1 Annex C on the run's A(8)
# --------------------------------------------------------------------------------------
def test_annex_c_closed_form_itself():
    """The formula written out above reproduces the standard's own anchor: 7 m/s²
    gives about 4 years (Annex C), and 1 m/s² exactly the coefficient."""
    assert _annex_c_years(7.0) == pytest.approx(4.04, abs=0.005)
    assert _annex_c_years(1.0) == ANNEX_C_COEFFICIENT


@pytest.mark.parametrize("daily_hours", [0.5, 2.0, 4.0, 8.0, 12.0])
def test_blanching_years_follow_a8_not_a_hv(daily_hours):
    """``exposure_metrics``: D_y is Annex C of A(8) = a_hv √(T / 8 h) (ISO 5349-1 Eq. 2),
    not of a_hv; the two differ at every T but 8 h."""
    from hammerstudy.metrics.exposure import ExposureSettings, exposure_metrics

    a_hv = 7.37
    a8 = a_hv * math.sqrt(daily_hours / 8.0)
    m = exposure_metrics(a_hv, ExposureSettings(daily_hours=daily_hours, axis_factor=1.0))
    assert m["a8_m_s2"] == pytest.approx(a8, rel=1e-12)
    assert m["years_to_10pct_blanching"] == pytest.approx(_annex_c_years(a8), rel=1e-12)
    assert m["time_to_action_value_h"] == pytest.approx(8.0 * (2.5 / a_hv) ** 2, rel=1e-12)
    assert m["time_to_limit_value_h"] == pytest.approx(8.0 * (5.0 / a_hv) ** 2, rel=1e-12)


def test_the_runs_blanching_years_are_annex_c_of_its_a8():
    """A nominal run at 2 h a day: its A(8) is its a_hw · √(2/8) and its D_y is Annex C
    of that A(8) (with a_hv instead, D_y would be 4^0.53 ≈ 2.1 times shorter)."""
    result = hs.simulate(["exposure.daily_hours=2"])
    a_hw = result.metrics["handle_acc_hw_rms_m_s2"]
    a8 = a_hw * math.sqrt(2.0 / 8.0)
    assert result.metrics["a8_m_s2"] == pytest.approx(a8, rel=1e-12)
    years = result.metrics["years_to_10pct_blanching"]
    assert years == pytest.approx(_annex_c_years(a8), rel=1e-12)
    assert years / _annex_c_years(a_hw) == pytest.approx(4.0**0.53, rel=1e-9)


# --------------------------------------------------------------------------------------
# the measured period: minimal_period and the recheck of the residual
# --------------------------------------------------------------------------------------
WEIGHTS = np.array([1e-3, 1e-3])
TOL = 1e-3
PER_REV = 4


def _swap(x: np.ndarray, drift: float) -> np.ndarray:
    """One revolution of a synthetic map: swap the two states and add ``drift`` to
    both. With no drift every start with x0 != x1 is on a period-2 orbit; with drift
    the orbit does not close: after 2 revolutions it has moved by 2·drift."""
    return np.array([x[1] + drift, x[0] + drift])


class _SwapIntegrator:
    """The interface of ``hammerstudy.sim.integrate.Integrator`` that
    ``orbit.measure_orbit`` uses, over :func:`_swap`."""

    per_rev = PER_REV
    revolution_s = 0.01
    tool = SimpleNamespace(leak_area_m2=1e-7)

    def __init__(self, drift: float = 0.0):
        self.drift = drift
        self.sampled_revs: list[int] = []

    def weights(self, y):
        return WEIGHTS

    def sampled(self, y0, revolutions, stage):
        self.sampled_revs.append(revolutions)
        sections = [np.asarray(y0, dtype=float)]
        for _ in range(revolutions):
            sections.append(_swap(sections[-1], self.drift))
        samples = revolutions * PER_REV + 1
        record = new_record(2, first_sample_s=0.0, sample_step_s=self.revolution_s / PER_REV,
                            samples=samples, count_from_s=0.0, max_onsets=1)
        t = np.arange(samples) / PER_REV  # revolutions; linear between the sections
        for i in range(2):
            record.states[i] = np.interp(t, np.arange(revolutions + 1),
                                         [s[i] for s in sections])
        return record


def _sections(x0, revolutions, drift=0.0):
    out = [np.asarray(x0, dtype=float)]
    for _ in range(revolutions):
        out.append(_swap(out[-1], drift))
    return np.array(out)


def _norm(d):
    return math.sqrt(np.mean((np.asarray(d) / WEIGHTS) ** 2))


@pytest.mark.parametrize(("k", "start", "expected"), [
    (4, [0.0, 0.01], 2),   # a period-2 orbit found as period 4
    (6, [0.0, 0.01], 2),   # ... or as period 6
    (2, [0.0, 0.01], 2),
    (4, [0.005, 0.005], 1),  # a fixed point found as period 4
])
def test_minimal_period_reduces_a_multiple_of_the_period(k, start, expected):
    from hammerstudy.sim.orbit import minimal_period

    sections = _sections(start, k)
    assert _norm(sections[2] - sections[0]) == 0.0  # the orbit closes after 2
    assert minimal_period(sections, k, WEIGHTS, 3 * TOL) == expected


def test_minimal_period_keeps_a_true_period_4():
    """Sections a, b, c, d, a: no divisor of 4 closes it."""
    from hammerstudy.sim.orbit import minimal_period

    a, b, c, d = ([0.0, 0.0], [0.01, 0.0], [0.01, 0.01], [0.0, 0.01])
    sections = np.array([a, b, c, d, a])
    assert minimal_period(sections, 4, WEIGHTS, 3 * TOL) == 4


def _measure(integrator, k, monkeypatch):
    """``orbit.measure_orbit`` (the measured period and its recheck) on the synthetic
    map. Where the measurement reduces each revolution to metrics
    (``measured_revolutions``, which needs a real case), it is replaced by the plain
    sampled span: the period and residual logic stays the module's own."""
    from hammerstudy.sim import orbit

    if hasattr(orbit, "measured_revolutions"):
        def measured(integrator_, state, revolutions, stage="measurement"):
            record = integrator_.sampled(state, revolutions, stage)
            return record, [{"orifice_max": 1.0} for _ in range(revolutions)]

        monkeypatch.setattr(orbit, "measured_revolutions", measured)
    settings = SimpleNamespace(orbit_tolerance=TOL)
    return orbit.measure_orbit(integrator, np.array([0.0, 0.01]), k,
                               np.array([0.5 + 0j]), settings, "test", orbit.Search())


def test_period_2_orbit_found_as_4_is_measured_over_2_revolutions(monkeypatch):
    integrator = _SwapIntegrator()
    steady = _measure(integrator, 4, monkeypatch)
    assert (steady.orbit, steady.period_revs, steady.measured_revs) == ("periodic", 2, 2)
    assert integrator.sampled_revs == [4, 2]  # measured again over the reduced period
    assert steady.record.states.shape[1] == 2 * PER_REV + 1
    assert steady.residual == 0.0
    np.testing.assert_array_equal(steady.sections, [[0.0, 0.01], [0.01, 0.0]])


@pytest.mark.parametrize(("residual_in_tol", "closes"), [(0.0, True), (2.5, True),
                                                        (3.5, False), (10.0, False),
                                                        (1e6, False)])
def test_measured_period_must_close_within_three_tolerances(residual_in_tol, closes,
                                                            monkeypatch):
    """The orbit drifts by ``residual_in_tol`` tolerances over its 2 revolutions; the
    recheck over the measured period accepts at most 3 (docs/model.md, step 5)."""
    drift = 0.5 * residual_in_tol * TOL * WEIGHTS[0]  # 2 revolutions move 2·drift
    integrator = _SwapIntegrator(drift)
    steady = _measure(integrator, 2, monkeypatch)
    expected = _norm(_sections([0.0, 0.01], 2, drift)[2] - [0.0, 0.01])
    assert expected == pytest.approx(residual_in_tol * TOL, rel=1e-9, abs=1e-15)
    assert steady.residual == pytest.approx(expected, rel=1e-9, abs=1e-15)
    if closes:
        assert (steady.orbit, steady.period_revs) == ("periodic", 2)
        assert steady.note == ""
    else:
        assert (steady.orbit, steady.period_revs) == ("not_converged", 0)
        assert "did not close" in steady.note


# --------------------------------------------------------------------------------------
# Ishigami's analytic indices through the run store and the Sobol report's analysis
# --------------------------------------------------------------------------------------
def test_ishigami_closed_form_indices():
    """The literals above from the closed form (a = 7, b = 0.1)."""
    a, b, pi = 7.0, 0.1, math.pi
    v1 = 0.5 * (1 + b * pi**4 / 5) ** 2
    v2 = a**2 / 8
    v13 = b**2 * pi**8 * (1 / 18 - 1 / 50)
    v = v1 + v2 + v13
    assert v1 / v == pytest.approx(ISHIGAMI_S1["x1"], abs=1e-4)
    assert v2 / v == pytest.approx(ISHIGAMI_S1["x2"], abs=1e-4)
    assert (v1 + v13) / v == pytest.approx(ISHIGAMI_ST["x1"], abs=1e-4)
    assert v13 / v == pytest.approx(ISHIGAMI_ST["x3"], abs=1e-4)


N_ISHIGAMI = 1024
ISHIGAMI_SEED = 20240611
METRIC = "handle_acc_hw_rms_m_s2"  # Ishigami's y, stored under a metric a study knows


def _ishigami_record(index: int, row: dict, study_id: str) -> dict:
    from hammerstudy.study.store import record_from_result

    x = {name: float(row[name]) for name in ("x1", "x2", "x3")}
    result = SimpleNamespace(
        info={"config": x, "config_hash": f"ishigami-{index:06d}"},
        regime="working", orbit="periodic", wall_time_s=0.0,
        metrics={METRIC: float(_ishigami(x["x1"], x["x2"], x["x3"]))}, stats={})
    return record_from_result(result, study_id=study_id, sample_index=index)


def test_ishigami_indices_through_the_store_and_the_sobol_report(tmp_path):
    """Every Saltelli row of Ishigami stored as a run-store row, written in a shuffled
    order over several parts (and collected), read back by the study session, and
    analysed by the function that writes a Sobol study's report: its
    ``sobol_indices.csv`` holds the analytic indices. Rows reaching the analysis out
    of sample order would swap x1 and x3."""
    from hammerstudy.kinds import kind_of
    from hammerstudy.study.design import Factor, sobol_design
    from hammerstudy.study.execute import DesignRun
    from hammerstudy.study.session import StudySession
    from hammerstudy.study.study_file import StudyFile

    factors = [Factor(name, -math.pi, math.pi) for name in ("x1", "x2", "x3")]
    problem, samples, rows = sobol_design(factors, N_ISHIGAMI, seed=ISHIGAMI_SEED,
                                          calc_second_order=False)
    settings = _study_settings(tmp_path, n=N_ISHIGAMI, seed=ISHIGAMI_SEED, name="ishigami")
    session = StudySession(study_id="ishigami", root=tmp_path / "ishigami",
                           settings=settings, group_choices={})
    order = np.random.default_rng(7).permutation(len(rows))
    records = [_ishigami_record(int(i), rows[i], "ishigami") for i in order]
    for chunk in np.array_split(np.arange(len(records)), 5)[:3]:  # three parts collected
        session.write([records[j] for j in chunk])
    session.collect()
    for chunk in np.array_split(np.arange(len(records)), 5)[3:]:  # two parts not yet
        session.write([records[j] for j in chunk])
    frame = session.frame()
    assert len(frame) == len(rows)
    study_file = StudyFile(name="ishigami", path=str(tmp_path / "ishigami.yaml"), text="",
                           description="Ishigami through the store", outputs=(METRIC,),
                           overrides=(), factors={})
    run = DesignRun("ishigami", session.root, session.store, settings, study_file, factors,
                    rows, problem, samples, frame)
    kind_of("sobol").report(run)
    table = pd.read_csv(session.root / "sobol_indices.csv")
    table = table[table["metric"] == METRIC].set_index("factor")
    assert sorted(table.index) == ["x1", "x2", "x3"]
    for name in ("x1", "x2", "x3"):
        assert table.loc[name, "S1"] == pytest.approx(ISHIGAMI_S1[name], abs=0.03), name
        assert table.loc[name, "ST"] == pytest.approx(ISHIGAMI_ST[name], abs=0.03), name


# --------------------------------------------------------------------------------------
# imputation: the mean or median of the other rows
# --------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def ishigami_outputs():
    from hammerstudy.study.design import Factor, sobol_design

    factors = [Factor(name, -math.pi, math.pi) for name in ("x1", "x2", "x3")]
    problem, samples, _ = sobol_design(factors, 128, seed=3, calc_second_order=False)
    y = _ishigami(samples[:, 0], samples[:, 1], samples[:, 2])
    return problem, samples, y


FAILED_ROWS = [2, 50, 51, 300, 511]


@pytest.mark.parametrize("how", ["mean", "median"])
def test_sobol_imputes_the_mean_or_median_of_the_other_rows(ishigami_outputs, how):
    """Failed rows imputed by the analysis give exactly the indices of the same output
    with those rows set, here, to the mean (median) of the others; and the note names
    that value."""
    from hammerstudy.study.sensitivity import analyze_sobol

    problem, _, y = ishigami_outputs
    failed = y.copy()
    failed[FAILED_ROWS] = np.nan
    others = np.delete(y, FAILED_ROWS)
    fill = float(np.mean(others) if how == "mean" else np.median(others))
    assert abs(fill) > 1.0  # Ishigami's mean is 3.5: a fill of 0 would show
    filled = y.copy()
    filled[FAILED_ROWS] = fill
    imputed = analyze_sobol(problem, {"y": failed}, impute=how, seed=1, num_resamples=50)["y"]
    by_hand = analyze_sobol(problem, {"y": filled}, seed=1, num_resamples=50)["y"]
    pd.testing.assert_frame_equal(imputed.table, by_hand.table)
    assert imputed.imputed == how and imputed.n_failed == len(FAILED_ROWS)
    assert any(f"{how} of the others ({fill:.6g})" in note for note in imputed.notes)
    assert y.size == 640  # N = 128, first order, 3 factors: 5 of 640 rows is 0.78 %
    assert any(note.startswith("imputed 5 failed/NaN rows of 640 (0.78%) with the")
               for note in imputed.notes), imputed.notes


@pytest.mark.parametrize("how", ["mean", "median"])
def test_morris_imputes_the_mean_or_median_of_the_other_rows(how):
    from hammerstudy.study.design import Factor, morris_design
    from hammerstudy.study.sensitivity import analyze_morris

    factors = [Factor(name, -math.pi, math.pi) for name in ("x1", "x2", "x3")]
    problem, samples, _ = morris_design(factors, trajectories=10, levels=4, seed=4)
    y = _ishigami(samples[:, 0], samples[:, 1], samples[:, 2])
    failed_rows = [1, 17, 30]
    failed = y.copy()
    failed[failed_rows] = np.nan
    others = np.delete(y, failed_rows)
    filled = y.copy()
    filled[failed_rows] = float(np.mean(others) if how == "mean" else np.median(others))
    imputed = analyze_morris(problem, samples, {"y": failed}, impute=how, seed=4,
                             num_resamples=50)["y"]
    by_hand = analyze_morris(problem, samples, {"y": filled}, seed=4, num_resamples=50)["y"]
    pd.testing.assert_frame_equal(imputed, by_hand, check_like=True)


# --------------------------------------------------------------------------------------
# resume skips weak-regime rows
# --------------------------------------------------------------------------------------
def _fake_record(index: int, regime: str, study_id: str = "resume") -> dict:
    from hammerstudy.study.store import record_from_result

    result = SimpleNamespace(info={"config": {"x": float(index)},
                                   "config_hash": f"run-{index:04d}"},
                             regime=regime, orbit="periodic", wall_time_s=0.1,
                             metrics={METRIC: 1.0 + index}, stats={})
    return record_from_result(result, study_id=study_id, sample_index=index)


def test_resume_skips_ok_and_weak_regime_rows_and_retries_failed_ones(tmp_path):
    """Rows stored as ok, weak-regime (sealed, no impact, multi-impact, skipped blows)
    and failed: what a resumed design study skips (``StudySession.stored_indices``)
    and what a resumed sweep skips (``RunStore.completed_run_ids``) are the ok and
    weak-regime rows, not the failed ones."""
    from hammerstudy.study.session import StudySession
    from hammerstudy.study.store import record_failure

    session = StudySession(study_id="resume", root=tmp_path / "resume",
                           settings=_study_settings(tmp_path), group_choices={})
    regimes = {0: "working", 1: "sealed", 2: "no_impact", 3: "multi_impact",
               4: "skipped_blows", 5: "working"}
    records = [_fake_record(i, r) for i, r in regimes.items()]
    assert [r["status"] for r in records] == ["ok", *["weak-regime"] * 4, "ok"]
    records += [record_failure({"x": 6.0}, study_id="resume", sample_index=6,
                               error="boom", run_id_="run-0006")]
    session.write(records[:4])
    session.collect()
    session.write(records[4:])
    assert session.stored_indices() == {0, 1, 2, 3, 4, 5}
    assert session.store.completed_run_ids("resume") == {f"run-{i:04d}" for i in range(6)}


def _study_command(design: Path, store: Path) -> list[str]:
    return [sys.executable, "-m", "hammerstudy", "study=sobol", f"study.design={design}",
            "study.n=4", "study.name=w", f"study.store_dir={store}", "study.progress=false",
            "study.n_jobs=1", f"hydra.run.dir={store}/run"]


WEAK_DESIGN = (
    "description: blow rates where a short window is multi-impact, short runs\n"
    "outputs: [handle_acc_hw_rms_m_s2]\n"
    "overrides: [sim.steady=window, sim.duration_s=0.5, sim.measure_s=0.2]\n"
    "factors:\n"
    "  tool.speed_bpm: [1300.0, 1700.0]\n"
    "  tool.mass_striker_kg: [0.19, 0.21]\n"
)


@pytest.mark.slow
def test_resumed_study_does_not_rerun_its_weak_regime_rows(tmp_path):
    """A 16-run Sobol study whose slow blow rates are multi-impact (weak-regime rows)
    run twice from the command line: the second run stores nothing new — every row is
    the first run's, written once — and says so."""
    design = tmp_path / "weak.yaml"
    design.write_text(WEAK_DESIGN)
    store = tmp_path / "store"
    first = subprocess.run(_study_command(design, store), cwd=ROOT, capture_output=True,
                           text=True, timeout=300)
    assert first.returncode == 0, first.stderr
    rows = pd.read_parquet(store / "w" / "results.parquet").sort_values("sample_index")
    weak = rows[rows["status"] == "weak-regime"]
    assert len(rows) == 16 and len(weak) >= 2 and (rows["status"] == "ok").any()
    assert set(weak["regime"]) <= {"sealed", "no_impact", "multi_impact", "skipped_blows"}
    again = subprocess.run(_study_command(design, store), cwd=ROOT, capture_output=True,
                           text=True, timeout=300)
    assert again.returncode == 0, again.stderr
    assert "16 of 16 runs already stored" in again.stdout + again.stderr
    from hammerstudy.study.store import RunStore

    every = RunStore(store / "w").read("w", dedup=False)
    assert sorted(every["sample_index"]) == list(range(16))  # each row written once
    after = every.sort_values("sample_index").set_index("sample_index")
    before = rows.set_index("sample_index")
    assert (after["finished_at"] == before["finished_at"]).all()
    assert (after["run_id"] == before["run_id"]).all()


# --------------------------------------------------------------------------------------
# the unstable label
# --------------------------------------------------------------------------------------
class _Period2Map:
    """A synthetic Poincaré map with the period-2 orbit {a, b}: ``F(x) = b + M (x - a)``
    near a and ``a + M (x - b)`` near b, so the 2-revolution map has the multipliers
    M² (M diagonal) at the orbit; the interface ``orbit._shoot`` uses."""

    a = np.array([0.0, 0.0])
    b = np.array([0.01, 0.01])
    tool = SimpleNamespace(leak_area_m2=1e-7)  # a leaking chamber: no neutral family

    def __init__(self, m):
        self.m = np.asarray(m, dtype=float)

    def step(self, x):
        if np.linalg.norm(x - self.a) < np.linalg.norm(x - self.b):
            return self.b + self.m * (x - self.a)
        return self.a + self.m * (x - self.b)

    def advance(self, x, k, stage):
        for _ in range(k):
            x = self.step(x)
        return x


@pytest.mark.parametrize(("m", "stable"), [((1.2, 0.5), False), ((0.8, 0.5), True)])
def test_shooting_judges_a_period_2_orbit_by_its_multipliers(m, stable):
    """From 24 revolutions of transient near the orbit, the shooting converges to it
    (to the orbit tolerance) and its dominant multiplier is the largest of M²: 1.44
    (unstable) or 0.64 (stable); the fast mode (0.25) has decayed into the noise."""
    from hammerstudy.sim import orbit

    mapping = _Period2Map(m)
    sections = [mapping.a + np.array([2e-5, 2e-4])]
    for _ in range(24):
        sections.append(mapping.step(sections[-1]))
    note, _shot, found = orbit._shoot(mapping, np.array(sections), 2,
                                      SimpleNamespace(orbit_tolerance=TOL), WEIGHTS)
    assert found is not None, note
    state, multipliers, judged = found[:3]
    assert judged is stable
    assert min(_norm(state - mapping.a), _norm(state - mapping.b)) <= TOL
    assert float(np.abs(multipliers).max()) == pytest.approx(max(m) ** 2, rel=0.01)


def test_a_converged_orbit_with_a_multiplier_outside_the_unit_circle_is_unstable():
    """The 6-DOF bent arm at 50 N push (leak-free) converges to a period-2 orbit whose largest
    Floquet multiplier has modulus ~1.46 (docs/model.md): the label is ``unstable``,
    not ``periodic``, and the motion measured is not that orbit — its sections do not
    repeat every 2 revolutions."""
    from hammerstudy.sim.run import _integrator
    from hammerstudy.sim.shooting import scaled_norm

    # the thesis's leak-free chamber, where docs/model.md finds it
    case = hs.default_case(["hav=adewusi_6dof_p50"])
    result = hs.simulate_case(case)
    assert result.orbit == "unstable"
    assert result.regime == "working"
    assert result.period_revs == 2
    modulus = float(np.abs(result.floquet_multipliers).max())
    assert modulus > 1.0
    assert result.metrics["max_floquet_modulus"] == pytest.approx(modulus, rel=1e-9)
    assert result.stable is False
    attempts = result.starts[0]["attempts"]
    assert any(a.startswith("k=2: converged") for a in attempts), attempts
    # the measured window: a period-2 orbit would repeat every 2 revolutions to within
    # the 3 tolerances a periodic orbit is accepted at; this motion misses by far more
    sections = result.states[:: result.info["samples_per_revolution"]]
    assert len(sections) >= 4
    weights = _integrator(case)[0].weights(sections[0])
    misses = [scaled_norm(sections[j + 2] - sections[j], weights)
              for j in range(len(sections) - 2)]
    assert min(misses) > 10 * case.settings.orbit_tolerance, misses


# --------------------------------------------------------------------------------------
# the W_h filter's periodic warm-up
# --------------------------------------------------------------------------------------
#: (exact one-third-octave centre [Hz], ISO 5349-1 Table A.2 band factor as printed)
TABLE_A2_ROWS = [(10 ** 0.8, 0.727), (10 ** 1.5, 0.519), (10 ** 2.0, 0.160)]


@pytest.mark.parametrize(("frequency_hz", "table_a2"), TABLE_A2_ROWS)
def test_filter_on_two_periods_gives_the_table_a2_factor(frequency_hz, table_a2):
    """A steady sine of amplitude A over only two of its periods (0.02–0.32 s, shorter
    than the filter's slowest time constant): the time-domain W_h r.m.s. is
    A/√2 · W_h(f) of Table A.2 within 1 %. A filter started from rest is 4–17 % off
    on such a record; only the warm-up over the record's own periodic extension
    gives the steady state."""
    from hammerstudy.metrics import apply_wh_filter, weighted_rms

    per_period = round(20_000.0 / frequency_hz)
    fs_hz = frequency_hz * per_period  # a whole number of samples per period, ~20 kHz
    amplitude = 2.0
    t = np.arange(2 * per_period) / fs_hz
    signal = amplitude * np.sin(2 * np.pi * frequency_hz * t + 0.3)
    expected = amplitude / math.sqrt(2.0) * table_a2
    assert weighted_rms(signal, fs_hz, method="filter") == pytest.approx(expected, rel=0.01)
    weighted = apply_wh_filter(signal, fs_hz, periodic=True)
    assert math.sqrt(np.mean(weighted**2)) == pytest.approx(expected, rel=0.01)
    # the steady state is periodic: the output over the second period repeats the first
    np.testing.assert_allclose(weighted[per_period:], weighted[:per_period],
                               atol=1e-3 * amplitude)


# --------------------------------------------------------------------------------------
# the stall verdict and the attractor comparison (mutation benchmark survivors)
# --------------------------------------------------------------------------------------
def test_stall_verdict_does_not_depend_on_how_often_it_is_judged():
    """The motion's stall is judged at every stretch boundary from the start: judged
    once over the whole sequence, or after every stretch as the run grows it (what
    ``steady_state`` does), it falls at the same section. A sequence whose repeats
    tighten (the amplitude halves every 4 sections) and then stop tightening."""
    from hammerstudy.sim.orbit import (
        DETECTION_WINDOW,
        STALLED_STRETCHES,
        STRETCH_REVOLUTIONS,
        _Stall,
    )

    max_period = 4
    first = DETECTION_WINDOW + max_period
    n = first + STRETCH_REVOLUTIONS * 12
    rng = np.random.default_rng(5)
    amplitude = 0.5 ** (np.minimum(np.arange(n + 1), 48) / 4.0)
    sections = rng.standard_normal((n + 1, 3)) * amplitude[:, None]

    def unit_weights(state):
        return np.ones_like(state)

    once = _Stall()
    once.update(sections, unit_weights, max_period)
    grown = _Stall()
    for end in range(first, n + 1, STRETCH_REVOLUTIONS):
        grown.update(sections[: end + 1], unit_weights, max_period)
    assert once.at is not None and once.at > 48  # it stalls after the tightening ends
    assert once.at <= 48 + (STALLED_STRETCHES + 2) * STRETCH_REVOLUTIONS
    assert (grown.at, grown.stalled, grown.judged) == (once.at, once.stalled, once.judged)


def _orbit(label: str, sections, multipliers=(0.5,)) -> SimpleNamespace:
    return SimpleNamespace(orbit=label, period_revs=1, sections=np.atleast_2d(sections),
                           floquet_multipliers=np.asarray(multipliers, dtype=complex))


@pytest.mark.parametrize(("distance", "same"), [(0.0195, True), (0.0205, False)])
def test_two_periodic_orbits_are_one_attractor_within_10_tol_over_1_minus_mu(distance, same):
    """Reach 10 x tol / (1 - |mu|): tol 1e-3 and |mu| 0.5 give 0.02 (unit weights)."""
    from hammerstudy.sim.orbit import same_attractor

    a = _orbit("periodic", [0.0, 0.0, 0.0])
    b = _orbit("periodic", [distance] * 3)
    assert same_attractor(a, b, np.ones(3), 1e-3, {}, {}) is same
    assert same_attractor(a, _orbit("periodic", [0.0] * 3, (0.5,)), np.ones(3), 1e-3, {}, {})


@pytest.mark.parametrize(("change", "ci95", "same"), [
    (0.0, 0.0, True), (0.009, 0.0, True), (0.011, 0.0, False), (0.03, 0.05, True)])
def test_two_motions_without_a_period_are_one_attractor_within_1_percent_or_their_cis(
        change, ci95, same):
    """a_hw and the P_UC maximum within 1 % of the first, or within the two 95 %
    half-widths added in quadrature."""
    from hammerstudy.sim.orbit import same_attractor

    a, b = _orbit("chaotic", [0.0] * 3, ()), _orbit("quasi_periodic", [1.0] * 3, ())
    first = {"handle_acc_hw_rms_m_s2": 5.0, "p_uc_max_pa": 5e5,
             "handle_acc_hw_rms_m_s2_ci95": 5.0 * ci95, "p_uc_max_pa_ci95": 5e5 * ci95}
    second = {"handle_acc_hw_rms_m_s2": 5.0 * (1 + change), "p_uc_max_pa": 5e5 * (1 + change)}
    assert same_attractor(a, b, np.ones(3), 1e-3, first, second) is same
    assert same_attractor(a, _orbit("periodic", [0.0] * 3), np.ones(3), 1e-3, first,
                          first) is False  # a periodic orbit is not a motion without one


def test_a_settle_budget_that_runs_out_is_measured_as_not_converged():
    """sim.max_settle_s of one stretch (8 revolutions at 1830 bpm), shorter than the
    period detection needs: the run stops settling there, measures the motion as it is
    and labels it not converged, saying why (it does not go on looking). A leaking
    chamber, whose trapped air settles slowly, so that the 2-s measurement does not
    find the period either (the leak-free nominal closes its orbit within it)."""
    result = hs.simulate(["sim.transient_s=0.05", "sim.max_settle_s=0.05",
                          "tool.leak_area_m2=3e-7"])
    assert (result.orbit, result.period_revs) == ("not_converged", 0)
    assert result.info["note"].startswith("still settling after sim.max_settle_s = 0.05 s")
    assert result.stats["transient_revs"] == 8.0
    assert result.stats.get("shooting_revs", 0.0) == 0.0


def test_a_period_1_orbit_repeats_every_revolution_and_holds_the_chambers_air():
    """A period-1 orbit (1600 bpm): its revolutions are all the same revolution, so
    their spread and drift are 0; the chamber's air mass is the mean of rho A_UC x over
    the period, from the series."""
    result = hs.simulate(["tool.speed_bpm=1600"])
    assert (result.orbit, result.period_revs) == ("periodic", 1)
    assert result.metrics["cycle_repeat_error"] == 0.0
    assert result.metrics["cycle_drift"] == 0.0
    series = result.series
    area = hs.default_case(["tool.speed_bpm=1600"]).tool.upper_chamber_area_m2
    mass_mg = 1e6 * float((series["upper_chamber_density_kg_m3"] * area
                           * series["chamber_length_m"]).mean())
    assert result.metrics["chamber_air_mass_mg"] == pytest.approx(mass_mg, rel=1e-3)
