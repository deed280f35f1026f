"""Tables 4.3-4.14 of Wang (2014), row by row, beside our simulation.

The comparison table (``python -m hammerstudy.app.reports chapter4`` writes the same)
states for every row the thesis value, ours, the error, and whether the change from
the table's nominal case agrees in direction. The assertions below say which rows
agree; the rows that do not are listed with their measured deviation, so a change
in either direction shows.
"""

from __future__ import annotations

import csv

import pytest

from hammerstudy.app.reports import chapter4_comparison

#: Tables whose every row we expect to agree (factor studies, glove, speed, workpiece)
AGREEING_TABLES = ("4.6", "4.7", "4.8", "4.11", "4.13", "4.14")
#: A change this large in the thesis must have the same sign in ours
DIRECTION_THRESHOLD_PCT = 2.0
#: Value tolerance for the agreeing tables
VALUE_TOLERANCE_PCT = 10.0
#: Rows of the agreeing tables outside the value tolerance, with our measured error [%]
VALUE_EXCEPTIONS = {
    ("4.8", "striker_mass_factor=0.80", "p_uc_min"): -15.6,
    ("4.7", "body_mass_factor=1.25", "p_uc_min"): +10.0,
}
#: Tables 4.3-4.5 compare hand-arm models: the 1-DOF model (resonance at the blow rate)
#: comes out far from the thesis in both value and direction; the 4-DOF model within 11 %.
ONE_DOF = "reynolds_soedel_1dof"


@pytest.fixture(scope="module")
def table(tmp_path_factory):
    rows = chapter4_comparison(n_jobs=2)
    path = tmp_path_factory.mktemp("chapter4") / "chapter4.csv"
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    return rows


def _rows(table, tables):
    return [r for r in table if r["table"] in tables and not r["known_disagreement"]]


def test_every_chapter4_case_ran(table):
    assert len(table) >= 200
    regimes = {(r["table"], r["case"]): r["regime"] for r in table}
    others = {key for key, regime in regimes.items() if not regime.startswith("working")}
    # 1300 bpm sits on the edge between the sealed and the working cycle (the orifice
    # barely opens; from the nominal cycle it seals), and 2600 bpm still drifts by
    # about 2.5 % between the halves of the window after 2 s: either may be flagged.
    assert others <= {("4.13", "speed_bpm=1300"), ("4.13", "speed_bpm=2600")}


def test_agreeing_tables_match_thesis_values(table):
    for r in _rows(table, AGREEING_TABLES):
        key = (r["table"], r["case"], r["quantity"])
        if key in VALUE_EXCEPTIONS:
            assert r["error_pct"] == pytest.approx(VALUE_EXCEPTIONS[key], abs=1.0), key
        else:
            assert abs(r["error_pct"]) <= VALUE_TOLERANCE_PCT, key


def test_agreeing_tables_match_thesis_directions(table):
    checked = 0
    for r in _rows(table, AGREEING_TABLES):
        if (
            r["direction_agrees"] is not None
            and abs(r["thesis_change_pct"]) >= DIRECTION_THRESHOLD_PCT
        ):
            assert r["direction_agrees"], (r["table"], r["case"], r["quantity"])
            checked += 1
    assert checked >= 40  # 46 rows change by 2 % or more in the thesis


def test_2600_bpm_rows_within_five_percent(table):
    rows = [r for r in table if r["case"] == "speed_bpm=2600"]
    assert len(rows) == 5
    assert all(abs(r["error_pct"]) <= 5.0 for r in rows)


def test_hand_arm_model_comparison(table):
    rows = [r for r in table if r["table"] in ("4.3", "4.4", "4.5")]
    for r in rows:
        if r["case"] == "adewusi_6dof_p75" and r["quantity"] != "handle_acc_peak_down":
            assert abs(r["error_pct"]) <= 5.0, r["quantity"]
        elif r["case"] == "iso10068_4dof":
            assert abs(r["error_pct"]) <= 11.0, r["quantity"]
    one_dof = {r["quantity"]: r["error_pct"] for r in rows if r["case"] == ONE_DOF}
    # reported, not tuned: the 1-DOF handle r.m.s. is 58 % high, its upward peak 128 %
    assert one_dof["handle_acc_rms"] == pytest.approx(58.0, abs=5.0)
    assert one_dof["handle_acc_peak_up"] == pytest.approx(128.0, abs=10.0)


def test_known_disagreements_are_reported_not_hidden(table):
    known = [r for r in table if r["known_disagreement"]]
    assert {r["table"] for r in known} >= {"4.9", "4.10", "4.12", "4.13"}
    at_1300 = {r["quantity"]: r for r in known if r["case"] == "speed_bpm=1300"}
    # docs/model.md: at 1300 bpm the blows stay about twice as strong (≈ 3100 N vs 1523 N)
    assert at_1300["cutting_force_peak"]["ours"] == pytest.approx(3100.0, rel=0.05)
    reversed_rows = [r for r in known if r["direction_agrees"] is False]
    assert len(reversed_rows) >= 10
