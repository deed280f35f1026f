"""Verdicts that say what the model cannot (issue 22 item 4, issue 24 item 5).

Every exposure verdict is decided by one function (``metrics.exposure.exposure_class``),
tested here on both sides of each EU value; the axis factor (ISO 5349-1: 1.0 to 1.7 from
one axis) on both sides of its range; the laboratory ratio against the thesis's tables
read by hand; the verdict lines, the laboratory-scaled second reading and the
uncertainty report's probabilities and trigger times against closed forms worked out
here; a run not in the working cycle has no verdict.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from hammerstudy.metrics.exposure import (
    ABOVE_ACTION,
    ABOVE_LIMIT,
    BELOW_ACTION,
    ExposureSettings,
    axis_factor_range,
    exposure_class,
    exposure_metrics,
    laboratory_validation,
)
from hammerstudy.report.common import REGIME_NAMES
from hammerstudy.report.exposure import (
    exposure_lines,
    exposure_rows,
    exposure_summary,
    verdict_cell,
    verdict_lines,
    verdict_text,
)

ROOT = Path(__file__).resolve().parents[1]
#: Table 4.5 read by hand: the laboratory (mean of trials 2 and 3) and the thesis's
#: model with the 6-DOF hand, a_hw and the unweighted handle r.m.s. [m/s²].
LAB_A_HW, MODEL_A_HW, LAB_RMS, MODEL_RMS = 5.51, 7.33, 27.19, 18.74
RATIO = LAB_A_HW / MODEL_A_HW  # 0.7517
EPS = 1e-9
NOT_WORKING = ("no_impact", "sealed", "multi_impact", "skipped_blows")


# ----------------------------------------------------------------- the one decision
@pytest.mark.parametrize(("a8", "expected"), [
    (0.0, BELOW_ACTION),
    (2.5 - EPS, BELOW_ACTION),
    (2.5, BELOW_ACTION),          # reached, not exceeded (2002/44/EC acts on exceeding)
    (2.5 + EPS, ABOVE_ACTION),
    (5.0 - EPS, ABOVE_ACTION),
    (5.0, ABOVE_ACTION),
    (5.0 + EPS, ABOVE_LIMIT),
    (1e3, ABOVE_LIMIT),
])
def test_exposure_class_on_each_side_of_each_eu_value(a8, expected):
    assert exposure_class(a8) == expected


def test_exposure_class_of_no_number_is_refused():
    with pytest.raises(ValueError, match="no exposure verdict"):
        exposure_class(math.nan)


@pytest.mark.parametrize(("a8", "words"), [
    (2.5 - EPS, "below the EU action value"), (2.5 + EPS, "above the EU action value, below"),
    (5.0 - EPS, "above the EU action value, below"), (5.0 + EPS, "above the EU limit value"),
])
def test_the_verdict_line_follows_the_one_decision(a8, words):
    """The words of the line come from exposure_class: the same side of each value."""
    assert words in verdict_text(a8, 1.0, 1.0, 4.0, 1.0)


# ----------------------------------------------------------------- the axis factor
def test_axis_factor_range_is_iso_5349_1():
    assert axis_factor_range() == (1.0, 1.7)


@pytest.mark.parametrize("factor", [1.0, 1.3, 1.7])
def test_axis_factor_inside_the_range_is_accepted(factor):
    assert ExposureSettings(daily_hours=4.0, axis_factor=factor).axis_factor == factor


@pytest.mark.parametrize(("factor", "bound"), [(1.0 - 1e-6, ">= 1"), (1.7 + 1e-6, "<= 1.7"),
                                               (0.0, ">= 1"), (3.0, "<= 1.7")])
def test_axis_factor_outside_the_range_is_refused(factor, bound):
    with pytest.raises(ValueError, match=rf"^exposure\.axis_factor = .* must be {bound}"):
        ExposureSettings(daily_hours=4.0, axis_factor=factor)


@pytest.mark.parametrize(("a_hw", "hours", "k"), [(6.0, 4.0, 1.0), (6.0, 4.0, 1.7),
                                                  (3.1, 2.0, 1.4), (7.37, 8.0, 1.7)])
def test_exposure_metrics_are_of_a_hv_equal_k_times_a_hw(a_hw, hours, k):
    """a_hv = k a_hw; A(8) = a_hv sqrt(T/8); T_EU = 8 h (EU value / a_hv)² (by hand)."""
    m = exposure_metrics(a_hw, ExposureSettings(daily_hours=hours, axis_factor=k))
    a_hv = k * a_hw
    assert m["a8_m_s2"] == pytest.approx(a_hv * math.sqrt(hours / 8.0), rel=1e-12)
    assert m["time_to_action_value_h"] == pytest.approx(8.0 * (2.5 / a_hv) ** 2, rel=1e-12)
    assert m["time_to_limit_value_h"] == pytest.approx(8.0 * (5.0 / a_hv) ** 2, rel=1e-12)
    assert m["years_to_10pct_blanching"] == pytest.approx(
        31.8 * (a_hv * math.sqrt(hours / 8.0)) ** -1.06, rel=1e-12)


def test_the_config_declares_the_axis_factor_once_with_its_reason():
    """The value lives in config.yaml (with its justification beside it), the range in
    the declaration; the docs give the justification."""
    text = (ROOT / "conf" / "config.yaml").read_text()
    assert "axis_factor: 1.0" in text and "ISO 5349-1" in text
    docs = (ROOT / "docs" / "model.md").read_text()
    assert "exposure.axis_factor" in docs and "1.7" in docs


# ----------------------------------------------------------------- the laboratory ratio
def test_the_laboratory_ratio_is_table_4_5_of_the_thesis():
    v = laboratory_validation()
    assert (v.lab_a_hw_m_s2, v.model_a_hw_m_s2) == (LAB_A_HW, MODEL_A_HW)
    assert (v.lab_rms_m_s2, v.model_rms_m_s2) == (LAB_RMS, MODEL_RMS)
    assert v.a_hw_ratio == pytest.approx(RATIO, rel=1e-15)
    assert v.a_hw_error == pytest.approx(7.33 / 5.51 - 1, rel=1e-12)  # +33 %
    assert v.rms_error == pytest.approx(18.74 / 27.19 - 1, rel=1e-12)  # -31 %


def test_the_laboratory_values_are_the_mean_of_trials_2_and_3_and_the_lab_targets():
    """Table 4.5's laboratory values are the mean of Table 4.2's trials 2 and 3, and the
    lab targets of the handle calibration are the same values (not a second source)."""
    rows = list(csv.DictReader((ROOT / "hammerstudy" / "data" / "thesis_tables.csv")
                               .read_text().splitlines()))

    def value(table, case, quantity):
        return next(float(r["value"]) for r in rows
                    if (r["table"], r["case"], r["quantity"]) == (table, case, quantity))

    v = laboratory_validation()
    for quantity, lab in (("handle_acc_hw_rms", v.lab_a_hw_m_s2),
                          ("handle_acc_rms", v.lab_rms_m_s2)):
        mean = (value("4.2", "lab_trial_2", quantity) + value("4.2", "lab_trial_3", quantity)) / 2
        assert lab == pytest.approx(mean, abs=0.005)
    targets = {r["metric"]: float(r["value"]) for r in csv.DictReader(
        (ROOT / "studies" / "lab_targets.csv").read_text().splitlines())
        if r["group"] == "lab"}
    assert targets == {"handle_acc_hw_rms_m_s2": v.lab_a_hw_m_s2,
                       "handle_acc_rms_m_s2": v.lab_rms_m_s2}


# ----------------------------------------------------------------- one run's verdict
def _record(a_hw: float, hours: float = 4.0, k: float = 1.0, regime: str = "working"):
    m = exposure_metrics(a_hw, ExposureSettings(daily_hours=hours, axis_factor=k))
    return {**m, "cfg.exposure.daily_hours": hours, "cfg.exposure.axis_factor": k,
            "regime": regime}


def test_single_verdict_against_the_closed_form():
    """a_hw 6 m/s² at 4 h, axis factor 1.0, by hand: A(8) = 6 √½ = 4.24 (action value
    after 8 (2.5/6)² = 1.39 h, limit 5.56 h); at 1.7: 7.21 (limit after 1.92 h);
    laboratory-scaled (× 5.51/7.33): a_hv 4.51, A(8) 3.19 (action after 2.46 h, limit
    9.83 h); laboratory-scaled at 1.7: a_hv 7.67, A(8) 5.42 (limit after 3.40 h)."""
    lines = verdict_lines(_record(6.0))
    text = "\n".join(lines)
    rows = {ln.split("  ")[1].strip(): ln for ln in lines if "axis factor 1." in ln
            and "m/s²" in ln and not ln.startswith("Exposure")}
    assert set(rows) == {"model, axis factor 1.0", "model, axis factor 1.7",
                         "laboratory-scaled, axis factor 1.0",
                         "laboratory-scaled, axis factor 1.7"}

    def check(row, a8, verdict, action, limit):
        assert f"{a8:.2f} m/s²" in row and verdict in row, row
        assert row.split()[-2:] == [*action.split(), *limit.split()][-2:] or (
            action in row and limit in row), row

    check(rows["model, axis factor 1.0"], 6 * math.sqrt(0.5), ABOVE_ACTION, "1.4 h", "5.6 h")
    check(rows["model, axis factor 1.7"], 10.2 * math.sqrt(0.5), ABOVE_LIMIT, "29 min", "1.9 h")
    lab = RATIO * 6.0
    assert 8 * (2.5 / lab) ** 2 == pytest.approx(2.458, abs=1e-3)
    check(rows["laboratory-scaled, axis factor 1.0"], lab * math.sqrt(0.5), ABOVE_ACTION,
          "2.5 h", "9.8 h")
    check(rows["laboratory-scaled, axis factor 1.7"], 1.7 * lab * math.sqrt(0.5), ABOVE_LIMIT,
          "51 min", "3.4 h")
    assert "a_hv = 1.0 × a_hw" in text and "exposure.axis_factor" in text
    assert "+33 %" in text and "−31 %" in text and "5.51/7.33 = 0.752" in text


def test_axis_factor_ends_are_given_only_where_the_verdict_differs():
    """a_hw 20 m/s² is above the limit value at every factor: one row per reading and a
    line that says the end gives the same verdict; at a configured 1.7 the other end
    is 1.0."""
    text = "\n".join(verdict_lines(_record(20.0)))
    assert "axis factor 1.7  " not in text
    assert "The same verdict: model at axis factor 1.7; laboratory-scaled at axis factor 1.7." \
        in text
    text = "\n".join(verdict_lines(_record(3.0, k=1.7)))
    assert "model, axis factor 1.7" in text and "model, axis factor 1.0" in text
    # 3 m/s² at 4 h: 2.12 m/s² at 1.0 (below), 3.61 at 1.7 (above the action value)
    assert "2.12 m/s²" in text and "3.61 m/s²" in text


@pytest.mark.parametrize("regime", NOT_WORKING)
def test_a_run_not_in_the_working_cycle_has_no_verdict(regime):
    """`python -m hammerstudy tool.orifice_diameter_m=0.02` is no_impact: no "below the
    action value", but that the tool is not chipping and in which regime."""
    record = _record(0.01, regime=regime)
    for text in ("\n".join(verdict_lines(record)), verdict_cell(record)):
        assert "not chipping" in text and f"regime {REGIME_NAMES[regime]}" in text
        assert "below" not in text and "above" not in text and "m/s²" not in text
    working = "\n".join(verdict_lines(_record(0.01)))
    assert "below the action value" in working and "not chipping" not in working


def test_verdict_cell_against_the_closed_form():
    """The optimize front's cell for a_hw 3 m/s² at 4 h: A(8) 2.12 (below), at 1.7 3.61
    (above the action value); laboratory-scaled 1.59 (below), at 1.7 2.71 (above)."""
    cell = verdict_cell(_record(3.0))
    assert cell.startswith("A(8) at 4 h, axis factor 1.0: 2.12 m/s² — below the EU action")
    assert "model at axis factor 1.7: 3.61 m/s², above the action value" in cell
    assert f"laboratory-scaled {RATIO * 3 * math.sqrt(0.5):.2f} m/s², below the action" in cell
    assert (f"laboratory-scaled at axis factor 1.7: {1.7 * RATIO * 3 * math.sqrt(0.5):.2f} "
            "m/s², above the action value") in cell


# ----------------------------------------------------------------- a design's section
def _design(a_hw, regimes=None, hours=8.0, k=None):
    n = len(a_hw)
    frame = pd.DataFrame({"sample_index": range(n), "handle_acc_hw_rms_m_s2": a_hw,
                          "cfg.exposure.daily_hours": hours,
                          "regime": regimes if regimes is not None else ["working"] * n})
    frame["status"] = np.where(frame["regime"] == "working", "ok", "weak-regime")
    if k is not None:
        frame["cfg.exposure.axis_factor"] = k
        frame["a8_m_s2"] = frame["handle_acc_hw_rms_m_s2"] * k
    return frame


def test_exposure_section_shares_against_the_closed_form():
    """A(8) = a_hw at 8 h. a_hw 1, 2, 3, 4, 6 m/s² and one sealed run: the model gives
    2 below, 2 above the action value, 1 above the limit value; at axis factor 1.7
    (1.7, 3.4, 5.1, 6.8, 10.2) 1 below, 1 above the action value, 3 above the limit;
    laboratory-scaled (0.75, 1.50, 2.26, 3.01, 4.51) 3 below, 2 above the action value;
    the sealed run is not chipping, outside the shares."""
    frame = _design([1.0, 2.0, 3.0, 4.0, 6.0, 0.5], ["working"] * 5 + ["sealed"])
    lines = exposure_lines(frame)
    rows = {ln.split(" | ")[3]: ln for ln in lines if ln.startswith("| all runs")}
    assert rows["model, axis factor 1.0"].endswith("| 40 % | 40 % | 20 % |")
    assert rows["model, axis factor 1.7"].endswith("| 20 % | 20 % | 60 % |")
    assert rows["laboratory-scaled, axis factor 1.0"].endswith("| 60 % | 40 % | 0 % |")
    assert rows["laboratory-scaled, axis factor 1.7"].endswith("| 20 % | 40 % | 40 % |")
    assert all(r.startswith("| all runs | 6 | 1 |") for r in rows.values())
    text = "\n".join(lines)
    assert "1 run(s) not chipping (sealed: 1)" in text and "0.50" not in text
    ex = exposure_rows(frame)
    assert ex["verdict"].tolist()[-1] == "not chipping"


def test_exposure_section_reads_a_stored_axis_factor():
    """Rows stored at axis factor 1.7 (their A(8) includes it): the model's shares are
    theirs, the other end (1.0) is a_hw alone."""
    frame = _design([1.0, 2.0, 3.0, 4.0, 6.0], k=1.7)
    rows = {ln.split(" | ")[3]: ln for ln in exposure_lines(frame) if ln.startswith("| all")}
    assert rows["model, axis factor 1.7"].endswith("| 20 % | 20 % | 60 % |")
    assert rows["model, axis factor 1.0"].endswith("| 40 % | 40 % | 20 % |")


def test_exposure_summary_of_a_design_without_working_runs():
    frame = _design([0.1, 0.2], ["no_impact", "sealed"])
    assert exposure_summary(frame) == [
        "Exposure: no run is in the working cycle (no impact: 1, sealed: 1), so there is no "
        "exposure verdict."]
    lines = exposure_lines(frame)
    assert any("no run in the working cycle" in ln for ln in lines)
    assert not any("below the action value;" in ln for ln in lines)


# ----------------------------------------------------------------- uncertainty readings
def test_uncertainty_readings_against_the_closed_form():
    """a_hw uniform on a grid of (0, 10] m/s² at 8 h (A(8) = k a_hw): P(A(8) > v) is
    the share above v / (k s) for scale s, and the 5 % quantile of the time to reach v
    is 8 h (v / (k s a_95))² with a_95 the 95 % quantile of a_hw (9.5 m/s²)."""
    from hammerstudy.report.uncertainty import reading_verdicts

    n = 2000
    a_hw = np.arange(1, n + 1) * (10.0 / n)
    times = {"action value": 8 * (2.5 / a_hw) ** 2, "limit value": 8 * (5.0 / a_hw) ** 2}
    readings = reading_verdicts(a_hw, np.zeros(n), times, np.ones(n), conf_level=0.95,
                                num_resamples=50, seed=1)
    by_label = {r.label.split(" (")[0].replace(", the rows' axis factor", ""): r
                for r in readings}
    assert set(by_label) == {"model", "laboratory-scaled", "model, axis factor 1.7",
                             "laboratory-scaled, axis factor 1.7"}
    for label, k, s in (("model", 1.0, 1.0), ("laboratory-scaled", 1.0, RATIO),
                        ("model, axis factor 1.7", 1.7, 1.0),
                        ("laboratory-scaled, axis factor 1.7", 1.7, RATIO)):
        r = by_label[label]
        for name, v in (("action value", 2.5), ("limit value", 5.0)):
            expected = 1.0 - min(1.0, v / (k * s) / 10.0)
            assert r.exceedances[name].p == pytest.approx(expected, abs=1.5 / n), (label, name)
            q05 = 8 * (v / (k * s * 9.5)) ** 2
            assert r.times[name][0] == pytest.approx(q05, rel=5e-3), (label, name)
            assert r.times[name][1] <= r.times[name][0] <= r.times[name][2]


def test_uncertainty_readings_skip_an_end_every_row_has():
    from hammerstudy.report.uncertainty import reading_verdicts

    a8 = np.array([1.0, 3.0, 6.0]) * 1.7
    times = {"action value": 8 * (2.5 / a8) ** 2, "limit value": 8 * (5.0 / a8) ** 2}
    labels = [r.label for r in reading_verdicts(a8, np.zeros(3), times, np.full(3, 1.7),
                                                conf_level=0.95, num_resamples=20, seed=1)]
    assert not any("axis factor 1.7" in lab for lab in labels)
    assert any("axis factor 1.0" in lab for lab in labels)


def test_an_axis_factor_between_the_ends_is_written_as_set():
    """1.35 is not rounded to 1.4 beside the value it produced (and the ends are both
    given where they differ)."""
    text = "\n".join(verdict_lines(_record(3.0, k=1.35)))
    assert "a_hv = 1.35 × a_hw" in text and "model, axis factor 1.35" in text
    assert verdict_text(2.0, 1.0, 1.0, 4.0, 1.35).startswith("A(8) at 4 h, axis factor 1.35:")
