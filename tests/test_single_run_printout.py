"""The single run's printout (issue 24 item 4): what ran, the metrics grouped with their
units in a column (pressures in kPa), a CI only where it is not 0, the extreme
revolution only where it differs from the mean, the thesis column, and the verdict."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

import hammerstudy as hs
from hammerstudy.metrics.exposure import ExposureSettings, exposure_metrics
from hammerstudy.report.chapter4 import nominal_thesis_values
from hammerstudy.report.single_run import single_run_text

CHOICES = {"tool": "bosch_11313evs", "hav": "adewusi_6dof_p75", "glove": "none",
           "workpiece": "energy_dissipator", "solver": "dopri5", "study": "single"}


def _result(metrics: dict, regime: str = "working", orbit: str = "periodic"):
    return SimpleNamespace(metrics=metrics, regime=regime, orbit=orbit, period_revs=1,
                           residual=1e-4, floquet_multipliers=np.array([0.5]), info={},
                           starts=[{}])


def _metrics(**extra) -> dict:
    m = {"p_uc_max_pa": 483007.0, "p_uc_max_pa_ci95": 0.0, "p_uc_max_pa_max": 483007.0,
         "p_uc_min_pa": 82049.0, "p_uc_min_pa_ci95": 0.0, "p_uc_min_pa_min": 82049.0,
         "handle_acc_hw_rms_m_s2": 7.37, "handle_acc_hw_rms_m_s2_ci95": 0.0,
         "cutting_force_peak_n": 3800.0, "cutting_force_peak_n_ci95": 0.0,
         "cutting_force_peak_n_max": 3800.0, "sealed_share": 0.0,
         "lyapunov_exponent_1_s": math.nan, "period_revs": 1.0, "attractor_count": 1.0,
         **exposure_metrics(7.37, ExposureSettings(daily_hours=4.0, axis_factor=1.0)),
         "a8_m_s2_ci95": 0.0}
    m.update(extra)
    return m


def test_what_ran_is_printed():
    case = hs.default_case(["hav.push_n=60"])
    text = single_run_text(case, _result(_metrics()), choices=CHOICES,
                           overrides=["hav.push_n=60"])
    assert f"run id {case.config_hash}" in text
    assert "6-DOF bent arm, 75 N push (hav=adewusi_6dof_p75): push 60 N, grip 30 N" in text
    assert "bare hand (glove=none)" in text
    assert f"{case.tool.speed_bpm:g} bpm" in text
    assert "4 h a day (exposure.daily_hours), axis factor 1.0 (exposure.axis_factor)" in text
    assert "overrides          hav.push_n=60" in text


def test_metrics_grouped_with_units_kpa_and_no_zero_cis():
    text = single_run_text(hs.default_case(), _result(_metrics()), choices=CHOICES,
                           reference=nominal_thesis_values())
    lines = text.splitlines()
    assert "  upper chamber" in lines and "  handle" in lines
    p_max = next(ln for ln in lines if ln.endswith("  p_uc_max_pa"))
    assert p_max.split()[2:5] == ["483", "kPa", "483"]  # kPa, beside the thesis's
    assert "+0.0 %" in p_max
    # no line of its own for a CI or an extreme equal to the mean, no "± 0"
    assert not any(ln.rstrip().endswith(("_ci95", "_max", "_min")) for ln in lines)
    assert "extreme revolution" not in text  # every extreme equals its mean: no column
    assert "±" not in "\n".join(ln for ln in lines if "m/s²" in ln or "kPa" in ln)
    # quiet metrics (0 or undefined for this run) named once, not printed as rows
    assert "Not shown, 0 or not defined for this run: sealed_share, lyapunov_exponent_1_s" \
        in text
    assert "not chipping" not in text and "laboratory-scaled" in text


def test_a_motion_without_a_period_shows_its_ci_and_extremes():
    metrics = _metrics(handle_acc_hw_rms_m_s2_ci95=0.05863, p_uc_max_pa_max=490123.0,
                       p_uc_max_pa_ci95=1234.0)
    metrics["handle_acc_hw_rms_m_s2"] = 3.40712
    text = single_run_text(hs.default_case(), _result(metrics, orbit="chaotic"),
                           choices=CHOICES)
    line = next(ln for ln in text.splitlines() if ln.endswith("  handle_acc_hw_rms_m_s2"))
    assert "3.407 ± 0.059" in line and "m/s²" in line  # rounded to its uncertainty
    p_max = next(ln for ln in text.splitlines() if ln.endswith("  p_uc_max_pa"))
    assert "483.0 ± 1.2" in p_max and "kPa" in p_max
    assert p_max.split()[-2] == "490.1"  # the extreme revolution, in its column
    assert "extreme revolution" in next(ln for ln in text.splitlines() if "metric" in ln)
    # an extreme equal to its mean is left blank
    force = next(ln for ln in text.splitlines() if ln.endswith("  cutting_force_peak_n"))
    assert force.split()[-3:] == ["3800", "N", "cutting_force_peak_n"]


def test_the_exposure_verdict_is_one_sentence_with_a8_at_the_daily_hours():
    """The exposure block opens with the model's verdict in the words every report uses:
    a_hw 7.37 m/s² at 4 h a day, by hand A(8) = 7.37 sqrt(4 / 8) = 5.21 m/s², above the
    EU limit value 5 m/s²; the limit after 8 (5 / 7.37)² = 3.7 h."""
    case = hs.default_case()
    text = single_run_text(case, _result(_metrics()), choices=CHOICES)
    line = next(ln for ln in text.splitlines() if ln.startswith("Exposure verdict"))
    assert line.startswith("Exposure verdict (the model): A(8) at 4 h, axis factor 1.0: "
                           f"{7.37 * math.sqrt(0.5):.2f} m/s² — above the EU limit value")
    sentence = " ".join(text.split("Exposure verdict")[1].split("\n\n")[0].splitlines()[:2])
    assert f"limit reached after {8 * (5 / 7.37) ** 2:.1f} h." in sentence


def test_the_orbit_label_evidence_is_printed():
    result = _result(_metrics())
    result.orbit_borderline, result.orbit_evidence = True, "max |mu| 0.999 ± 0.01 < 1"
    text = single_run_text(hs.default_case(), result, choices=CHOICES)
    assert "evidence of the orbit label: borderline: max |mu| 0.999 ± 0.01 < 1" in text


def test_a_run_that_is_not_chipping_has_no_verdict():
    """`python -m hammerstudy tool.orifice_diameter_m=0.02` is no_impact: before, it ended
    "A(8) at 4 h: 0.01 m/s², below the EU action value"."""
    metrics = _metrics(**exposure_metrics(0.008, ExposureSettings(daily_hours=4.0,
                                                                  axis_factor=1.0)))
    text = single_run_text(hs.default_case(), _result(metrics, regime="no_impact"),
                           choices=CHOICES)
    verdict = text.splitlines()[-1]
    assert verdict.startswith("Exposure: the tool is not chipping in its working cycle "
                              "(regime no impact")
    assert "below the" not in text.split("\n\nExposure")[-1]


@pytest.mark.slow
def test_the_printout_of_a_real_run_is_short():
    """The nominal run: what ran, one steady-state line, the grouped metrics, the verdict
    (71 lines before, about 30 of them `_ci95 = 0` or `_max` copies)."""
    result = hs.simulate(["sim.steady=window", "sim.duration_s=0.5", "sim.measure_s=0.2"])
    case = hs.default_case(["sim.steady=window", "sim.duration_s=0.5", "sim.measure_s=0.2"])
    text = single_run_text(case, result, choices=CHOICES)
    assert len(text.splitlines()) <= 65
    assert "_ci95" not in text.replace("metrics.json", "")
