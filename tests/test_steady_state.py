"""Steady states: periodic orbits, Floquet multipliers, labels, attractors.

Independent checks of the orbit machinery (hammerstudy.sim.orbit / .shooting):

* a harmonically forced linear hand-arm model, integrated by SciPy, whose periodic
  orbit (the frequency response) and Floquet multipliers (``exp(lambda T)`` of the
  eigenvalues ``lambda``) are known in closed form;
* the nominal hammer's orbit against a long continuous run's Poincaré sequence;
* labels and metrics that do not depend on the transient's length;
* the seal leak, which makes a sealed orbit unique; the bistable hard point.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg

import hammerstudy as hs
from hammerstudy.kernel.hammer import A
from hammerstudy.kernel.pack import new_record
from hammerstudy.sim.orbit import steady_state
from hammerstudy.sim.run import _integrator
from hammerstudy.sim.shooting import arnoldi_multipliers, scaled_norm

FORCING_HZ = 30.5  # the blow rate of the nominal tool
HANDLE_AMPLITUDE_M = 1e-4


class ForcedHand:
    """The bent-arm hand driven by a harmonic handle displacement ``z_c = Z cos(w t)``:
    ``M q'' + C_qq q' + K_qq q = -(K_q0 z_c + C_q0 z_c')`` (docs/model.md), integrated by
    SciPy's DOP853 at rtol 1e-12; the interface of :class:`hammerstudy.sim.integrate.
    Integrator` that the orbit driver uses."""

    per_rev = 64

    def __init__(self, hand):
        self.n = n = len(hand.coordinate_names)
        M, K, C = hand.mass_matrix, hand.stiffness_matrix, hand.damping_matrix
        self.M, self.K, self.C = M, K, C
        Minv = np.linalg.inv(M)
        self.A = np.block([[np.zeros((n, n)), np.eye(n)],
                           [-Minv @ K[1:, 1:], -Minv @ C[1:, 1:]]])
        self.Minv = Minv
        self.omega = 2 * np.pi * FORCING_HZ
        self.revolution_s = 1.0 / FORCING_HZ
        self.revolutions: dict[str, int] = {}
        self.n_states = 2 * n
        self.scale = np.r_[np.full(n, 1e-3), np.full(n, 0.1)]
        self.hand = hand
        # what the measurement reads of a tool: a leaking chamber (never a neutral family)
        self.tool = SimpleNamespace(mass_striker_kg=0.2, upper_chamber_area_m2=8e-4,
                                    leak_area_m2=1e-7)

    def weights(self, y):
        return self.scale

    def norm(self, d, y):
        return scaled_norm(d, self.scale)

    def _rhs(self, t, x):
        z = HANDLE_AMPLITUDE_M * np.cos(self.omega * t)
        dz = -HANDLE_AMPLITUDE_M * self.omega * np.sin(self.omega * t)
        force = -(self.K[1:, 0] * z + self.C[1:, 0] * dz)
        return self.A @ x + np.r_[np.zeros(self.n), self.Minv @ force]

    def _solve(self, y0, revolutions, samples_per_rev, stage):
        self.revolutions[stage] = self.revolutions.get(stage, 0) + revolutions
        t_eval = np.linspace(0.0, revolutions * self.revolution_s,
                             revolutions * samples_per_rev + 1)
        sol = scipy.integrate.solve_ivp(self._rhs, (0.0, t_eval[-1]), y0, method="DOP853",
                                        t_eval=t_eval, rtol=1e-12, atol=1e-15)
        return sol.y

    def sections(self, y0, revolutions, stage):
        return self._solve(y0, revolutions, 1, stage).T

    def advance(self, y0, revolutions, stage):
        return self.sections(y0, revolutions, stage)[-1]

    def sampled(self, y0, revolutions, stage):
        states = self._solve(y0, revolutions, self.per_rev, stage)
        record = new_record(self.n_states, first_sample_s=0.0,
                            sample_step_s=self.revolution_s / self.per_rev,
                            samples=states.shape[1], count_from_s=0.0, max_onsets=1,
                            peak_rows=revolutions)
        record.states[:] = states
        record.derivatives[:] = 0.0
        record.aux[:] = 0.0
        record.aux[A.ORIFICE_OPEN] = 1.0  # no tool here: its orifices count as open
        return record

    def closed_form_orbit(self):
        """The state at t = 0 of the periodic response (the frequency response)."""
        w = self.omega
        n = self.n
        force = -(self.K[1:, 0] + 1j * w * self.C[1:, 0]) * HANDLE_AMPLITUDE_M
        Q = np.linalg.solve(self.K[1:, 1:] - w**2 * self.M + 1j * w * self.C[1:, 1:], force)
        return np.r_[Q.real, (1j * w * Q).real][: 2 * n]

    def closed_form_multipliers(self):
        mu = np.exp(np.linalg.eigvals(self.A) * self.revolution_s)
        return mu[np.argsort(-np.abs(mu))]


@pytest.fixture
def forced_hand(monkeypatch):
    """The forced hand, measured as its bare record: it has no tool states for the
    per-revolution values (which the tool's own tests check)."""
    from hammerstudy.sim import orbit

    monkeypatch.setattr(orbit, "measured_revolutions",
                        lambda integrator, state, k, stage="measurement":
                        (integrator.sampled(state, k, stage), []))
    return ForcedHand(hs.hand_arm_model("adewusi_6dof_p75"))


def _settings(**values):
    base = {"sim.transient_s": 0.3, "sim.orbit_tolerance": 1e-9, "sim.max_period_revs": 4}
    base.update(values)
    return hs.default_case().with_values(base).settings


def test_forced_linear_hand_orbit_equals_its_frequency_response(forced_hand):
    start = np.r_[np.full(forced_hand.n, 2e-3), np.zeros(forced_hand.n)]  # 2 mm off
    steady = steady_state(forced_hand, start, _settings(), "test")
    assert steady.orbit == "periodic" and steady.period_revs == 1
    exact = forced_hand.closed_form_orbit()
    assert scaled_norm(steady.state - exact, forced_hand.scale) <= 1e-8
    assert steady.residual <= 1e-8


def test_forced_linear_hand_multipliers_are_exp_lambda_t(forced_hand):
    """The dominant multipliers from the transient's iterates (DMD) and from Arnoldi
    on finite-difference directional derivatives both equal exp(lambda T)."""
    start = np.r_[np.full(forced_hand.n, 2e-3), np.zeros(forced_hand.n)]
    steady = steady_state(forced_hand, start, _settings(), "test")
    exact = forced_hand.closed_form_multipliers()
    dmd = steady.floquet_multipliers
    assert abs(dmd[0]) == pytest.approx(abs(exact[0]), rel=1e-3)
    assert np.min(np.abs(exact - dmd[0])) <= 1e-3 * abs(exact[0])
    g = forced_hand.advance(steady.state, 1, "check")
    arnoldi = arnoldi_multipliers(lambda x: forced_hand.advance(x, 1, "check"), steady.state,
                                  g, forced_hand.scale, epsilon=1e-4, steps=12)
    top = exact[:4]
    for mu in top:  # the four slowest modes (two complex pairs), to 1e-6
        assert np.min(np.abs(arnoldi - mu)) <= 1e-6
    assert steady.stable


@pytest.mark.slow
def test_nominal_orbit_against_a_long_poincare_sequence():
    """At a tight tolerance the nominal period-4 orbit converges to a residual of 1e-8
    in the kernel's scaled norm; a continuous run of 240 revolutions from the static
    start passes through the same sections, and its approach to them decays at the
    largest Floquet multiplier per period."""
    # the thesis's leak-free chamber (a seal leak of 3e-7 m² makes it period 1)
    case = hs.default_case(["sim.rtol=1e-10",
                            "sim.orbit_tolerance=1e-8"])
    result = hs.simulate_case(case)
    assert result.orbit == "periodic" and result.period_revs == 4
    assert result.residual <= 3e-8
    mu = np.abs(result.floquet_multipliers)
    assert 0.2 < mu[0] < 0.8
    integrator, static = _integrator(case)
    long = integrator.sections(static.state, 240, "long")
    orbit = result.states[:: result.info["samples_per_revolution"]]  # its 4 sections
    weights = integrator.weights(orbit[0])
    ends = [min(scaled_norm(long[240 - j] - s, weights) for s in orbit) for j in range(4)]
    assert max(ends) <= 1e-6
    # the distance of every 4th section to the orbit, in the linear range (1e-2 ... 1e-6)
    phase = int(np.argmin([scaled_norm(long[240] - s, weights) for s in orbit]))
    distances = np.array([scaled_norm(long[240 - 4 * m] - orbit[phase], weights)
                          for m in range(60)])[::-1]
    linear = (distances < 1e-2) & (distances > 1e-6)
    rate = np.exp(np.polyfit(np.flatnonzero(linear), np.log(distances[linear]), 1)[0])
    assert rate == pytest.approx(mu[0], rel=0.25)


@pytest.mark.slow
def test_labels_and_metrics_do_not_depend_on_the_transient():
    """Over a seeded random sample of 64 points of the design_sensitivity study, the
    regime and orbit labels at sim.transient_s and at 3x it agree for >= 95 % of the
    points, and every analysed metric within 0.5 % for >= 95 %."""
    from hammerstudy.study.robustness import compare_settings
    from hammerstudy.study.study_file import design_factors, load_study_file

    case = hs.default_case()
    study_file = load_study_file("design_sensitivity")
    t0 = case.settings.transient_s
    agreement = compare_settings(case, design_factors(study_file, case), study_file.outputs,
                                 {"sim.transient_s": t0}, {"sim.transient_s": 3 * t0},
                                 n=64, seed=8)
    assert agreement.failed == 0
    assert agreement.label_share >= 0.95, agreement.disagreements
    assert agreement.metric_share >= 0.95, agreement.disagreements


HARD_POINT = ["tool.spring_rate_n_per_m=4000", "tool.bushing_length_m=0.036",
              "tool.mass_body_kg=5.4375"]
THREE_STARTS = "sim.starts=[static,continuation,spin_up]"


def test_seal_leak_makes_the_sealed_orbit_unique():
    """With a seal leak the trapped air mass is set by the leak, not by the history:
    three starts reach the same sealed orbit. Without it (the thesis's chamber), the
    selection picks the member that a vanishing leak would: the starts agree too."""
    leaky = hs.simulate([*HARD_POINT, "tool.leak_area_m2=5e-7", THREE_STARTS])
    assert leaky.metrics["attractor_count"] == 1.0
    assert {s["regime"] for s in leaky.starts} == {"sealed"}
    assert {s["orbit"] for s in leaky.starts} == {"periodic"}
    masses = [hs.simulate([*HARD_POINT, "tool.leak_area_m2=5e-7", f"sim.starts=[{s}]"])
              .metrics["chamber_air_mass_mg"] for s in ("static", "spin_up")]
    assert masses[0] == pytest.approx(masses[1], rel=2e-3)
    sealed = [hs.simulate(["tool.speed_bpm=1300", "tool.leak_area_m2=0", f"sim.starts=[{s}]"])
              for s in ("static", "spin_up")]
    assert all(r.regime == "sealed" for r in sealed)
    trapped = [r.metrics["chamber_air_mass_mg"] for r in sealed]
    assert trapped[0] == pytest.approx(trapped[1], rel=1e-3)


def test_the_hard_point_is_one_attractor_once_the_leak_drift_is_followed():
    """In the leak-free chamber, from rest it seals; the leak balance drifts the trapped
    air until the orifices open, so both starts end in the working cycle."""
    both = hs.simulate([*HARD_POINT, "sim.starts=[static,continuation]"])
    assert both.metrics["attractor_count"] == 1.0
    assert [s["regime"] for s in both.starts] == ["working", "working"]


def test_window_mode_keeps_the_fixed_window():
    result = hs.simulate(["sim.steady=window", "sim.duration_s=1.0", "sim.measure_s=0.3"])
    revolution = 60 / 1830
    assert result.info["measured_revolutions"] == round(0.3 / revolution)
    assert result.orbit == "not_converged" and math.isnan(result.metrics["max_floquet_modulus"])


def test_a_shooting_iterate_that_diverges_fails_the_attempt_not_the_run():
    """An Anderson step is an extrapolation; one that leaves the physical states (the
    integrator raises ``diverged``) ends that attempt, and the search goes on."""
    from types import SimpleNamespace

    from hammerstudy.sim import orbit
    from hammerstudy.sim.integrate import SimulationError

    def advance(x, k, stage):
        raise SimulationError("non-physical state", "diverged")

    sections = np.linspace(1.0, 2.0, 40).reshape(20, 2)
    settings = SimpleNamespace(orbit_tolerance=1e-3)
    note, _shot, found = orbit._shoot(SimpleNamespace(advance=advance), sections, 2, settings,
                               np.ones(2))
    assert found is None and "left the physical states" in note

    def timeout(x, k, stage):
        raise SimulationError("wall-time limit", "timeout")

    with pytest.raises(SimulationError):
        orbit._shoot(SimpleNamespace(advance=timeout), sections, 2, settings, np.ones(2))


def test_periodic_orbit_is_the_orbit_whatever_sim_steady_says():
    import hammerstudy as hs

    # the thesis's leak-free chamber: its nominal orbit is period 4 (the golden file)
    result = hs.periodic_orbit(["sim.steady=window"])
    assert (result.orbit, result.regime, result.period_revs) == ("periodic", "working", 4)
    assert result.stable and result.floquet_multipliers.size
    assert result.residual <= 1e-3
    t = result.series.index.to_numpy()
    revolution_s = 60.0 / 1830.0
    assert t.size * (t[1] - t[0]) == pytest.approx(4 * revolution_s, rel=1e-9)
    with pytest.raises(TypeError):
        hs.periodic_orbit("tool.speed_bpm=2600")


def test_without_the_lyapunov_estimate_a_motion_without_a_period_is_aperiodic():
    """2600 bpm is chaotic at the defaults. With sim.lyapunov=false the same motion is
    ``aperiodic``: not one Lyapunov revolution spent, every metric but the exponent the
    same bit for bit (the estimate never touches the measurement), the exponent NaN, and
    the evidence rests on the search (not borderline by a statistic it does not have)."""
    told = hs.simulate(["tool.speed_bpm=2600"])
    untold = hs.simulate(["tool.speed_bpm=2600", "sim.lyapunov=false"])
    assert told.orbit in ("chaotic", "quasi_periodic") and told.stats["lyapunov_revs"] > 0
    assert untold.orbit == "aperiodic" and "lyapunov_revs" not in untold.stats
    assert math.isnan(untold.metrics["lyapunov_exponent_1_s"])
    exponent = ("lyapunov_exponent_1_s", "lyapunov_exponent_1_s_ci95")
    for key, value in told.metrics.items():
        if key not in exponent:
            assert untold.metrics[key] == value or (math.isnan(value) and
                                                     math.isnan(untold.metrics[key])), key
    assert not untold.orbit_borderline
    assert "chaos or a torus not told apart" in untold.orbit_evidence
    assert "no Lyapunov estimate" in untold.info["note"]


def test_aperiodic_is_only_a_stationary_motion_without_a_stable_period():
    """The two sides of ``aperiodic``'s conditions with ``sim.lyapunov=false``: a motion
    with a stable period stays ``periodic`` (the setting never reaches the orbit's
    search: the same metrics, evidence and stage counts bit for bit), and a motion still
    settling when ``sim.max_settle_s`` runs out stays ``not_converged`` (not stationary,
    so not a verdict on its attractor; the leaking chamber of
    test_a_settle_budget_that_runs_out_is_measured_as_not_converged)."""
    told, untold = hs.simulate([]), hs.simulate(["sim.lyapunov=false"])
    assert (told.orbit, untold.orbit) == ("periodic", "periodic")
    assert untold.period_revs == told.period_revs
    for key, value in told.metrics.items():
        assert untold.metrics[key] == value or (math.isnan(value) and
                                                 math.isnan(untold.metrics[key])), key
    assert (untold.orbit_evidence, untold.stats) == (told.orbit_evidence, told.stats)
    settling = hs.simulate(["sim.transient_s=0.05", "sim.max_settle_s=0.05",
                            "tool.leak_area_m2=3e-7", "sim.lyapunov=false"])
    assert settling.orbit == "not_converged"
    assert settling.info["note"].startswith("still settling after sim.max_settle_s")
