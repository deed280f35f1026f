"""The sealed state of the leak-free chamber (docs/model.md, "The sealed state of the
leak-free chamber"): the member of the sealed family that a vanishing seal leak selects.

Independent checks:

* the leak drift rates against the leaking chamber itself: the kernel run with a small
  real leak over one period of a sealed member changes the trapped air's mass and
  adiabat constant by ``leak area x F x period`` to first order;
* the selected member against the small-leak limit: sealed orbits of the leaking
  chamber at 1e-8 and 3e-9 m², started from it, lie within 1 % of it, and their
  distance falls in proportion to the leak;
* one member from every start and two tolerances (the balance, not the history, sets
  the trapped air).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import hammerstudy as hs
from hammerstudy.kernel.hammer import A
from hammerstudy.sim.orbit import steady_state
from hammerstudy.sim.run import _integrator, steady_metrics, steady_state_of
from hammerstudy.sim.sealed import chamber_invariants, leak_drift, with_chamber_invariants

#: Table 4.13's slowest blow rate: the leak-free chamber seals.
SLOW = ("tool.speed_bpm=1300",)
METRICS = ("handle_acc_hw_rms_m_s2", "handle_acc_rms_m_s2", "p_uc_max_pa",
           "cutting_force_peak_n", "blow_energy_j", "chamber_air_mass_mg")
_CACHE: dict = {}


def _run(*overrides: str):
    if overrides not in _CACHE:
        _CACHE[overrides] = hs.simulate(list(overrides))
    return _CACHE[overrides]


def test_the_chamber_invariants_are_the_air_mass_and_the_adiabat():
    """m = rho A_UC x at the section (x from the striker's place at top dead centre) and
    K = P / rho^gamma; setting them and reading them back is the identity."""
    case = hs.default_case(list(SLOW))
    integrator, static = _integrator(case)
    p = integrator.model.parameters
    tool = case.tool
    y = static.state
    x = (y[1] - y[0]) - (tool.rod_length_m - tool.crank_radius_m) - \
        tool.min_piston_striker_gap_m
    mass, constant = np.exp(chamber_invariants(y, p))
    assert mass == pytest.approx(tool.atmospheric_density_kg_m3 * tool.upper_chamber_area_m2
                                 * x, rel=1e-12)
    assert constant == pytest.approx(tool.atmospheric_pressure_pa /
                                     tool.atmospheric_density_kg_m3 ** 1.4, rel=1e-12)
    target = np.log([0.9 * mass, 1.1 * constant])
    moved = with_chamber_invariants(y, target, p)
    assert chamber_invariants(moved, p) == pytest.approx(target, abs=1e-12)
    assert np.array_equal(moved[:8], y[:8])  # the mechanical state is kept


def test_the_leak_drift_rates_are_what_a_small_leak_does_to_the_trapped_air():
    """A leak-free member with 3 % less air than the selected one (where the drift is
    far from its balance): one period with a real leak of area ``a`` (rtol 1e-9) changes
    ln m and ln K by ``a`` times the period's mean of the rates on the leak-free orbit,
    to first order. The rest is of second order in the leak (as at the selected member,
    where the first-order change vanishes), and its size depends on the member: ln K's
    change at 5e-10 m² was 0.5 % from the prediction for one member and 1.07 % for one
    0.007 % of trapped air away. So the first-order coefficient is taken from two leaks,
    5e-10 and 2.5e-10 m², by Richardson extrapolation (``2 c(a/2) - c(a)`` of the change
    per area ``c``), which removes the second-order rest: within 0.5 % of the rates'
    (0.2-0.3 % for both members)."""
    from hammerstudy.sim.sealed import _Selector

    member = _run(*SLOW, "sim.rtol=1e-9", "sim.orbit_tolerance=1e-7")
    k = member.period_revs
    free = hs.default_case([*SLOW, "sim.rtol=1e-9", "sim.orbit_tolerance=1e-7"])
    free_integrator, _ = _integrator(free)
    p = free_integrator.model.parameters
    u = chamber_invariants(member.initial_state.state, p) + np.array([-0.03, 0.0])
    moved = _Selector(free_integrator, free.settings).member(
        u, member.initial_state.state, k)
    assert moved is not None
    y0 = moved.state
    record = free_integrator.sampled(y0, k, "check")
    n = k * free_integrator.per_rev
    rates = leak_drift(record.states[:, :n], record.aux[A.CHAMBER_LENGTH, :n], p)
    area = 5e-10
    predicted_per_area = rates.mean(axis=1) * k * free_integrator.revolution_s

    def change_per_area(leak_area_m2: float) -> np.ndarray:
        leaky_integrator, _ = _integrator(hs.default_case(
            [*SLOW, f"tool.leak_area_m2={leak_area_m2}", "sim.rtol=1e-9"]))
        return (chamber_invariants(leaky_integrator.advance(y0, k, "check"), p) -
                chamber_invariants(y0, p)) / leak_area_m2

    free_change = chamber_invariants(free_integrator.advance(y0, k, "check"), p) - \
        chamber_invariants(y0, p)
    assert np.abs(free_change).max() < 0.01 * area * np.abs(predicted_per_area).max()
    assert abs(area * predicted_per_area[0]) > 1e-6  # far from the balance
    first_order = 2.0 * change_per_area(0.5 * area) - change_per_area(area)
    assert first_order == pytest.approx(predicted_per_area, rel=0.005)


def test_outflow_keeps_the_adiabat_and_inflow_brings_the_atmosphere():
    """The rates at single states against the nozzle law written out here: outflow
    (P > P_a) lowers ln m at -mdot/m and leaves ln K; inflow raises ln m and moves ln K
    by gamma mdot/(A x) (1/rho - P_a/(rho_a P))."""
    case = hs.default_case()
    integrator, _ = _integrator(case)
    p = integrator.model.parameters
    tool = case.tool
    gamma, p_a, rho_a = 1.4, tool.atmospheric_pressure_pa, tool.atmospheric_density_kg_m3
    area, x = tool.upper_chamber_area_m2, 0.02

    def flux(p_up, rho_up, ratio):  # the nozzle law, choked below the critical ratio
        kappa = (gamma - 1) / gamma
        ratio = max(ratio, (2 / (gamma + 1)) ** (gamma / (gamma - 1)))
        return rho_up * ratio ** (1 / gamma) * math.sqrt(
            2 / kappa * p_up / rho_up * (1 - ratio ** kappa))

    states = np.zeros((11, 2))
    states[8] = [3.0e5, 3.2]   # pressures [Pa]
    states[9] = [3.2, 0.9]     # densities [kg/m^3]
    states[8, 1] = 0.6e5
    rates = leak_drift(states, np.full(2, x), p)
    out = flux(3.0e5, 3.2, p_a / 3.0e5)
    assert rates[0, 0] == pytest.approx(-out / (3.2 * area * x), rel=1e-12)
    assert rates[1, 0] == 0.0
    inflow = -flux(p_a, rho_a, 0.6e5 / p_a)
    assert rates[0, 1] == pytest.approx(-inflow / (0.9 * area * x), rel=1e-12)
    assert rates[1, 1] == pytest.approx(
        gamma * inflow / (area * x) * (1 / 0.9 - p_a / (rho_a * 0.6e5)), rel=1e-12)


@pytest.mark.slow
def test_every_start_and_tolerance_give_one_sealed_member():
    """1300 bpm, the three starts, rtol 1e-5 and 1e-8: one member (metrics within
    0.5 %), reached by the balance from the different amounts of air each left."""
    runs = [_run(*SLOW, f"sim.starts=[{start}]", *tight)
            for start in ("static", "spin_up", "continuation")
            for tight in ((), ("sim.rtol=1e-8", "sim.orbit_tolerance=1e-5"))]
    for run in runs:
        assert (run.regime, run.orbit) == ("sealed", "neutral"), run.info["note"]
        assert "a vanishing seal leak selects" in run.info["note"]
        assert not run.orbit_borderline, run.orbit_evidence
    for metric in METRICS:
        values = np.array([r.metrics[metric] for r in runs])
        assert np.ptp(values) <= 5e-3 * abs(values.mean()), (metric, values)
    left = [float(r.starts[0]["note"].split("the start left ")[1].split(" mg")[0])
            for r in runs]
    assert np.ptp(left) > 1.0  # the starts left different air: the balance chose


@pytest.mark.slow
def test_the_selected_member_is_the_limit_of_a_vanishing_leak():
    """The sealed orbits of the leaking chamber near the member, at 1e-8 and 3e-9 m²
    (Newton-Picard on the trapped air converges them): every metric within 1 % of the
    member at 3e-9, within 1.5 % at 1e-8 (the leak's first-order change of the orbit:
    blow energy -1.04 %), and a_hw's distance in proportion to the leak (10/3 within
    a factor of 1.5)."""
    member = _run(*SLOW)
    distance = {}
    for leak in (1e-8, 3e-9):
        case = hs.default_case([*SLOW, f"tool.leak_area_m2={leak}"])
        integrator, _ = _integrator(case)
        steady = steady_state(integrator, member.initial_state.state, case.settings,
                              "static")
        metrics, regime = steady_metrics(case, steady, integrator)
        assert (regime, steady.orbit) == ("sealed", "periodic")
        assert steady.period_revs == member.period_revs
        bound = 0.01 if leak < 5e-9 else 0.015
        for metric in METRICS:
            assert metrics[metric] == pytest.approx(member.metrics[metric], rel=bound), \
                (leak, metric)
        distance[leak] = abs(metrics["handle_acc_hw_rms_m_s2"] /
                             member.metrics["handle_acc_hw_rms_m_s2"] - 1.0)
    assert 10 / 3 / 1.5 <= distance[1e-8] / distance[3e-9] <= 10 / 3 * 1.5


def test_the_member_is_the_drift_s_root_on_its_branch():
    """At the selected member the period's net leak flows vanish: moving its trapped air
    by 1 % either way makes the drift point back to it (the leak's flow attracts)."""
    case = hs.default_case(list(SLOW))
    steady, integrator = steady_state_of(case, "static")
    selection = steady.sealed_selection
    assert selection is not None and selection.balanced and not selection.left_family
    p = integrator.model.parameters
    u = chamber_invariants(steady.state, p)
    from hammerstudy.sim.sealed import _Selector

    selector = _Selector(integrator, case.settings)
    for sign in (+1.0, -1.0):
        moved = selector.member(u + np.array([sign * 0.01, 0.0]), steady.state,
                                steady.period_revs)
        assert moved is not None
        assert np.sign(moved.drift[0]) == -sign  # back towards the member


# ------------------------------------------------------------- labels and evidence
def _steady(orbit: str, multipliers=(), error=0.0, residual=1e-4, period=1, **extra):
    from hammerstudy.sim.orbit import SteadyState

    sections = np.arange(max(period, 1))[:, None] * np.ones(3)  # far apart: no sub-period
    return SteadyState(start="static", orbit=orbit, period_revs=period, residual=residual,
                       floquet_multipliers=np.asarray(multipliers, dtype=complex),
                       stable=True, state=np.zeros(3), sections=sections, record=None,
                       measured_revs=period, multiplier_error=error, **extra)


def _evidence(steady, tolerance=1e-3, threshold_1_s=0.3):
    from hammerstudy.sim.evidence import orbit_evidence

    return orbit_evidence(steady, orbit_tolerance=tolerance, weights=np.ones(3),
                          lyapunov_threshold_1_s=threshold_1_s)


def _chaos(exponent: float, half_width: float):
    from hammerstudy.sim.long_run import LongRun
    from hammerstudy.sim.lyapunov import LyapunovEstimate

    run = LongRun({}, None, np.zeros(3), 100, 10, True, "sim.mean_tolerance",
                  LyapunovEstimate(exponent, half_width, 32), "chaotic")
    label = "chaotic" if exponent - half_width > 0.3 else "quasi_periodic"
    return _steady(label, period=0, long_run=run)


def test_a_multiplier_within_its_error_of_one_is_borderline():
    """|mu| = 0.999 ± 0.01 could be on either side of 1: borderline; 0.5 ± 0.01 is not."""
    near = _evidence(_steady("periodic", [0.999], error=0.01))
    assert near.borderline and "0.999 ± 0.01" in near.text
    assert not _evidence(_steady("periodic", [0.5], error=0.01)).borderline
    assert _evidence(_steady("unstable", [1.004], error=0.01, period=2)).borderline
    assert not _evidence(_steady("unstable", [1.6], error=0.01, period=2)).borderline


def test_the_modulus_margin_on_each_side():
    """The error is at least MODULUS_MARGIN (0.05): 0.951 is borderline, 0.949 is not;
    a multiplier that close to -1 (a doubling) is borderline too."""
    from hammerstudy.sim.evidence import MODULUS_MARGIN

    assert _evidence(_steady("periodic", [1 - MODULUS_MARGIN + 1e-3])).borderline
    assert not _evidence(_steady("periodic", [1 - MODULUS_MARGIN - 1e-3])).borderline
    assert _evidence(_steady("periodic", [-(1 - MODULUS_MARGIN + 1e-3)])).borderline


def test_a_lyapunov_interval_at_its_threshold_is_borderline_and_clear_ones_are_not():
    """The boundary is threshold + half-width (0.3 + hw): within one half-width of it,
    borderline (an exponent 0.5 ± 0.6 /s straddles 0); 40 ± 5 /s is clearly chaotic,
    -2 ± 1 /s clearly a torus."""
    straddling = _evidence(_chaos(0.5, 0.6))
    assert straddling.borderline and "0.5 ± 0.6 /s" in straddling.text
    assert not _evidence(_chaos(40.0, 5.0)).borderline
    assert not _evidence(_chaos(-2.0, 1.0)).borderline
    from hammerstudy.sim.evidence import LYAPUNOV_MARGIN

    boundary = 0.3 + 1.0
    assert _evidence(_chaos(boundary + LYAPUNOV_MARGIN - 1e-3, 1.0)).borderline
    assert not _evidence(_chaos(boundary + LYAPUNOV_MARGIN + 1e-3, 1.0)).borderline
    assert _evidence(_chaos(boundary - LYAPUNOV_MARGIN + 1e-3, 1.0)).borderline
    assert not _evidence(_chaos(boundary - LYAPUNOV_MARGIN - 1e-3, 1.0)).borderline


def test_the_closure_margin_and_the_half_period_on_each_side():
    """A residual above half of 3 x tol is borderline, below it is not; an even period
    whose half-period sections are within 3 thresholds is near period k/2."""
    from hammerstudy.sim.evidence import CLOSURE_MARGIN, HALVING_MARGIN

    limit = CLOSURE_MARGIN * 3e-3
    assert _evidence(_steady("periodic", [0.5], residual=limit * 1.01)).borderline
    assert not _evidence(_steady("periodic", [0.5], residual=limit * 0.99)).borderline
    apart = _steady("periodic", [0.5], period=2)
    apart.sections[1] = HALVING_MARGIN * 3e-3 * 1.01  # scaled norm with unit weights
    assert not _evidence(apart).borderline
    apart.sections[1] = HALVING_MARGIN * 3e-3 * 0.99
    assert "near period 1" in _evidence(apart).text


def test_a_transient_that_passed_near_another_orbit_is_borderline():
    """A shot at another period that came within NEAR_ORBIT_FACTOR tolerances of
    converging: the basin may move with the tolerance; one farther away, or at a divisor
    or a multiple of the period, does not count."""
    from hammerstudy.sim.evidence import NEAR_ORBIT_FACTOR
    from hammerstudy.sim.orbit import Shot

    near = _steady("periodic", [0.5], period=3,
                   shots=[Shot(2, False, 0.99 * NEAR_ORBIT_FACTOR * 1e-3)])
    assert _evidence(near).borderline and "period-2 orbit" in _evidence(near).text
    far = _steady("periodic", [0.5], period=3,
                  shots=[Shot(2, False, 1.01 * NEAR_ORBIT_FACTOR * 1e-3)])
    assert not _evidence(far).borderline
    # a divisor or a multiple of the period meets the same orbit (the nominal period-4
    # orbit passes within 1.2 tolerances of period 1: it is a modulation of it)
    for other in (1, 6):
        same = _steady("periodic", [0.5], period=3, shots=[Shot(other, False, 1e-3)])
        assert not _evidence(same).borderline, other
    assert _evidence(_steady("periodic", [0.5], nonperiodic_transient_revs=64)).borderline


def test_a_window_and_a_run_still_settling_are_undecided():
    assert _evidence(_steady("not_converged", note="sim.steady=window: a fixed window")) \
        .text.startswith("undecided: sim.steady=window")
    assert _evidence(_steady("not_converged")).borderline
