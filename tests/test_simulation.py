"""The coupled hand-tool-workpiece simulation against the thesis and independent checks.

Thesis values: Wang (2014) Tables 4.3-4.6, 4.12 (nominal: 1830 bpm, 6-DOF bent arm at 30 N
grip / 75 N push, bare hand, steel-ball energy dissipator) and Table 4.13.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import hammerstudy as hs
from hammerstudy.app.build import build_case
from hammerstudy.app.compose import compose
from hammerstudy.kernel.hammer import A, S
from hammerstudy.models.contact import contact_response
from hammerstudy.sim.integrate import Integrator
from hammerstudy.sim.run import SimulationError, static_initial_state

#: Nominal case (docs/model.md, "What the thesis reports"): (metric, thesis value, tolerance)
NOMINAL = [
    ("p_uc_max_pa", 483007.0, 0.05),  # Table 4.6
    ("p_uc_min_pa", 82049.0, 0.05),  # Table 4.6
    ("bit_acc_peak_down_m_s2", 8297.81, 0.05),  # Table 4.4
    ("bit_acc_peak_up_m_s2", 7398.40, 0.05),  # Table 4.4
    ("bit_acc_rms_m_s2", 975.55, 0.05),  # Table 4.6
    ("handle_acc_rms_m_s2", 18.74, 0.05),  # Table 4.5
    ("handle_acc_hw_rms_m_s2", 7.33, 0.05),  # Table 4.5
    ("handle_acc_peak_up_m_s2", 51.16, 0.05),  # Table 4.3
    ("cutting_force_peak_n", 3755.85, 0.10),  # Table 4.12
]

#: Table 4.13, 2600 bpm
SPEED_2600 = [
    ("cutting_force_peak_n", 6040.62),
    ("bit_acc_peak_down_m_s2", 13712.84),
    ("bit_acc_peak_up_m_s2", 11065.86),
    ("handle_acc_rms_m_s2", 43.58),
    ("handle_acc_hw_rms_m_s2", 11.77),
]

#: Not physical results but descriptions of the solution (or exactly 0 / 1 already)
DIAGNOSTICS = {
    "cycle_repeat_error",
    "cycle_drift",
    "orbit_residual",
    "max_floquet_modulus",
    "orifice_open_max",
    "bolt_body_impacts_per_rev",
}


#: The thesis's model is the default: its chamber has no seal leak (docs/model.md, "The
#: seal leak"), so the comparisons with its values run the defaults as they are.
THESIS: list[str] = []


def test_the_default_is_the_thesis_leak_free_chamber():
    assert hs.default_case().tool.leak_area_m2 == 0.0


@pytest.fixture(scope="module")
def nominal():
    return hs.simulate(THESIS)


@pytest.mark.parametrize(("metric", "thesis", "tolerance"), NOMINAL)
def test_nominal_case_matches_thesis(nominal, metric, thesis, tolerance):
    assert nominal.metrics[metric] == pytest.approx(thesis, rel=tolerance)


def test_nominal_cycle(nominal):
    """The nominal steady state is a stable period-4 orbit with one blow per revolution
    (§4.2: 30.5 Hz; §4.3: no bolt-body impact)."""
    m = nominal.metrics
    assert nominal.regime == "working"
    assert nominal.orbit == "periodic" and nominal.period_revs == 4
    assert nominal.residual <= 1e-3
    assert 0.0 < abs(nominal.floquet_multipliers[0]) < 1.0
    assert m["blow_frequency_hz"] == pytest.approx(30.5, abs=0.05)  # §4.2
    assert m["cycle_frequency_hz"] == pytest.approx(30.5, abs=0.05)  # spectrum fundamental
    assert m["striker_bolt_impacts_per_rev"] == 1.0
    assert m["bolt_body_impacts_per_rev"] == 0.0  # §4.3
    assert m["orifice_open_max"] == pytest.approx(1.0)


def test_nominal_series_holds_every_channel(nominal):
    series = nominal.series
    assert series.index.name == "time_s"
    for column in (
        "upper_chamber_pressure_pa",
        "orifice_open_fraction",
        "striker_bolt_force_n",
        "bolt_bit_force_n",
        "bolt_body_force_n",
        "spring_force_n",
        "cutting_force_n",
        "body_acc_m_s2",
        "striker_acc_m_s2",
        "bolt_acc_m_s2",
        "bit_acc_m_s2",
        "hand_z_f",
        "hand_theta_b_rate",
    ):
        assert column in series.columns, column
    # one period of the orbit: 4 revolutions of 1830 bpm at ~100 kHz
    revolution = 60 / 1830
    step = revolution / nominal.info["samples_per_revolution"]
    assert len(series) == 4 * nominal.info["samples_per_revolution"]
    assert series.index[-1] - series.index[0] == pytest.approx(4 * revolution - step)
    assert np.all(np.diff(series.index.values) > 0)


@pytest.mark.parametrize(("metric", "thesis"), SPEED_2600)
def test_2600_bpm_matches_table_4_13(metric, thesis):
    result = _cached((*THESIS, "tool.speed_bpm=2600"))
    assert result.metrics[metric] == pytest.approx(thesis, rel=0.05)


_CACHE: dict = {}


def _cached(overrides: tuple[str, ...]):
    if overrides not in _CACHE:
        _CACHE[overrides] = hs.simulate(list(overrides))
    return _CACHE[overrides]


def _largest_metric_change(a, b) -> tuple[str, float]:
    changes = {
        k: abs(b.metrics[k] / a.metrics[k] - 1.0)
        for k in a.metrics
        if k not in DIAGNOSTICS and a.metrics[k] != 0.0 and math.isfinite(a.metrics[k])
    }
    worst = max(changes, key=changes.get)
    return worst, changes[worst]


def test_tightening_rtol_tenfold_moves_metrics_less_than_half_a_percent(nominal):
    tight = hs.simulate([*THESIS, "sim.rtol=1e-6"])
    worst, change = _largest_metric_change(nominal, tight)
    assert change < 0.005, worst


def test_adaptive_solver_agrees_with_rk4_at_thesis_step(nominal):
    rk4 = hs.simulate([*THESIS, "solver=rk4"])  # 1e-6 s steps, §3.3.3
    worst, change = _largest_metric_change(nominal, rk4)
    assert change < 0.005, worst
    assert rk4.regime == nominal.regime


def test_same_configuration_gives_identical_metrics(nominal):
    again = hs.simulate(THESIS)
    assert again.metrics == nominal.metrics
    assert again.info["config_hash"] == nominal.info["config_hash"]


# ------------------------------------------------------------------ independent checks
def _case(*overrides):
    return build_case(compose(list(overrides)))


def _free(case, tool, *, piston_running=False):
    """An integrator of ``case`` with ``tool``, its hand reference at the case's static
    equilibrium."""
    return Integrator(tool, case.workpiece, case.hand, case.settings,
                      handle_reference_m=0.0, piston_running=piston_running)


@pytest.mark.parametrize("clip", [False, True])
def test_free_striker_bolt_pair_reproduces_its_restitution(clip):
    """Striker at 0.5 m/s onto a free bolt, everything else switched off (no gravity,
    piston stopped, negligible chamber and orifice areas, no friction, bushing seated so the spring
    does not act, bit far away). The rebound must equal the closed-form restitution of
    the linear contact: overlap-gated (the thesis's Eqs. 3.42-3.44) ends the contact
    when the deformation returns to zero; with the force clipped at zero it ends when
    the force does, the thesis's identification rule (Eq. 3.36, Table 3.3: 0.95).

    At a tight tolerance the rebound converges to the closed form (7 digits): the
    contact's onset and end are located exactly, with no fixed step across them."""
    case = _case(*THESIS, "hav=none", "hav.push_n=0", "workpiece.tip_separation=true",
                 "sim.rtol=1e-11")
    tool = dataclasses.replace(
        case.tool,
        gravity_m_s2=0.0,
        upper_chamber_area_m2=1e-12,
        orifice_diameter_m=1e-9,
        striker_friction_ns_per_m=0.0,
        bit_friction_ns_per_m=0.0,
        clip_contact_forces=clip,
        speed_bpm=60000.0,  # 1 ms "revolutions" of a stopped crank
        allow_speed_outside_range=True,
    )
    y = np.zeros(11)
    z_body = -0.1
    z_bolt_rel = tool.upper_disk_length_m + tool.max_bushing_position_m + 0.005
    y[S.Z_BODY] = z_body
    y[S.Z_BOLT] = z_body + z_bolt_rel
    y[S.Z_STRIKER] = y[S.Z_BOLT] - tool.min_bolt_striker_gap_m - 1e-4
    y[S.Z_BIT] = y[S.Z_BOLT] + tool.min_bit_bolt_gap_m + 0.02
    y[S.V_STRIKER] = 0.5
    y[S.PRESSURE] = tool.atmospheric_pressure_pa
    y[S.DENSITY] = tool.atmospheric_density_kg_m3
    end = _free(case, tool).advance(y, 4, "check")
    restitution = (end[S.V_BOLT] - end[S.V_STRIKER]) / 0.5
    _, expected = contact_response(
        tool.striker_bolt_stiffness_n_per_m,
        tool.striker_bolt_damping_ns_per_m,
        tool.mass_striker_kg,
        tool.mass_bolt_kg,
        contact_end="force_zero" if clip else "deformation_zero",
    )
    assert restitution == pytest.approx(expected, rel=1e-7)
    if clip:
        assert restitution == pytest.approx(0.95, rel=1e-3)
    # momentum is conserved through the contact
    momentum = tool.mass_striker_kg * end[S.V_STRIKER] + tool.mass_bolt_kg * end[S.V_BOLT]
    assert momentum == pytest.approx(tool.mass_striker_kg * 0.5, rel=1e-9)


def test_sealed_chamber_follows_the_adiabatic_law():
    """From the static start the bushing covers the orifices (C_AU = 0) until the first
    blow: the trapped air must follow P x^γ = const and keep its mass (ρ x = const)."""
    case = _case(*THESIS)
    static, reference = static_initial_state(case.tool, case.workpiece, case.hand)
    integrator = Integrator(case.tool, case.workpiece, case.hand, case.settings,
                            handle_reference_m=reference)
    record = integrator.sampled(static.state, 2, "check")
    closed = record.aux[A.ORIFICE_OPEN] == 0.0
    first_open = int(np.argmin(closed)) if not closed.all() else closed.size
    assert first_open > 100  # several milliseconds sealed
    x = record.aux[A.CHAMBER_LENGTH, :first_open]
    p = record.states[S.PRESSURE, :first_open]
    rho = record.states[S.DENSITY, :first_open]
    gamma = case.tool.heat_capacity_ratio
    invariant = p * x**gamma
    assert np.ptp(invariant) / invariant.mean() < 1e-6
    assert np.ptp(rho * x) / (rho * x).mean() < 1e-6
    assert np.ptp(p) / p.mean() > 0.05  # the piston really compressed it


def test_stopped_piston_without_gravity_comes_to_rest():
    case = _case()
    tool = dataclasses.replace(case.tool, gravity_m_s2=0.0)
    start, reference = static_initial_state(tool, case.workpiece, case.hand)
    y = start.state.copy()
    y[S.V_STRIKER] = -1.0  # kick the striker upward
    y[S.V_BODY] = 0.2
    integrator = Integrator(tool, case.workpiece, case.hand, case.settings,
                            handle_reference_m=reference, piston_running=False)
    revolutions = int(3.0 / tool.revolution_s)
    end = integrator.sections(y, revolutions, "check")[-20:]
    velocities = end[:, [S.V_BODY, S.V_STRIKER, S.V_BOLT, S.V_BIT]]
    assert np.abs(velocities).max() < 1e-3  # from 1 m/s
    assert np.abs(end[:, 11 + len(case.hand.coordinate_names):]).max() < 1e-3


# ------------------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    ("override", "field", "allowed"),
    [
        ("tool.mass_body_kg=-1", "tool.mass_body_kg", "> 0"),
        ("tool.mass_striker_kg=0", "tool.mass_striker_kg", "> 0"),
        ("tool.orifice_diameter_m=0", "tool.orifice_diameter_m", "> 0"),
        ("tool.orifice_diameter_m=-0.001", "tool.orifice_diameter_m", "> 0"),
        ("tool.speed_bpm=3000", "tool.speed_bpm", "1300-2600"),
        ("tool.speed_bpm=1000", "tool.speed_bpm", "1300-2600"),
        ("sim.rtol=0.5", "sim.rtol", "<= 0.01"),
        ("workpiece.plastic_damping_ns_per_m=-5", "workpiece.plastic_damping_ns_per_m", "> 0"),
    ],
)
def test_invalid_parameters_fail_before_integration(override, field, allowed):
    with pytest.raises(ValueError) as info:
        hs.simulate([override])
    message = str(info.value)
    assert field in message and allowed in message


def test_speed_outside_range_allowed_explicitly():
    case = _case("tool.speed_bpm=2800", "tool.allow_speed_outside_range=true")
    assert case.tool.speed_bpm == 2800.0


def test_unknown_hand_arm_option_lists_the_known_ones():
    with pytest.raises(ValueError, match="unknown hav option 'adewusi_9dof'.*iso10068_4dof"):
        hs.simulate(["hav=adewusi_9dof"])


def test_non_physical_state_stops_early_with_a_reason():
    """A crank radius of 40 mm drives the piston into the striker: the chamber
    length reaches zero and the run stops instead of hanging."""
    with pytest.raises(SimulationError, match="non-physical"):
        hs.simulate(["tool.crank_radius_m=0.04"])


# ---------------------------------------------------------------------------- regimes
REGIME_CASE = (
    "tool.spring_rate_n_per_m=4000",
    "tool.bushing_length_m=0.036",
    "tool.mass_body_kg=5.4375",
)  # body mass x1.25


def test_a_sealed_start_that_the_leak_drift_opens_ends_in_the_working_cycle():
    """docs/model.md, "Starts and attractors": from rest the chamber seals around the air
    it held; the leak balance drifts that air until the orifices open, and the run ends
    in the working cycle that the continuation start reaches directly: one attractor
    (before the selection, the sealed member and the working cycle were two)."""
    both = _cached((*REGIME_CASE, "sim.starts=[static,continuation]"))
    assert both.metrics["attractor_count"] == 1.0
    from_rest, continued = both.starts
    assert from_rest["start"] == "static" and from_rest["regime"] == "working"
    assert "orifices opened" in from_rest["note"]
    assert continued["start"] == "continuation" and continued["regime"] == "working"
    assert continued["orbit"] == from_rest["orbit"] == "periodic"
    assert continued["period_revs"] == from_rest["period_revs"] == 1
    assert from_rest["handle_acc_hw_rms_m_s2"] == pytest.approx(
        continued["handle_acc_hw_rms_m_s2"], rel=1e-3)


def test_start_strategy_is_recorded(nominal):
    assert nominal.info["initial_state"] == "static"
    assert nominal.info["config"]["sim"]["starts"] == ["static"]


def test_every_hand_arm_option_couples(nominal):
    for hav, glove in [
        ("none", "none"),
        ("reynolds_soedel_1dof", "none"),
        ("iso10068_4dof", "none"),
        ("adewusi_6dof_p50", "dong_air_bladder"),
    ]:
        result = hs.simulate([*THESIS, f"hav={hav}", f"glove={glove}"])
        assert result.regime == "working", (hav, result.regime)
        assert math.isfinite(result.metrics["handle_acc_hw_rms_m_s2"])
        has_segments = hav.startswith("adewusi")
        assert ("palm_acc_rms_m_s2" in result.metrics) == has_segments


# ------------------------------------------------------------------- composition
@pytest.mark.parametrize(
    "overrides",
    [
        [],
        ["tool.speed_bpm=2600", "hav=iso10068_4dof"],
        ["hav=adewusi_6dof_p50", "glove=dong_air_bladder", "glove.finger_stiffness_n_per_m=1e5"],
        ["solver=rk4", "sim.rtol=1e-7", "tool.choked_flow=true", "sim.starts=[continuation]"],
        ["tool.orifice_count=3", "workpiece.tip_separation=True", "tool.leak_area_m2=0"],
    ],
)
def test_fast_composition_equals_hydra(overrides):
    from omegaconf import OmegaConf

    from hammerstudy.app.compose import _hydra_compose

    fast = OmegaConf.to_container(compose(overrides), resolve=True)
    hydra = OmegaConf.to_container(_hydra_compose(tuple(overrides)), resolve=True)
    assert fast == hydra
    assert json_types(fast) == json_types(hydra)


def json_types(tree):
    if isinstance(tree, dict):
        return {k: json_types(v) for k, v in tree.items()}
    return type(tree).__name__


@pytest.mark.parametrize(
    ("override", "key"),
    [("tool.speed_bmp=2600", "speed_bmp"), ("tool.speed_bpm=fast", "speed_bpm"),
     ("tool.choked_flow=maybe", "choked_flow"), ("sim.method=euler", "sim.method")],
)
def test_bad_override_names_the_key(override, key):
    with pytest.raises(Exception, match=key):
        hs.simulate([override])
