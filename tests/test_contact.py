"""Tests of hammerstudy.models.contact: Wang (2014) §3.5, §3.7 (Tables 3.3–3.5).

Thesis values are copied below as the thesis prints them; when the packaged copy
``hammerstudy/data/thesis_tables.csv`` exists, a test checks the copies against it.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

import hammerstudy
from hammerstudy.models.contact import (
    contact_response,
    equivalent_mass,
    identify_contact,
    simulate_free_impact,
)

# Wang (2014), Appendix: component masses [kg]
STRIKER_KG, BOLT_KG, BIT_KG, BODY_KG = 0.20262, 0.19408, 0.5455, 4.35
PAIRS = {
    "striker_bolt": (STRIKER_KG, BOLT_KG),
    "bolt_bit": (BOLT_KG, BIT_KG),
    "bolt_body": (BOLT_KG, BODY_KG),
}
# Table 3.5, target durations [s] (= Rakheja et al. 2002b), and simulated durations
TARGET_DURATION_S = {"striker_bolt": 3.0e-4, "bolt_bit": 4.5e-4, "bolt_body": 1.5e-3}
THESIS_SIMULATED_DURATION_S = {"striker_bolt": 3.03e-4, "bolt_bit": 4.55e-4, "bolt_body": 1.59e-3}
# Table 3.3, coefficients of restitution
RESTITUTION = {"striker_bolt": 0.95, "bolt_bit": 0.95, "bolt_body": 0.55}
# Table 3.4, stiffness [N/m] and damping [N s/m]
THESIS_STIFFNESS_N_PER_M = {"striker_bolt": 10646.4e3, "bolt_bit": 6832.7e3, "bolt_body": 634.5e3}
THESIS_DAMPING_NS_PER_M = {"striker_bolt": 33.9, "bolt_bit": 32.7, "bolt_body": 148.1}
# §3.7.2 text (Figs. 3.16–3.18), 5 m/s approach: peak deformation [m], bolt–body V_sep
APPROACH_SPEED_M_S = 5.0
THESIS_PEAK_DEFORMATION_M = {"striker_bolt": 0.47e-3, "bolt_bit": 0.71e-3, "bolt_body": 2.0e-3}
PEAK_DEFORMATION_REL_TOL = {"striker_bolt": 0.015, "bolt_bit": 0.015, "bolt_body": 0.05}
THESIS_BOLT_BODY_SEPARATION_M_S = 2.75

PACKAGED_TABLES = Path(hammerstudy.__file__).parent / "data" / "thesis_tables.csv"


def _identified(pair: str) -> tuple[float, float]:
    return identify_contact(TARGET_DURATION_S[pair], RESTITUTION[pair], *PAIRS[pair])


@pytest.fixture(scope="module")
def free_impacts():
    """Simulated 5 m/s free impacts of the three identified pairs, both end rules."""
    results = {}
    for pair, masses in PAIRS.items():
        stiffness, damping = _identified(pair)
        for compression_only in (True, False):
            results[pair, compression_only] = simulate_free_impact(
                stiffness, damping, *masses, APPROACH_SPEED_M_S, compression_only
            )
    return results


# --------------------------------------------------------------------------- Table 3.4
@pytest.mark.parametrize("pair", PAIRS)
def test_table_3_4_reproduced_from_tables_3_3_and_3_5(pair):
    """Wang (2014) Table 3.4 from Tables 3.3 and 3.5; tolerance 0.5 %."""
    stiffness, damping = _identified(pair)
    assert stiffness == pytest.approx(THESIS_STIFFNESS_N_PER_M[pair], rel=5e-3)
    assert damping == pytest.approx(THESIS_DAMPING_NS_PER_M[pair], rel=5e-3)


@pytest.mark.parametrize("pair", PAIRS)
def test_damping_consistency_eq_3_46(pair):
    """C = −2 m ln ε / τ (Eq. 3.46) equals 2 ζ m ω_n (to 1e-12)."""
    stiffness, damping = _identified(pair)
    mass = equivalent_mass(*PAIRS[pair])
    expected = -2.0 * mass * math.log(RESTITUTION[pair]) / TARGET_DURATION_S[pair]
    assert damping == pytest.approx(expected, rel=1e-12)
    tau_s, restitution = contact_response(stiffness, damping, *PAIRS[pair])
    assert tau_s == pytest.approx(TARGET_DURATION_S[pair], rel=1e-12)
    assert restitution == pytest.approx(RESTITUTION[pair], rel=1e-12)


@pytest.mark.skipif(not PACKAGED_TABLES.exists(), reason="packaged thesis_tables.csv absent")
def test_copied_constants_match_packaged_thesis_tables():
    rows = {}
    with PACKAGED_TABLES.open(newline="") as handle:
        for row in csv.DictReader(handle):
            rows[row["table"], row["case"], row["quantity"]] = float(row["value"])
    for pair in PAIRS:
        assert rows["3.3", pair, "restitution"] == RESTITUTION[pair]
        assert rows["3.4", pair, "stiffness"] == THESIS_STIFFNESS_N_PER_M[pair]
        assert rows["3.4", pair, "damping"] == THESIS_DAMPING_NS_PER_M[pair]
        assert rows["3.5", pair, "target_duration"] == TARGET_DURATION_S[pair]
        assert rows["3.5", pair, "simulated_duration"] == THESIS_SIMULATED_DURATION_S[pair]


# --------------------------------------------------------------------------- §3.7.2
@pytest.mark.parametrize("pair", PAIRS)
def test_simulated_free_impact_duration_table_3_5(pair, free_impacts):
    """Unilateral contact (ends at zero force): Table 3.5 target within 3 %."""
    result = free_impacts[pair, True]
    assert result.duration_s == pytest.approx(TARGET_DURATION_S[pair], rel=0.03)


@pytest.mark.parametrize("pair", ["striker_bolt", "bolt_bit"])
def test_deformation_gated_duration_matches_thesis_simulation(pair, free_impacts):
    """Gate x > 0 (Eqs. 3.42–3.44): Table 3.5 'simulation' column within 0.5 %.

    For bolt–body this gives 1.741 ms, against the printed 1.59 ms; the thesis
    value fits neither end rule (force zero: 1.500 ms).
    """
    result = free_impacts[pair, False]
    assert result.duration_s == pytest.approx(THESIS_SIMULATED_DURATION_S[pair], rel=5e-3)


@pytest.mark.parametrize("pair", PAIRS)
def test_simulated_peak_deformation_section_3_7_2(pair, free_impacts):
    """0.47 mm, 0.71 mm (1.5 %: 2-digit values), 'order of 2 mm' (5 %)."""
    for compression_only in (True, False):
        result = free_impacts[pair, compression_only]
        assert result.peak_deformation_m == pytest.approx(
            THESIS_PEAK_DEFORMATION_M[pair], rel=PEAK_DEFORMATION_REL_TOL[pair]
        )


def test_bolt_body_separation_speed_section_3_7_2(free_impacts):
    """V_sep ≈ 2.75 m/s for bolt–body at 5 m/s (§3.7.2); tolerance 1 %."""
    result = free_impacts["bolt_body", True]
    assert result.separation_speed_m_s == pytest.approx(THESIS_BOLT_BODY_SEPARATION_M_S, rel=0.01)


@pytest.mark.parametrize("pair", PAIRS)
@pytest.mark.parametrize("contact_end", ["force_zero", "deformation_zero"])
def test_simulation_matches_closed_form(pair, contact_end, free_impacts):
    """solve_ivp (rtol 1e-12) vs the closed form of Eqs. 3.36/3.38: 1e-8 relative."""
    stiffness, damping = _identified(pair)
    tau_s, restitution = contact_response(stiffness, damping, *PAIRS[pair], contact_end)
    result = free_impacts[pair, contact_end == "force_zero"]
    assert result.duration_s == pytest.approx(tau_s, rel=1e-8)
    assert result.restitution == pytest.approx(restitution, rel=1e-8)
    # momentum is conserved by the two-body integration
    momentum = PAIRS[pair][0] * result.velocity_a_m_s + PAIRS[pair][1] * result.velocity_b_m_s
    assert momentum.max() - momentum.min() < 1e-9 * PAIRS[pair][0] * APPROACH_SPEED_M_S


def test_unilateral_contact_never_pulls(free_impacts):
    for (_pair, compression_only), result in free_impacts.items():
        if compression_only:
            assert result.contact_force_n.min() >= 0.0
    assert free_impacts["bolt_body", False].contact_force_n.min() < 0.0


# --------------------------------------------------------------------------- properties
durations = st.floats(1e-5, 1e-1)
restitutions = st.floats(0.01, 0.995)
masses = st.floats(0.01, 100.0)


@settings(max_examples=300, deadline=None)
@given(durations, restitutions, masses, masses, st.sampled_from(["force_zero", "deformation_zero"]))
def test_identify_then_response_round_trip(tau_s, restitution, m_a_kg, m_b_kg, contact_end):
    """identify_contact → contact_response returns (τ, ε) to 1e-9 relative."""
    stiffness, damping = identify_contact(tau_s, restitution, m_a_kg, m_b_kg, contact_end)
    tau_back, restitution_back = contact_response(stiffness, damping, m_a_kg, m_b_kg, contact_end)
    assert tau_back == pytest.approx(tau_s, rel=1e-9)
    assert restitution_back == pytest.approx(restitution, rel=1e-9)


@settings(max_examples=200, deadline=None)
@given(st.floats(1e3, 1e9), st.floats(0.0, 1e4), masses, masses)
def test_response_then_identify_round_trip(stiffness, damping, m_a_kg, m_b_kg):
    """contact_response → identify_contact returns (K, C) to 1e-9 relative."""
    tau_s, restitution = contact_response(stiffness, damping, m_a_kg, m_b_kg)
    # C ∝ ln ε loses eps/(1 − ε) relative precision as ε → 1: keep 1 − ε > 1e-5
    assume(1e-300 < restitution < 1.0 - 1e-5)
    stiffness_back, damping_back = identify_contact(tau_s, restitution, m_a_kg, m_b_kg)
    assert stiffness_back == pytest.approx(stiffness, rel=1e-9)
    assert damping_back == pytest.approx(damping, rel=1e-9)


@settings(max_examples=15, deadline=None)
@given(st.floats(0.2, 0.99), st.floats(0.05, 5.0), st.floats(0.05, 5.0), st.floats(0.5, 20.0))
def test_simulated_free_pair_reproduces_restitution(restitution, m_a_kg, m_b_kg, speed_m_s):
    """A unilateral free impact of the identified pair separates at ε·V (1e-7: the
    integrator's rtol 1e-12 over the contact, with event location, leaves ~1e-8)."""
    stiffness, damping = identify_contact(1e-3, restitution, m_a_kg, m_b_kg)
    result = simulate_free_impact(stiffness, damping, m_a_kg, m_b_kg, speed_m_s)
    assert result.restitution == pytest.approx(restitution, rel=1e-7)
    assert result.duration_s == pytest.approx(1e-3, rel=1e-7)


# --------------------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    "call, message",
    [
        (lambda: identify_contact(0.0, 0.9, 1.0, 1.0), "tau_s = 0.0 is out of range: must be"),
        (lambda: identify_contact(-1e-3, 0.9, 1.0, 1.0), "tau_s = -0.001 is out of range"),
        (
            lambda: identify_contact(1e-3, 1.2, 1.0, 1.0),
            "restitution = 1.2 is out of range: must be in (0, 1)",
        ),
        (lambda: identify_contact(1e-3, 0.0, 1.0, 1.0), "restitution = 0.0 is out of range"),
        (lambda: identify_contact(1e-3, math.nan, 1.0, 1.0), "restitution = nan"),
        (lambda: identify_contact(1e-3, 0.9, 0.0, 1.0), "m_a_kg = 0.0 is out of range: must be"),
        (lambda: identify_contact(1e-3, 0.9, 1.0, -2.0), "m_b_kg = -2.0 is out of range"),
        (lambda: identify_contact(1e-3, 0.9, 1.0, 1.0, "separation"), "contact_end"),
        (lambda: contact_response(0.0, 1.0, 1.0, 1.0), "stiffness_n_per_m = 0.0"),
        (lambda: contact_response(1e6, -1.0, 1.0, 1.0), "damping_ns_per_m = -1.0"),
        (
            lambda: contact_response(1e6, 1e5, 1.0, 1.0, "deformation_zero"),
            "damping_ns_per_m = 100000.0 is out of range",
        ),
        (lambda: simulate_free_impact(1e6, 10.0, 1.0, 1.0, 0.0), "approach_speed_m_s = 0.0"),
    ],
)
def test_bad_input_names_the_field_and_range(call, message):
    with pytest.raises(ValueError) as error:
        call()
    assert message in str(error.value)
