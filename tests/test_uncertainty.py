"""study=uncertainty: the sample reproduces its marginals, bit for bit whatever the
workers; the probability intervals cover the truth of a closed-form model at their
nominal rate; the surrogate beats plain Monte Carlo on a smooth model and is flagged on
a jump; bad input is one line naming the factor."""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from hammerstudy.study.distributions import (
    parse_uncertain_factor,
    sample_uncertain,
)
from hammerstudy.study.surrogate import fit_surrogate, surrogate_exceedance
from hammerstudy.study.uncertainty_analysis import (
    bootstrap_statistics,
    dkw_halfwidth,
    exceedance,
    rows_needed,
    wilson_interval,
)


def _factor(name, body, nominal=1.0, is_group=False):
    return parse_uncertain_factor(name, body, nominal=nominal, is_group=is_group,
                                  where="study file test.yaml")


# ------------------------------------------------------------------ sampling
MARGINALS = {
    "a.normal": ({"distribution": "normal", "mean": 0.2, "sd": 0.01}, 0.2),
    "a.relative": ({"distribution": "normal", "relative": True, "sd": 0.05}, 4.0),
    "a.lognormal": ({"distribution": "lognormal", "median": 1.0e7, "sigma": 0.2}, 1.0e7),
    "a.truncnormal": ({"distribution": "truncnormal", "mean": 1.0, "sd": 0.1, "low": 0.9,
                       "high": 1.25}, 1.0),
    "a.uniform": ({"distribution": "uniform", "low": 2.0, "high": 6.0}, 4.0),
    "a.triangular": ({"distribution": "triangular", "low": 1700, "mode": 1830,
                      "high": 1900}, 1830.0),
}


def _marginal_factors():
    return [_factor(k, body, nominal) for k, (body, nominal) in MARGINALS.items()]


def test_sample_reproduces_each_marginal_at_the_design_size():
    """A KS test of every continuous marginal against its scipy.stats CDF (written out
    here, not taken from the factor), and the option shares of a discrete factor."""
    factors = _marginal_factors()
    group = _factor("hav", {"distribution": "discrete",
                            "options": {"p50": 0.3, "p75": 0.7}}, "p75", is_group=True)
    sample = sample_uncertain([*factors, group], 1024, seed=7)
    truth = {
        "a.normal": stats.norm(0.2, 0.01).cdf,
        "a.relative": stats.norm(4.0, 0.2).cdf,
        "a.lognormal": stats.lognorm(0.2, scale=1.0e7).cdf,
        "a.truncnormal": stats.truncnorm(-1.0, 2.5, loc=1.0, scale=0.1).cdf,
        "a.uniform": stats.uniform(2.0, 4.0).cdf,
        "a.triangular": stats.triang(130 / 200, loc=1700, scale=200).cdf,
    }
    for name, cdf in truth.items():
        values = np.array([row[name] for row in sample.rows])
        test = stats.kstest(values, cdf)
        assert test.pvalue > 0.01, name
        # A scrambled Sobol' sample of 2^m points puts one point in each interval
        # [k, k + 1) / 2^m of every coordinate, so its KS distance is at most 1 / n: a
        # far stronger check than the test's (which a 20 % error in a spread passes).
        assert test.statistic <= 1.0 / len(values) + 1e-9, name
    share = np.mean([row["hav"] == "p75" for row in sample.rows])
    assert share == pytest.approx(0.7, abs=2 / 1024)  # a balanced 2^10-point sample


def test_same_seed_same_sample_bit_for_bit():
    factors = _marginal_factors()
    a = sample_uncertain(factors, 256, seed=3)
    b = sample_uncertain(factors, 256, seed=3)
    c = sample_uncertain(factors, 256, seed=4)
    assert a.rows == b.rows
    assert np.array_equal(a.u, b.u)
    assert a.rows != c.rows


def test_sample_needs_a_power_of_two():
    with pytest.raises(ValueError, match="study.n = 100 is not a power of two"):
        sample_uncertain(_marginal_factors(), 100, seed=0)


# ------------------------------------------------------------------ probabilities
def test_wilson_interval_matches_its_closed_form():
    """Wilson (1927): centre (k + z²/2) / (n + z²), half-width z sqrt(n) / (n + z²) *
    sqrt(p q + z² / (4 n)); 10 of 40 at 95 %."""
    z = stats.norm.ppf(0.975)
    k, n = 10, 40
    p = k / n
    centre = (k + z * z / 2) / (n + z * z)
    half = z * math.sqrt(n) / (n + z * z) * math.sqrt(p * (1 - p) + z * z / (4 * n))
    assert wilson_interval(k, n, 0.95) == pytest.approx((centre - half, centre + half),
                                                        rel=1e-12)


def test_rows_needed_from_the_binomial_width():
    """At p = 0.5 the half-width 1.96 sqrt(p q / n) reaches 0.02 at n = 2401: the next
    power of two is 4096. A converged probability needs nothing more."""
    assert rows_needed(32, 64) == 4096
    assert rows_needed(512, 4096) is None


def test_dkw_band_value():
    assert dkw_halfwidth(100, 0.95) == pytest.approx(math.sqrt(math.log(40.0) / 200.0))


def _lognormal_exceedance_truth(sigma: float, threshold: float) -> float:
    return float(stats.norm.sf(math.log(threshold) / sigma))


def test_exceedance_interval_covers_a_lognormal_truth_at_its_nominal_rate():
    """Y = exp(X), X ~ N(0, 0.5²): P(Y > 1.3) in closed form. Over 400 independent
    samples of 64 rows the 95 % Wilson interval covers it at the nominal rate (within
    3 binomial sd), and over 200 scrambled Sobol' samples at least at that rate (a
    scrambled net varies less than independent rows)."""
    sigma, threshold = 0.5, 1.3
    truth = _lognormal_exceedance_truth(sigma, threshold)
    rng = np.random.default_rng(11)
    covered = []
    for _ in range(400):
        y = np.exp(sigma * rng.standard_normal(64))
        e = exceedance(y, None, threshold)
        covered.append(e.low <= truth <= e.high)
    rate = np.mean(covered)
    assert abs(rate - 0.95) <= 3 * math.sqrt(0.95 * 0.05 / 400), rate
    factor = _factor("x.y", {"distribution": "lognormal", "median": 1.0, "sigma": sigma})
    qmc = [exceedance(np.array([r["x.y"] for r in sample_uncertain([factor], 64, s).rows]),
                      None, threshold) for s in range(200)]
    assert np.mean([e.low <= truth <= e.high for e in qmc]) >= 0.95 - 3 * math.sqrt(
        0.95 * 0.05 / 200)


def test_bootstrap_intervals_cover_lognormal_moments():
    """The percentile-bootstrap intervals of the mean (exp(s²/2)) and of the median
    (1) of a lognormal cover them at about their nominal rate over independent samples
    (the percentile bootstrap under-covers a little at n = 128: at least 88 %)."""
    sigma = 0.4
    rng = np.random.default_rng(5)
    hits = {"mean": [], "q50": []}
    truth = {"mean": math.exp(sigma**2 / 2), "q50": 1.0}
    for i in range(150):
        table = bootstrap_statistics(np.exp(sigma * rng.standard_normal(128)),
                                     num_resamples=400, conf_level=0.95, seed=i)
        for k in hits:
            hits[k].append(table.loc[k, "low"] <= truth[k] <= table.loc[k, "high"])
    for k, v in hits.items():
        assert 0.88 <= np.mean(v) <= 1.0, (k, np.mean(v))


def test_undecided_rows_widen_the_bounds():
    """A failed row and a row within its own half-width of the threshold are counted
    as undecided; the others decide."""
    values = np.array([1.0, 3.0, 2.55, np.nan])
    half = np.array([0.0, 0.0, 0.1, 0.0])
    e = exceedance(values, half, 2.5)
    assert (e.exceeding, e.ran, e.undecided) == (2, 3, 2)
    assert (e.bound_low, e.bound_high) == (0.25, 0.75)


# ------------------------------------------------------------------ surrogate
def _surrogate_vs_direct(function, threshold: float, truth: float, seed: int):
    factors = [_factor(f"x.x{i}", {"distribution": "normal", "mean": 0.0, "sd": 1.0})
               for i in range(3)]
    sample = sample_uncertain(factors, 64, seed)
    X = sample.matrix()
    y = function(X)
    direct = exceedance(y, None, threshold)
    surrogate = fit_surrogate(X, y, seed=seed)
    fresh = sample_uncertain(factors, 2**15, seed + 1000).matrix()
    estimate = surrogate_exceedance(surrogate, fresh, threshold,
                                    direct_interval=(direct.low, direct.high),
                                    not_working_share=0.0)
    return direct.p - truth, estimate


@pytest.mark.slow
def test_surrogate_beats_monte_carlo_on_a_smooth_model():
    """y = exp(0.5 x1 + 0.3 x2) with standard normal inputs is lognormal: P(y > 2) =
    Q(ln 2 / sqrt(0.34)). At 64 rows the surrogate's estimate is far closer than the
    direct one, and trusted."""
    truth = float(stats.norm.sf(math.log(2.0) / math.sqrt(0.34)))
    direct_errors, surrogate_errors = [], []
    for seed in range(3):
        direct_error, estimate = _surrogate_vs_direct(
            lambda X: np.exp(0.5 * X[:, 0] + 0.3 * X[:, 1]), 2.0, truth, seed)
        direct_errors.append(direct_error)
        surrogate_errors.append(estimate.p - truth)
        assert estimate.trusted, estimate.flags
    rms = lambda e: math.sqrt(np.mean(np.square(e)))  # noqa: E731
    assert rms(surrogate_errors) < rms(direct_errors) / 3, (surrogate_errors, direct_errors)


@pytest.mark.slow
def test_surrogate_is_flagged_on_a_jump():
    """y = x1 + 3 [x2 > 0.3] jumps across the threshold: flagged every time."""
    for seed in range(3):
        _, estimate = _surrogate_vs_direct(lambda X: X[:, 0] + 3.0 * (X[:, 1] > 0.3), 2.0,
                                           0.0, seed)
        assert not estimate.trusted
        assert any("wrong side" in flag or "R²" in flag for flag in estimate.flags)


@pytest.mark.slow
def test_surrogate_is_flagged_when_rows_are_not_working():
    factors = [_factor("x.x", {"distribution": "uniform", "low": 0.0, "high": 1.0})]
    X = sample_uncertain(factors, 32, 0).matrix()
    surrogate = fit_surrogate(X, 1.0 + X[:, 0], seed=0)
    estimate = surrogate_exceedance(surrogate, X, 1.5, direct_interval=(0.3, 0.7),
                                    not_working_share=0.1)
    assert not estimate.trusted and "not working" in estimate.flags[0]


# ------------------------------------------------------------------ bad input
BAD_FACTORS = {
    "missing parameter": ("tool.mass_striker_kg: {distribution: normal, relative: true}",
                          "factors.tool.mass_striker_kg: normal needs sd"),
    "negative parameter": ("tool.mass_striker_kg: {distribution: normal, sd: -0.01}",
                           "factors.tool.mass_striker_kg.sd = -0.01 is not allowed: must be "
                           "> 0"),
    "bounds outside the declared range": (
        "tool.mass_striker_kg: {distribution: truncnormal, relative: true, sd: 0.5, "
        "low: -0.5, high: 1.5}",
        "factors.tool.mass_striker_kg: truncnormal(mean 0.20262, sd 0.10131, low -0.10131, "
        "high 0.30393): bound -0.10131 is outside the parameter's declared range"),
    "normal reaching outside the range": (
        "tool.mass_striker_kg: {distribution: normal, relative: true, sd: 0.5}",
        "use a truncnormal with bounds inside it"),
    "probabilities not summing to 1": (
        "hav: {distribution: discrete, options: {adewusi_6dof_p50: 0.5, "
        "adewusi_6dof_p75: 0.6}}",
        "factors.hav.options: the probabilities sum to 1.1, not 1"),
    "unknown option": (
        "hav: {distribution: discrete, options: {adewusi_6dof_p50: 0.5, "
        "adewusi_6dof_p99: 0.5}}",
        "factors.hav.options: unknown hav option 'adewusi_6dof_p99': available options"),
    "unknown distribution": ("tool.mass_striker_kg: {distribution: gamma, sd: 1}",
                             "distribution = 'gamma' is not known"),
    "a range instead of a distribution": ("tool.mass_striker_kg: [0.19, 0.21]",
                                          "needs a distribution, not a range"),
    "continuous integer parameter": (
        "tool.orifice_count: {distribution: uniform, low: 1, high: 4}",
        "is an integer parameter"),
    "factor also fixed in overrides": (
        "tool.speed_bpm: {distribution: uniform, low: 1700, high: 1900}\n"
        "overrides: [tool.speed_bpm=1830]",
        "draws it in every row: the override would be ignored"),
}


def _study_file(tmp_path: Path, factor_line: str) -> Path:
    factors, _, overrides = factor_line.partition("\noverrides: ")
    path = tmp_path / "bad.yaml"
    path.write_text("description: bad\n"
                    f"overrides: {overrides or '[]'}\n"
                    "factors:\n"
                    f"  {factors}\n"
                    "  exposure.daily_hours: {distribution: uniform, low: 2, high: 6}\n")
    return path


@pytest.mark.parametrize("case", list(BAD_FACTORS))
def test_bad_uncertain_factor_is_one_line(case, tmp_path):
    from hammerstudy.app.precheck import precheck

    line, expected = BAD_FACTORS[case]
    path = _study_file(tmp_path, line)
    with pytest.raises(ValueError) as info:
        precheck(["study=uncertainty", f"study.design={path}",
                  f"study.store_dir={tmp_path / 'store'}"], multirun=False)
    message = str(info.value)
    assert "\n" not in message and expected in message, message
    assert "study file" in message
    assert not (tmp_path / "store").exists()


def test_keys_uncertainty_ignores_are_refused():
    from hammerstudy.app.precheck import precheck

    with pytest.raises(ValueError, match="study.levels has no effect with study=uncertainty"):
        precheck(["study=uncertainty", "study.levels=5"], multirun=False)


# ------------------------------------------------------------------ the study itself
TINY = """\
description: tolerances on two parameters, two push forces, 2-6 h a day
outputs: [handle_acc_hw_rms_m_s2, blow_energy_j]
overrides: [sim.steady=window, sim.duration_s=0.5, sim.measure_s=0.2]
factors:
  tool.mass_striker_kg: {distribution: normal, relative: true, sd: 0.02}
  tool.orifice_diameter_m: {distribution: truncnormal, relative: true, sd: 0.02, low: 0.95,
                            high: 1.05}
  exposure.daily_hours: {distribution: uniform, low: 2, high: 6}
  hav: {distribution: discrete, options: {adewusi_6dof_p50: 0.5, adewusi_6dof_p75: 0.5}}
"""


def _run_study(tmp_path: Path, n_jobs: int, n: int = 16) -> pd.DataFrame:
    design = tmp_path / "tiny.yaml"
    design.write_text(TINY)
    store = tmp_path / f"store{n_jobs}"
    done = subprocess.run(
        [sys.executable, "-m", "hammerstudy", "study=uncertainty", f"study.design={design}",
         f"study.n={n}", f"study.n_jobs={n_jobs}", f"study.store_dir={store}",
         "study.progress=false", f"hydra.run.dir={tmp_path / 'run'}"],
        capture_output=True, text=True, timeout=600,
        env={**os.environ, "PYTHONHASHSEED": "0"})
    assert done.returncode == 0, done.stderr[-2000:]
    (root,) = store.iterdir()
    return pd.read_parquet(root / "results.parquet").sort_values("sample_index")


@pytest.fixture(scope="module")
def tiny_runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("uncertainty")
    return tmp, _run_study(tmp, 1), _run_study(tmp, 2)


@pytest.mark.slow
def test_rows_are_bit_identical_whatever_the_worker_count(tiny_runs):
    _, one, two = tiny_runs
    metrics = [c for c in one.columns if c.endswith(("_m_s2", "_j", "_n", "_pa"))]
    assert metrics
    for column in [*metrics, "regime", "orbit", "run_id", "group.hav"]:
        assert one[column].tolist() == two[column].tolist(), column


@pytest.mark.slow
def test_rows_run_the_drawn_values_and_options(tiny_runs):
    """Each stored row holds the sample's values and option, and its A(8) is its a_hw
    at its own daily hours (ISO 5349-1 Eq. 2, computed here)."""
    from hammerstudy.study.distributions import sample_uncertain as sample
    from hammerstudy.study.uncertainty import uncertainty_plan  # noqa: F401 - importable

    tmp, rows, _ = tiny_runs
    from hammerstudy import default_case

    case = default_case()
    factors = [
        _factor("tool.mass_striker_kg", {"distribution": "normal", "relative": True,
                                         "sd": 0.02}, case.numeric("tool.mass_striker_kg")),
        _factor("tool.orifice_diameter_m", {"distribution": "truncnormal", "relative": True,
                                            "sd": 0.02, "low": 0.95, "high": 1.05},
                case.numeric("tool.orifice_diameter_m")),
        _factor("exposure.daily_hours", {"distribution": "uniform", "low": 2, "high": 6},
                4.0),
        _factor("hav", {"distribution": "discrete", "options": {
            "adewusi_6dof_p50": 0.5, "adewusi_6dof_p75": 0.5}}, "adewusi_6dof_p75",
            is_group=True),
    ]
    drawn = sample(factors, 16, 20141).rows
    assert rows["group.hav"].tolist() == [r["hav"] for r in drawn]
    np.testing.assert_allclose(rows["cfg.exposure.daily_hours"], [r["exposure.daily_hours"]
                                                                  for r in drawn], rtol=1e-12)
    np.testing.assert_allclose(rows["cfg.tool.mass_striker_kg"],
                               [r["tool.mass_striker_kg"] for r in drawn], rtol=1e-12)
    a8 = rows["handle_acc_hw_rms_m_s2"] * np.sqrt(rows["cfg.exposure.daily_hours"] / 8.0)
    np.testing.assert_allclose(rows["a8_m_s2"], a8, rtol=1e-12)
    assert rows.groupby("group.hav")["cfg.hav.push_n"].nunique().eq(1).all()
    assert rows["cfg.hav.push_n"].nunique() == 2


@pytest.mark.slow
def test_report_probabilities_are_the_rows_counts(tiny_runs):
    """The report's exceedance table is the share of stored rows over each EU value,
    with the Wilson interval of that count."""
    tmp, rows, _ = tiny_runs
    (root,) = (tmp / "store1").iterdir()
    report = (root / "report.md").read_text()
    table = pd.read_csv(root / "reports" / "exceedance.csv").set_index("event")
    for threshold in (2.5, 5.0):
        k = int((rows["a8_m_s2"] > threshold).sum())
        record = table.loc[f"a8>{threshold:g}"]
        assert record["exceeding"] == k and record["ran"] == len(rows)
        low, high = wilson_interval(k, len(rows))
        assert (record["low"], record["high"]) == pytest.approx((low, high))
        assert f"{k} of {len(rows)}" in report
    assert (root / "ecdf_a8_m_s2.png").stat().st_size > 10_000
    assert "not converged: raise study.n to about" in report  # 16 rows cannot be


@pytest.mark.slow
def test_report_breaks_the_rows_down_by_option(tiny_runs):
    """The breakdown per push force is the stored rows' counts per option, and the
    ranking measures the group by its options, not by an index."""
    tmp, rows, _ = tiny_runs
    (root,) = (tmp / "store1").iterdir()
    report = (root / "report.md").read_text()
    assert "## Breakdown by option" in report and "## Effects that reverse" in report
    table = pd.read_csv(root / "reports" / "breakdown.csv").set_index("option")
    for option, group in rows.groupby("group.hav"):
        assert table.loc[option, "rows"] == len(group)
        assert table.loc[option, "exceeding_5"] == int((group["a8_m_s2"] > 5.0).sum())
        assert table.loc[option, "mean"] == pytest.approx(group["a8_m_s2"].mean())
    ranking = pd.read_csv(root / "reports" / "ranking.csv").set_index("factor")
    assert ranking.loc["hav", "test"] == "options"
