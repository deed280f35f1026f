"""Sobol' indices from a sparse polynomial chaos expansion (``study.estimator=pce``,
:mod:`hammerstudy.study.chaos`, :mod:`hammerstudy.study.chaos_sobol`).

The checks compare against closed forms (Ishigami & Homma 1990: the exact indices of
``sin x1 + 7 sin² x2 + 0.1 x3⁴ sin x1``; the variance of a sum of independent terms)
and against OpenTURNS's own ``FunctionalChaosSobolIndices``; every threshold that
decides whether an expansion is trusted is tested on each side.
"""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from hammerstudy.study.chaos import Marginal, cross_validated_r2, fit_chaos
from hammerstudy.study.chaos_sobol import (
    JUMP_CONCENTRATION,
    LOW_CV_R2,
    MAX_JUMP_SHARE,
    MAX_NOT_WORKING_SHARE,
    MIN_CV_R2,
    NOT_WORKING,
    REGIME_JUMP,
    _flags,
    chaos_sobol,
    regime_jumps,
)
from hammerstudy.study.design import Factor, sobol_points_design
from hammerstudy.study.sensitivity import ISHIGAMI_ANALYTIC, ISHIGAMI_BOUNDS, ishigami

ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]
ISHIGAMI = [Factor(f"x{i}", *ISHIGAMI_BOUNDS) for i in (1, 2, 3)]


def _ishigami(n: int, seed: int = 7):
    problem, samples, _ = sobol_points_design(ISHIGAMI, n, seed)
    return problem, samples, ishigami(samples)


def test_the_ishigami_indices_from_128_points_within_0_02():
    """The issue's check: S1 and ST of Ishigami's function (a = 7, b = 0.1) within 0.02
    of the exact values (S1 = 0.3139, 0.4424, 0; ST = 0.5576, 0.4424, 0.2437) from 128
    Sobol' points (<= 200), each exact value inside its interval widened by 0.02, and the
    expansion trusted with a cross-validated R² above 0.99."""
    problem, samples, y = _ishigami(128)
    r = chaos_sobol("y", problem, samples, y, target_half_width=0.1, num_resamples=20)
    for i, factor in enumerate(("x1", "x2", "x3")):
        for what in ("S1", "ST"):
            exact = ISHIGAMI_ANALYTIC[what][i]
            assert r.table.loc[factor, what] == pytest.approx(exact, abs=0.02), (what, factor)
            assert r.bounds.loc[factor, f"{what}_low"] - 0.02 <= exact \
                <= r.bounds.loc[factor, f"{what}_high"] + 0.02
    assert r.cv_r2 > 0.99 and r.loo_error < 0.01
    assert r.trusted and r.saltelli_n is None


def test_the_indices_from_the_coefficients_are_openturns_own():
    """:meth:`ChaosExpansion.sobol` (sums of squared coefficients, Sudret 2008) gives
    what OpenTURNS's ``FunctionalChaosSobolIndices`` computes from the same result."""
    import openturns as ot

    _, samples, y = _ishigami(64)
    e = fit_chaos(samples, y, [Marginal("uniform", *ISHIGAMI_BOUNDS)] * 3)
    first, total = e.sobol()
    theirs = ot.FunctionalChaosSobolIndices(e._result)
    for i in range(3):
        assert first[i] == pytest.approx(theirs.getSobolIndex(i), abs=1e-12)
        assert total[i] == pytest.approx(theirs.getSobolTotalIndex(i), abs=1e-12)
    assert e.mean == pytest.approx(float(np.mean(y)), abs=0.5)


def test_a_linear_function_has_its_closed_form_indices():
    """y = 2 x1 + x2 over uniforms on [0, 1]: S1 = ST = 4/5 and 1/5, the mean 1.5, the
    variance 5/12, from the coefficients."""
    _, samples, _ = sobol_points_design([Factor("a", 0, 1), Factor("b", 0, 1)], 32, 1)
    y = 2 * samples[:, 0] + samples[:, 1]
    e = fit_chaos(samples, y, [Marginal("uniform", 0, 1)] * 2)
    first, total = e.sobol()
    np.testing.assert_allclose(first, [0.8, 0.2], atol=1e-9)
    np.testing.assert_allclose(total, [0.8, 0.2], atol=1e-9)
    assert e.mean == pytest.approx(1.5, abs=1e-9)
    assert e.variance == pytest.approx(5 / 12, abs=1e-9)


def test_the_bootstrap_does_not_depend_on_the_workers():
    """Same seed, one or two workers: the same intervals, bit for bit."""
    problem, samples, y = _ishigami(32)
    a = chaos_sobol("y", problem, samples, y, target_half_width=0.1, num_resamples=8,
                    n_jobs=1, conditional=False)
    b = chaos_sobol("y", problem, samples, y, target_half_width=0.1, num_resamples=8,
                    n_jobs=2, conditional=False)
    pd.testing.assert_frame_equal(a.bounds, b.bounds, check_exact=True)


def test_the_bootstrap_interval_covers_a_noisy_linear_model():
    """y = x1 + x2 / 2 + noise (sd 0.1) over uniforms on [0, 1], 64 points: the model's
    S1 are 0.8 and 0.2 (the noise is not a factor's); each percentile interval covers
    them and is not a point (the residual bootstrap resamples the noise)."""
    factors = [Factor("a", 0, 1), Factor("b", 0, 1)]
    problem, samples, _ = sobol_points_design(factors, 64, 5)
    y = samples[:, 0] + 0.5 * samples[:, 1] + np.random.default_rng(1).normal(0, 0.1, 64)
    r = chaos_sobol("y", problem, samples, y, target_half_width=0.1, num_resamples=50,
                    conditional=False)
    for factor, exact in (("a", 0.8), ("b", 0.2)):
        low, high = r.bounds.loc[factor, "S1_low"], r.bounds.loc[factor, "S1_high"]
        assert low <= exact <= high, (factor, low, high)
        assert high - low > 0.01


# ------------------------------------------------------------------ trust rules
def test_each_trust_threshold_on_each_side():
    """At the thresholds nothing is flagged; just past each, its code."""
    at = {"regime=sealed": (MAX_JUMP_SHARE, 10.0), "orbit=chaotic": (0.5, JUMP_CONCENTRATION
                                                                     - 1e-6)}
    assert _flags(MIN_CV_R2, MAX_NOT_WORKING_SHARE, at, {}) == ()
    past = _flags(MIN_CV_R2 - 1e-6, MAX_NOT_WORKING_SHARE + 1e-6,
                  {"regime=sealed": (MAX_JUMP_SHARE + 1e-6, JUMP_CONCENTRATION)},
                  {"regime=sealed": ["tool.x"]})
    assert [f.code for f in past] == [LOW_CV_R2, NOT_WORKING, REGIME_JUMP]
    assert "`tool.x`" in past[2].text and "sealed" in past[2].text
    assert _flags(math.nan, 0.0, {}, {})[0].code == LOW_CV_R2


@pytest.mark.parametrize("step", ["corner", "random"])
def test_a_function_with_a_jump_is_not_trusted_and_a_smooth_one_is(step):
    """y = sin x1 + x2 + 3 [rows past a jump] over Ishigami's box from 128 points, the rows
    past it labelled as another orbit (every row working): past a corner (x2, x3 > 1.5,
    7 % of the box) or on one row in ten at random (a regime no factor decides): the
    expansion cannot follow the step and says so, with Saltelli's study.n; the same
    labels on the function without the step: trusted."""
    problem, samples, _ = _ishigami(128)
    past = ((samples[:, 1] > 1.5) & (samples[:, 2] > 1.5) if step == "corner"
            else np.random.default_rng(0).random(samples.shape[0]) < 0.1)
    orbit = np.where(past, "quasi_periodic", "periodic")
    classes = {"regime": ["working"] * len(orbit), "orbit": orbit}
    smooth = np.sin(samples[:, 0]) + samples[:, 1]
    r = chaos_sobol("y", problem, samples, smooth + 3.0 * past, classes=classes,
                    target_half_width=0.1, num_resamples=4)
    assert REGIME_JUMP in {f.code for f in r.flags} and not r.trusted
    text = next(f.text for f in r.flags if f.code == REGIME_JUMP)
    assert "quasi_periodic" in text
    if step == "corner":
        assert "`x2`" in text and "`x3`" in text  # the factors that decide the jump
    assert r.saltelli_n is not None and r.saltelli_n >= 16
    assert r.saltelli_n & (r.saltelli_n - 1) == 0  # a power of two
    ok = chaos_sobol("y", problem, samples, smooth, classes=classes, target_half_width=0.1,
                     num_resamples=4)
    assert ok.trusted, [f.text for f in ok.flags]


def test_rows_not_working_flag_and_the_conditional_expansion():
    """10 % of the rows in a weak regime (above 5 %): not trusted, and the conditional
    expansion over the working rows is given; 3 % (below): trusted, and none is."""
    problem, samples, _ = _ishigami(128)
    y = np.sin(samples[:, 0]) + 0.5 * samples[:, 2]
    for share, flagged in ((0.10, True), (0.03, False)):
        regime = np.array(["working"] * y.size, dtype=object)
        regime[: round(share * y.size)] = "sealed"
        r = chaos_sobol("y", problem, samples, y, classes={"regime": regime},
                        target_half_width=0.1, num_resamples=4)
        assert (NOT_WORKING in {f.code for f in r.flags}) is flagged, share
        assert r.not_working_share == pytest.approx(round(share * y.size) / y.size)
        assert r.conditional is not None
        assert r.conditional.rows_used == int((regime == "working").sum())


def test_failed_rows_are_left_out_and_counted_as_not_working():
    problem, samples, y = _ishigami(64)
    y = y.copy()
    y[:8] = np.nan
    r = chaos_sobol("y", problem, samples, y, target_half_width=0.1, num_resamples=4)
    assert r.rows_used == 56 and r.n_failed == 8
    assert r.not_working_share == pytest.approx(8 / 64)
    assert NOT_WORKING in {f.code for f in r.flags}


def test_regime_jump_share_by_hand():
    """Σ_c r² / Σ (y - ȳ)² and the ratio of mean squares: class b's residuals 1 and 3
    (squares 10) over y with spread 10, class a's 0, 0, 1 (mean 1/3): share 1, ratio 15."""
    y = np.array([0.0, 1.0, 2.0, 3.0, 4.0])  # Σ (y - 2)² = 10
    residuals = np.array([0.0, 0.0, 1.0, 1.0, 3.0])
    shares = regime_jumps(y, residuals, {"orbit": ["a", "a", "a", "b", "b"]})
    assert shares["orbit=b"] == pytest.approx((1.0, 15.0))
    assert shares["orbit=a"] == pytest.approx((0.1, 1 / 15))
    assert regime_jumps(y, residuals, {"orbit": ["a"] * 5}) == {}


def test_cross_validated_r2_by_hand():
    assert cross_validated_r2(np.array([0.0, 2.0]), np.array([0.0, 1.0])) == pytest.approx(0.5)
    assert math.isnan(cross_validated_r2(np.ones(3), np.ones(3)))


# ------------------------------------------------------------------ the estimator
def test_the_pce_estimator_samples_n_rows_and_has_its_own_study_id():
    """study.estimator=pce: N rows (not N (D + 2)), a scrambled Sobol' sample inside the
    bounds, no blocks; the same seed the same rows; second order and imputation refused
    in one line naming the key."""
    from types import SimpleNamespace

    from hammerstudy.kinds import kind_of
    from hammerstudy.study.sobol_estimators import ESTIMATORS

    pce = ESTIMATORS["pce"]
    assert pce.rows(256, 9, second_order=False) == 256
    assert pce.block(9, second_order=False) is None
    problem, samples, rows = pce.sample(ISHIGAMI, 64, 3, second_order=False)
    assert samples.shape == (64, 3) and len(rows) == 64
    assert np.all(samples >= -math.pi) and np.all(samples <= math.pi)
    np.testing.assert_array_equal(samples, pce.sample(ISHIGAMI, 64, 3, second_order=False)[1])
    settings = SimpleNamespace(kind="sobol", n=256, second_order=False, estimator="pce",
                               impute="none", seed=0)
    assert kind_of("sobol").size(settings, 9)[0] == 256
    for bad, key in ((dict(second_order=True), "study.second_order"),
                     (dict(impute="mean"), "study.impute")):
        with pytest.raises(ValueError, match=key) as error:
            kind_of("sobol").check(SimpleNamespace(**{**vars(settings), **bad}))
        assert "\n" not in str(error.value)


def test_the_study_id_holds_a_non_default_estimator_only():
    """A pce study of study.n = 256 is not the Saltelli study of study.n = 256 (another
    design: another store); the default's id is what it was (no estimator key)."""
    import hashlib
    import json
    from types import SimpleNamespace

    from hammerstudy._version import __version__
    from hammerstudy.study.execute import DESIGN_FIELDS, study_id_of

    values = dict(kind="sobol", design="d", n=256, second_order=False, levels=3,
                  trajectories=16, seed=1, name="")
    case = SimpleNamespace(model_config=lambda: {"tool": 1})
    study_file = SimpleNamespace(text="factors: {}", name="d")
    jansen = study_id_of(SimpleNamespace(**values, estimator="jansen"), study_file, case, [])
    pce = study_id_of(SimpleNamespace(**values, estimator="pce"), study_file, case, [])
    assert jansen != pce
    text = json.dumps({"design": {f: values[f] for f in DESIGN_FIELDS},
                       "config": {"tool": 1}, "base": [], "file": "factors: {}",
                       "version": __version__}, sort_keys=True, default=str)
    assert jansen == f"sobol-d-{hashlib.sha256(text.encode()).hexdigest()[:8]}"


# ------------------------------------------------------------------ the real model
@pytest.mark.slow
def test_pce_and_saltelli_agree_on_a_short_design_of_the_model(shared_short_design,
                                                               tmp_path):
    """The short two-factor design (conftest): the ST of the expansion from 32 rows and
    Saltelli's from N = 64 (256 rows) agree within their intervals for both metrics and
    factors; the pce report says whether each expansion is trusted."""
    stores = {}
    for estimator, n in (("pce", 32), ("jansen", 64)):
        store = tmp_path / estimator
        done = subprocess.run(
            [sys.executable, "-m", "hammerstudy", "study=sobol",
             f"study.design={shared_short_design}", f"study.n={n}",
             f"study.estimator={estimator}", f"study.name={estimator}",
             f"study.store_dir={store}", "study.progress=false", "study.num_resamples=200",
             f"hydra.run.dir={store}/run"],
            cwd=ROOT, capture_output=True, text=True, timeout=900)
        assert done.returncode == 0, done.stderr[-2000:]
        stores[estimator] = pd.read_csv(store / estimator / "sobol_indices.csv")
    pce = stores["pce"][stores["pce"]["rows"] == "all"].set_index(["metric", "factor"])
    salt = stores["jansen"].set_index(["metric", "factor"])
    assert len(pce) == len(salt) >= 4
    for key, row in salt.iterrows():
        p = pce.loc[key]
        low, high = row["ST"] - row["ST_conf"], row["ST"] + row["ST_conf"]
        assert p["ST_low"] <= high and low <= p["ST_high"], (key, p["ST"], row["ST"])
    report = (tmp_path / "pce" / "pce" / "report.md").read_text()
    assert "## Verdicts" in report and "Q²" in report
