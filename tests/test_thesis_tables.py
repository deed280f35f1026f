"""Tables 4.3-4.14 of Wang (2014), row by row, beside our simulation.

The comparison table (``python -m hammerstudy.app.reports chapter4`` writes the same)
states for every row the thesis value, ours, the error, and whether the change from
the table's nominal case agrees in direction. The assertions compare with the thesis
at stated tolerances; the rows outside them are listed by name with the reason, so a
new deviation fails. (Our own values are pinned by the golden regression,
tests/test_golden.py, not here.)
"""

from __future__ import annotations

import pytest

from hammerstudy.app.reports import chapter4_comparison

pytestmark = pytest.mark.slow

#: Tables whose every row we expect to agree (factor studies, glove, speed, workpiece)
AGREEING_TABLES = ("4.6", "4.7", "4.8", "4.11", "4.13", "4.14")
#: A change this large in the thesis must have the same sign in ours
DIRECTION_THRESHOLD_PCT = 2.0
#: Value tolerance for the agreeing tables (the thesis's own cycle-to-cycle variation
#: and the values it does not give, docs/model.md#values-the-thesis-does-not-give)
VALUE_TOLERANCE_PCT = 10.0
#: Rows of the agreeing tables outside the tolerance, and why (docs/model.md,
#: "Where the model and the thesis disagree"):
#: - body mass x0.75 is bistable (a period-3 and a period-5 orbit); from the static
#:   start the default tolerance reaches the period-3 one, whose handle vibration is
#:   higher than the thesis's;
#: - striker mass x0.80: the chamber's minimum pressure.
VALUE_EXCEPTIONS = {
    ("4.7", "body_mass_factor=0.75", "handle_acc_rms"),
    ("4.7", "body_mass_factor=0.75", "handle_acc_hw_rms"),
    ("4.8", "striker_mass_factor=0.80", "p_uc_min"),
}
#: None since the P_UC maximum became the mean of the per-revolution maxima: over the
#: period-3 orbit of body mass x0.75 it falls with the mass, as in the thesis (the largest
#: single revolution's rose).
DIRECTION_EXCEPTIONS: set = set()
#: Tables 4.3-4.5 compare hand-arm models: ours within 5 % for the 6-DOF model (but
#: the handle's downward peak, +16 %), within 11 % for the 4-DOF model.
ONE_DOF = "reynolds_soedel_1dof"


@pytest.fixture(scope="module")
def table():
    # the defaults: the thesis's leak-free chamber
    return chapter4_comparison(n_jobs=2)


def _rows(table, tables):
    return [r for r in table if r["table"] in tables and not r["known_disagreement"]]


def test_every_chapter4_case_ran(table):
    assert len(table) >= 200
    assert all(r["regime"] != "failed" for r in table)
    regimes = {(r["table"], r["case"]): r["regime"] for r in table}
    others = {key for key, regime in regimes.items() if regime != "working"}
    # 1300 bpm: from the static start the upper chamber seals (docs/model.md)
    assert others <= {("4.13", "speed_bpm=1300")}


def test_agreeing_tables_match_thesis_values(table):
    outside = {(r["table"], r["case"], r["quantity"]) for r in _rows(table, AGREEING_TABLES)
               if abs(r["error_pct"]) > VALUE_TOLERANCE_PCT}
    assert outside == VALUE_EXCEPTIONS


def test_agreeing_tables_match_thesis_directions(table):
    checked, reversed_ = 0, set()
    for r in _rows(table, AGREEING_TABLES):
        if (
            r["direction_agrees"] is not None
            and abs(r["thesis_change_pct"]) >= DIRECTION_THRESHOLD_PCT
        ):
            checked += 1
            if not r["direction_agrees"]:
                reversed_.add((r["table"], r["case"], r["quantity"]))
    assert reversed_ == DIRECTION_EXCEPTIONS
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


def test_known_disagreements_are_reported_not_hidden(table):
    known = [r for r in table if r["known_disagreement"]]
    # every row of the tables no reading of the equations reproduces is in the table,
    # marked, with both values: 1300 bpm, bolt and bit masses, push force, 1-DOF hand
    assert {r["table"] for r in known} >= {"4.9", "4.10", "4.12", "4.13"}
    assert all(r["ours"] == r["ours"] and r["thesis"] == r["thesis"] for r in known)
    one_dof = [r for r in table if r["case"] == ONE_DOF]
    assert one_dof and all(r["error_pct"] == r["error_pct"] for r in one_dof)
