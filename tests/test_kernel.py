"""The kernel's shortcuts against independent calculations.

The right-hand side takes three shortcuts for speed (benchmarks/README.md,
``bench_solver.py``): the crank's sine and cosine from one argument reduction
(:func:`~hammerstudy.kernel.hammer.crank_sincos`), the hand-arm's ``M^-1`` folded into
one coupling matrix once per run (:func:`~hammerstudy.kernel.pack.hand_coupling`), and
the nozzle law's constants packed once, the orifice and the leak sharing one pair of
powers. Each is checked here against the straightforward calculation: the C library's
``sin``/``cos``, a linear solve of the hand's equations of motion, and Wang (2014) Eqs.
3.16-3.17 written out with numpy.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import hammerstudy as hs
from hammerstudy.kernel.hammer import (
    CRANK_SINCOS_LIMIT_RAD,
    N_SWITCHES,
    N_TOOL_STATES,
    A,
    P,
    S,
    Switch,
    crank_sincos,
    rhs,
    switches,
)
from hammerstudy.sim.integrate import Integrator
from hammerstudy.sim.run import static_initial_state

#: |crank_sincos - math.sin/cos| at most this: half an ulp of 1 (1.1e-16) and a little.
SINCOS_ABS_TOLERANCE = 1.2e-16


def _integrator(overrides=()):
    case = hs.default_case(list(overrides))
    static, reference = static_initial_state(case.tool, case.workpiece, case.hand)
    integrator = Integrator(case.tool, case.workpiece, case.hand, case.settings,
                            handle_reference_m=reference)
    return case, integrator, static.state.copy()


def _rhs(integrator, t, y, mode=None):
    """The kernel's derivatives and auxiliary outputs at ``(t, y)`` (mode from signs)."""
    p, hand = integrator.model
    if mode is None:
        sw = np.empty(N_SWITCHES)
        switches(y, p, sw)
        mode = (sw > 0.0).astype(float)
    dy, aux = np.empty(y.size), np.empty(int(A.SIZE))
    rhs(t, y, p, hand, mode, dy, aux, np.empty(hand.shape[1]))
    return dy, aux


def test_crank_sincos_is_the_c_librarys_within_half_an_ulp_of_one():
    rng = np.random.default_rng(23)
    quarter = math.pi / 2
    angles = np.concatenate([
        rng.uniform(-50.0, 5e3, 200_000),  # a run's crank angles (1830 bpm: 192 rad/s)
        rng.uniform(5e3, CRANK_SINCOS_LIMIT_RAD, 50_000),
        np.arange(-8, 4000) * quarter,  # the quadrant boundaries, and beside them
        np.arange(1, 4000) * quarter + 1e-9, np.arange(1, 4000) * quarter - 1e-9,
        [0.0, -0.0, 1e-300, math.pi / 4, -math.pi / 4],
    ])
    worst_sin = worst_cos = 0.0
    for theta in angles:
        s, c = crank_sincos(theta)
        worst_sin = max(worst_sin, abs(s - math.sin(theta)))
        worst_cos = max(worst_cos, abs(c - math.cos(theta)))
    assert worst_sin <= SINCOS_ABS_TOLERANCE
    assert worst_cos <= SINCOS_ABS_TOLERANCE


def test_crank_sincos_is_the_c_librarys_beyond_its_limit():
    for theta in (CRANK_SINCOS_LIMIT_RAD, 3.7e7, -2.5e6):
        assert crank_sincos(theta) == (math.sin(theta), math.cos(theta))
    for theta in (math.inf, -math.inf, math.nan):  # a state gone wrong stays NaN
        assert all(math.isnan(v) for v in crank_sincos(theta))


@pytest.mark.parametrize("hav", ["adewusi_6dof_p75", "iso10068_4dof", "none"])
def test_hand_coupling_solves_the_hands_equations_of_motion(hav):
    """q'' from the packed coupling against ``solve(M, -(K x + C v))`` and F_dh against
    ``-(K[0] x + C[0] v)`` (Ch. 2), at random hand states."""
    case, integrator, y = _integrator([f"hav={hav}"])
    hand = case.hand
    n = len(hand.coordinate_names)
    k = np.asarray(hand.stiffness_matrix).reshape(n + 1, n + 1)
    c = np.asarray(hand.damping_matrix).reshape(n + 1, n + 1)
    reference = integrator.model.parameters[P.HANDLE_REF]
    rng = np.random.default_rng(7)
    for _ in range(20):
        y = y.copy()
        y[S.Z_BODY] += rng.normal(0.0, 1e-3)
        y[S.V_BODY] = rng.normal(0.0, 0.5)
        y[N_TOOL_STATES:] = rng.normal(0.0, 1e-3, 2 * n)
        dy, aux = _rhs(integrator, 0.01, y)
        x = np.concatenate([[y[S.Z_BODY] - reference], y[N_TOOL_STATES:N_TOOL_STATES + n]])
        v = np.concatenate([[y[S.V_BODY]], y[N_TOOL_STATES + n:]])
        force_dh = -(k[0] @ x + c[0] @ v)
        assert aux[A.F_HAND_DYNAMIC] == pytest.approx(force_dh, rel=1e-12, abs=1e-12)
        if n:
            q_acc = np.linalg.solve(hand.mass_matrix, -(k[1:] @ x + c[1:] @ v))
            np.testing.assert_allclose(dy[N_TOOL_STATES + n:], q_acc, rtol=1e-10,
                                       atol=1e-10 * np.abs(q_acc).max())
            np.testing.assert_array_equal(dy[N_TOOL_STATES:N_TOOL_STATES + n],
                                          y[N_TOOL_STATES + n:])


def _nozzle_flux(p_up, rho_up, ratio, gamma, choked):
    """Wang (2014) Eqs. 3.16-3.17 as written: [kg/(s m^2)]; choked: the ratio held at
    the critical one below it."""
    critical = (2.0 / (gamma + 1.0)) ** (gamma / (gamma - 1.0))
    if choked:
        ratio = max(ratio, critical)
    return rho_up * ratio ** (1.0 / gamma) * np.sqrt(
        2.0 * gamma / (gamma - 1.0) * p_up / rho_up * (1.0 - ratio ** ((gamma - 1.0) / gamma)))


@pytest.mark.parametrize("choked", [False, True])
@pytest.mark.parametrize("leak", [0.0, 3e-7])
def test_chamber_mass_flow_is_the_nozzle_law(choked, leak):
    """The chamber's mass flow (aux MASS_FLOW_OUT) at pressures that blow out through a
    subsonic and a sonic throat and that draw air in, against Eqs. 3.16-3.17 with the
    kernel's own open fraction of the orifices (the geometry is not what this checks):
    the orifices choke only with tool.choked_flow, the seal leak wherever it is sonic."""
    overrides = [f"tool.choked_flow={str(choked).lower()}", f"tool.leak_area_m2={leak:g}"]
    case, integrator, y = _integrator(overrides)
    p = integrator.model.parameters
    p_a, rho_a, gamma = p[P.P_A], p[P.RHO_A], p[P.GAMMA]
    # states of a revolution of the nominal motion: the orifices closed, partly and
    # wholly open; the chamber's pressure and density then set here
    record = integrator.sampled(y, 3, "test", per_rev=200, first_sample_revolution=2)
    mode = np.zeros(N_SWITCHES)  # contacts open: only the chamber matters here
    mode[Switch.STRIKER_BOLT_FORCE:] = 1.0
    opened = 0
    for j in range(0, record.states.shape[1], 4):
        for pressure in (0.3 * p_a, 0.95 * p_a, 1.3 * p_a, 1.9 * p_a, 2.5 * p_a, 5.0 * p_a):
            state = record.states[:, j].copy()
            state[S.PRESSURE] = pressure
            state[S.DENSITY] = rho_a * (pressure / p_a) ** (1.0 / gamma)
            _, aux = _rhs(integrator, 0.0, state, mode)
            area = aux[A.ORIFICE_OPEN] * p[P.A_UH]
            opened += area > 0.0
            outflow = pressure >= p_a
            p_up, rho_up = (pressure, state[S.DENSITY]) if outflow else (p_a, rho_a)
            ratio = p_a / pressure if outflow else pressure / p_a
            expected = (area * _nozzle_flux(p_up, rho_up, ratio, gamma, choked)
                        + leak * _nozzle_flux(p_up, rho_up, ratio, gamma, True))
            expected = expected if outflow else -expected
            assert aux[A.MASS_FLOW_OUT] == pytest.approx(expected, rel=1e-12, abs=1e-18), (
                j, pressure)
    assert 20 < opened < record.states.shape[1] // 4 * 6  # open in some states, not all
