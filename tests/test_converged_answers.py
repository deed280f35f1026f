"""Answers that do not depend on the solver: a unique sealed state with a seal leak,
chaotic rows measured as long-run means with honest confidence
intervals, after a stationarity test (docs/model.md, "Measuring a motion").

Independent values: a second, longer measurement of the same chaotic motion (its mean
must lie within the first one's interval), the tightest tolerance (rtol 1e-8) for the
sealed orbit, and the definitions themselves (a period-1 orbit's mean peak is its peak;
a periodic row's half-widths are 0).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import hammerstudy as hs
from hammerstudy.metrics.weighting import FILTER_WARM_UP_S
from hammerstudy.sim.long_run import MSER_BATCH, _truncation, measure_long_run
from hammerstudy.sim.orbit import measure_context
from hammerstudy.sim.revolutions import AVERAGED_METRICS, PEAK_METRICS
from hammerstudy.sim.run import _integrator

#: A chaotic point of the Chapter-4 design space (design_sensitivity, seeded sample),
#: working regime with some sealed and two-blow revolutions, with a seal leak of
#: 3e-7 m² (where it was chosen; the leak-free chamber there moves on a torus).
CHAOTIC = (
    "tool.orifice_diameter_m=0.00513196", "tool.mass_body_kg=3.3285",
    "tool.mass_striker_kg=0.212232", "tool.mass_bolt_kg=0.189199",
    "tool.mass_bit_kg=0.500862", "workpiece.elastic_stiffness_n_per_m=1.13426e+07",
    "workpiece.plastic_stiffness_n_per_m=790226",
    "workpiece.plastic_damping_ns_per_m=2133.99", "tool.speed_bpm=2119.12",
    "tool.leak_area_m2=3e-7",
)
THREE_STARTS = "sim.starts=[static,spin_up,continuation]"
#: Table 4.13's slowest blow rate: the chamber seals.
SLOW = ("tool.speed_bpm=1300",)
_CACHE: dict = {}


def _run(*overrides: str):
    if overrides not in _CACHE:
        _CACHE[overrides] = hs.simulate(list(overrides))
    return _CACHE[overrides]


# ------------------------------------------------------------- the sealed state
@pytest.mark.slow
def test_a_seal_leak_makes_the_sealed_orbit_unique_from_every_start_and_tolerance():
    """With a seal leak of 3e-7 m², 1300 bpm seals; the three starts reach one orbit, and
    the orbit at rtol 1e-8 (orbit tolerance 1e-5) gives the same metrics within 0.2 %.
    (The leak-free default's sealed state: tests/test_sealed_state.py.)"""
    leak = "tool.leak_area_m2=3e-7"
    loose = _run(*SLOW, leak, THREE_STARTS)
    assert loose.metrics["attractor_count"] == 1.0
    assert {s["regime"] for s in loose.starts} == {"sealed"}
    assert {s["orbit"] for s in loose.starts} == {"periodic"}
    # The sealed orbit contracts slowly (|mu| 0.9-0.97: the trapped air drifts to its
    # balance), so at rtol 1e-8 a start can spend the default 8 s settling budget before
    # its shooting closes (measured: the spin-up start closes after 10.3 s); the test is
    # about one orbit from every start, so it gives them the time.
    tight = _run(*SLOW, leak, THREE_STARTS, "sim.rtol=1e-8", "sim.orbit_tolerance=1e-5",
                 "sim.max_settle_s=30")
    assert tight.metrics["attractor_count"] == 1.0
    assert tight.orbit == "periodic" and tight.period_revs == loose.period_revs
    for metric in ("handle_acc_hw_rms_m_s2", "cutting_force_peak_n", "p_uc_max_pa",
                   "chamber_air_mass_mg"):
        assert tight.metrics[metric] == pytest.approx(loose.metrics[metric], rel=2e-3), \
            metric


# ------------------------------------------------------------- periodic rows
def test_a_periodic_rows_half_widths_are_zero_and_its_peaks_are_its_peaks():
    result = _run("tool.speed_bpm=1600")
    assert result.orbit == "periodic" and result.period_revs == 1
    for metric in AVERAGED_METRICS:
        assert result.metrics[f"{metric}_ci95"] == 0.0, metric
    for metric, _, sign in PEAK_METRICS:  # one revolution: the mean of one extreme
        extreme = result.metrics[f"{metric}_{'max' if sign > 0 else 'min'}"]
        assert result.metrics[metric] == extreme, metric
    assert math.isnan(result.metrics["lyapunov_exponent_1_s"])
    assert result.metrics["sealed_share"] == result.metrics["multi_impact_share"] == 0.0


# ------------------------------------------------------------- chaotic rows
@pytest.fixture(scope="module")
def chaotic():
    return _run(*CHAOTIC)


@pytest.mark.slow
def test_a_chaotic_row_is_labelled_and_measured_as_a_long_run_mean(chaotic):
    m = chaotic.metrics
    assert chaotic.orbit == "chaotic"
    assert m["lyapunov_exponent_1_s"] - m["lyapunov_exponent_1_s_ci95"] > 0.0
    assert m["handle_acc_hw_rms_m_s2_ci95"] > 0.0
    note = chaotic.info["note"]
    assert "long-run means over" in note and "stopped by" in note
    if "stopped by sim.mean_tolerance" in note:  # the stopping rule held
        assert m["handle_acc_hw_rms_m_s2_ci95"] <= 0.1 * m["handle_acc_hw_rms_m_s2"]
    for metric, _, sign in PEAK_METRICS:  # a mean of extremes never passes the extreme
        extreme = m[f"{metric}_{'max' if sign > 0 else 'min'}"]
        assert (m[metric] <= extreme) if sign > 0 else (m[metric] >= extreme), metric
    shares = [m["sealed_share"], m["multi_impact_share"], m["skipped_blow_share"]]
    assert all(0.0 <= s <= 1.0 for s in shares) and sum(shares) <= 1.0
    # the regime is the dominant class of revolutions
    assert chaotic.regime == "working" and max(shares) < 0.5


@pytest.mark.slow
def test_a_chaotic_rows_interval_covers_a_longer_measurement(chaotic):
    """The same motion measured to a third of the tolerance (a longer, independent
    stretch of it): its mean lies within the combined 95 % half-widths, times 1.5 (two
    estimates of one mean)."""
    longer = _run(*CHAOTIC, "sim.mean_tolerance=0.03", "sim.max_measure_s=40")
    for metric in ("handle_acc_hw_rms_m_s2", "blow_energy_j", "cutting_force_peak_n"):
        a, b = chaotic.metrics, longer.metrics
        combined = math.hypot(a[f"{metric}_ci95"], b[f"{metric}_ci95"])
        assert abs(a[metric] - b[metric]) <= 1.5 * combined, metric
        assert b[f"{metric}_ci95"] < a[f"{metric}_ci95"], metric


@pytest.mark.slow
def test_the_measured_span_starts_after_the_transient():
    """Measured straight from the static start (no settling transient at all): the span
    begins after the W_h filter's warm-up and wherever MSER puts the end of the
    start-up, and its mean agrees with the run's own (which settles first)."""
    case = hs.default_case().with_values({k: float(v) for k, v in
                                          (o.split("=") for o in CHAOTIC)})
    integrator, static = _integrator(case)
    run = measure_long_run(integrator, static.state, case.settings,
                           measure_context(integrator), settle_revs=200,
                           look_for_period=False)
    assert run.stationary
    warm_up = math.ceil(FILTER_WARM_UP_S / integrator.revolution_s)
    assert run.dropped_revs >= warm_up
    reference = _run(*CHAOTIC).metrics
    combined = math.hypot(run.metrics["handle_acc_hw_rms_m_s2_ci95"],
                          reference["handle_acc_hw_rms_m_s2_ci95"])
    assert abs(run.metrics["handle_acc_hw_rms_m_s2"]
               - reference["handle_acc_hw_rms_m_s2"]) <= 1.5 * combined


def _revolutions(p_max: np.ndarray) -> list[dict]:
    return [{"handle_hw_ms": 1.0, "p_max": p, "cut_max": 1.0, "blows": 1.0} for p in p_max]


def test_truncation_drops_a_decaying_transient_and_keeps_a_stationary_series():
    """A level that decays from 10 sd with a time constant of 15 revolutions, then
    noise: the span starts after the decay has fallen to about 2 sd (> 15 ln 5 = 24
    revolutions), so that what is left of it is small beside the mean's interval;
    without the transient only the filter warm-up is dropped; a trend never passes."""
    from hammerstudy.metrics.stationarity import batch_means

    rng = np.random.default_rng(4)
    n = 200
    noise = rng.normal(size=n)
    transient = 10.0 * np.exp(-np.arange(n) / 15.0)
    drop, stationary = _truncation(_revolutions(400e3 + 1e3 * (noise + transient)), 4)
    assert stationary and 24 <= drop <= n // 2
    kept = batch_means(1e3 * (noise + transient)[drop:])
    assert abs(kept.mean) <= kept.half_width  # the truth is 0 after the transient
    drop, stationary = _truncation(_revolutions(400e3 + 1e3 * noise), 4)
    assert stationary and drop <= 4 + 5 * MSER_BATCH
    trend = 400e3 + 1e3 * (noise + np.linspace(0.0, 20.0, n))
    assert not _truncation(_revolutions(trend), 4)[1]


def test_the_chapter4_report_shows_each_attractor_beside_the_thesis():
    """A case whose two starts reach different attractors gets a section with each
    start's labels and values next to the thesis value; a case with one attractor
    does not."""
    from hammerstudy.report.chapter4 import attractor_lines

    starts = [
        {"start": "static", "regime": "working", "orbit": "periodic", "period_revs": 3,
         "handle_acc_hw_rms_m_s2": 10.87, "p_uc_max_pa": 488e3},
        {"start": "continuation", "regime": "working", "orbit": "chaotic",
         "period_revs": 0, "handle_acc_hw_rms_m_s2": 9.9, "p_uc_max_pa": 455e3},
    ]
    row = {"table": "4.7", "case": "body_mass_factor=0.75", "attractor_count": 2.0,
           "starts": starts}
    rows = [{**row, "quantity": "handle_acc_hw_rms", "thesis": 9.32},
            {**row, "quantity": "p_uc_max", "thesis": 458e3},
            {"table": "4.7", "case": "body_mass_factor=1.25", "attractor_count": 1.0,
             "starts": starts[:1], "quantity": "p_uc_max", "thesis": 470e3}]
    text = "\n".join(attractor_lines(rows))
    assert "Table 4.7 body_mass_factor=0.75 (2 starts, 2 attractors)" in text
    assert "static: working, periodic k=3" in text and "continuation: working, chaotic" in text
    assert "| handle_acc_hw_rms [m/s²] | 9.32 | 10.87 | 9.9 |" in text
    assert "| p_uc_max [Pa] | 458000 | 488000 | 455000 |" in text
    assert "1.25" not in text
    assert attractor_lines(rows[2:]) == []


@pytest.mark.parametrize("overrides", [
    ("tool.speed_bpm=1600",),                      # periodic, period 1
    (),                                            # periodic, period 4 (modulated blows)
    SLOW,                                          # sealed, period 3
    CHAOTIC,                                       # chaotic
], ids=["period-1", "period-4", "sealed-period-3", "chaotic"])
def test_cycle_frequency_is_the_blow_rate_over_a_whole_number_of_revolutions(overrides):
    """The fundamental of the bit acceleration is the crank rate divided by a whole
    number of revolutions, at most the orbit's period; over a period-1 orbit it is the
    crank rate itself; a chaotic motion has one only where a lag repeats it (else NaN,
    not the length of the span it was computed on)."""
    result = _run(*overrides)
    crank_hz = hs.default_case(list(overrides)).tool.speed_bpm / 60.0
    if math.isnan(result.metrics["cycle_frequency_hz"]):
        assert result.orbit not in ("periodic", "neutral")
        return
    revolutions = crank_hz / result.metrics["cycle_frequency_hz"]
    assert revolutions == pytest.approx(round(revolutions), abs=5e-3)
    assert 1 <= round(revolutions) <= max(result.period_revs, 1 if result.period_revs
                                          else 16)
    if result.period_revs == 1:
        assert result.metrics["cycle_frequency_hz"] == pytest.approx(crank_hz, rel=1e-9)
