"""Compiled right-hand side of the coupled hand-tool-workpiece model.

Everything here is ``numba.njit(cache=True)`` and takes flat float64 arrays: the
parameter vector indexed by :class:`hammerstudy.models.hammer.P`, the inverse hand
mass matrix and the hand stiffness and damping matrices (index 0 = handle). Nothing
is closed over, so one compilation serves every design point.

State vector (:class:`S`), absolute positions positive downward:
``z_C, z_S, z_B, z_T`` (body, striker, bolt, bit) [m], their velocities [m/s],
``P_UC`` [Pa], ``rho_UC`` [kg/m^3], ``z_E`` (plastic-zone deformation of the
workpiece) [m], then the n hand-arm coordinates and their n velocities.
"""

from __future__ import annotations

import math
from enum import IntEnum

import numba as nb

from ..models.hammer import P

__all__ = [
    "S", "A", "N_TOOL_STATES", "N_SWITCHES", "N_JUMP_SWITCHES", "rhs", "switches",
    "orifice_open_fraction",
]


class S(IntEnum):
    """Indices of the tool states; hand-arm coordinates follow from ``N_TOOL_STATES``."""

    Z_BODY = 0
    Z_STRIKER = 1
    Z_BOLT = 2
    Z_BIT = 3
    V_BODY = 4
    V_STRIKER = 5
    V_BOLT = 6
    V_BIT = 7
    PRESSURE = 8
    DENSITY = 9
    Z_PLASTIC = 10


N_TOOL_STATES = 11


class A(IntEnum):
    """Indices of the auxiliary (derived) outputs written by :func:`rhs`."""

    PISTON_POS = 0  # z_PC [m]
    PISTON_VEL = 1  # dz_PC/dt [m/s]
    ORIFICE_OPEN = 2  # C_AU [-]
    F_STRIKER_BOLT = 3  # F_SB [N]
    F_BOLT_BIT = 4  # F_BT [N]
    F_BOLT_BODY = 5  # F_CB [N]
    F_SPRING = 6  # F_S [N]
    F_CUTTING = 7  # F_TG [N]
    F_HAND_DYNAMIC = 8  # F_dh [N]
    MASS_FLOW_OUT = 9  # air mass flow out of the upper chamber [kg/s] (negative: in)
    CHAMBER_LENGTH = 10  # x [m]
    BUSHING_POS = 11  # z_CBC [m]
    CRANK_ANGLE = 12  # theta [rad]
    NONPHYSICAL = 13  # 1: chamber length <= 0 or P, rho <= 0
    SIZE = 14


N_SWITCHES = 15
#: The first switches mark jumps of the right-hand side (contact gaps: the damper
#: force C*v appears or vanishes; the bushing seat: the spring preload vanishes).
N_JUMP_SWITCHES = 4


@nb.njit(cache=True, inline="always")
def orifice_open_fraction(edge_rel_m, orifice_position_m, orifice_diameter_m):
    """Fraction of the orifice area lying above (``z <`` ) an edge at ``edge_rel_m``.

    Wang (2014) Eq. 3.11: ``C = 1 - (2φ - sin 2φ)/(2π)``,
    ``φ = π/2 - arcsin(2 (z_edge - L_UH)/D_UH)``; 1 when the edge lies below the
    orifice (Eq. 3.4), 0 when above it (Eq. 3.7).
    """
    u = 2.0 * (edge_rel_m - orifice_position_m) / orifice_diameter_m
    if u >= 1.0:
        return 1.0
    if u <= -1.0:
        return 0.0
    phi = 0.5 * math.pi - math.asin(u)
    return 1.0 - (2.0 * phi - math.sin(2.0 * phi)) / (2.0 * math.pi)


@nb.njit(cache=True)
def rhs(t, y, p, hand_minv, hand_k, hand_c, dydt, aux, work):
    """Time derivative of the state, Wang (2014) Eqs. 3.1-3.29 with the hand of Ch. 2.

    Writes ``dydt`` and the derived quantities ``aux`` (indexed by :class:`A`);
    ``work`` is scratch space of at least the hand's size.
    """
    n = hand_minv.shape[0]
    z_c = y[S.Z_BODY]
    v_c = y[S.V_BODY]
    z_sc = y[S.Z_STRIKER] - z_c
    z_bc = y[S.Z_BOLT] - z_c
    z_tc = y[S.Z_BIT] - z_c
    v_sc = y[S.V_STRIKER] - v_c
    v_bc = y[S.V_BOLT] - v_c
    v_tc = y[S.V_BIT] - v_c
    pressure = y[S.PRESSURE]
    density = y[S.DENSITY]
    p_a = p[P.P_A]
    gamma = p[P.GAMMA]

    # Slider-crank piston, Eqs. 3.1-3.2
    r = p[P.R]
    l_rod = p[P.L_ROD]
    if p[P.PISTON_RUNNING] > 0.5:
        omega = p[P.OMEGA]
    else:
        omega = 0.0
    theta = omega * t + p[P.CRANK_PHASE]
    s = math.sin(theta)
    c = math.cos(theta)
    root = math.sqrt(l_rod * l_rod - r * r * s * s)
    z_pc = root - r * c
    v_pc = omega * r * s * (1.0 - r * c / root)

    # Control bushing on the upper control disk or seated, Eq. 3.3; spring, Eq. 3.21
    z_cbc_free = z_bc - p[P.L_UCD]
    if z_cbc_free < p[P.L_CBC_MAX]:
        z_cbc = z_cbc_free
        f_spring = p[P.F_S_MIN] + p[P.K_S] * (p[P.L_CBC_MAX] - z_cbc_free)
    else:
        z_cbc = p[P.L_CBC_MAX]
        f_spring = 0.0

    # Orifice opening C_AU, Eqs. 3.4-3.13: the part of the orifice above the striker's
    # upper edge that the bushing leaves uncovered (above its upper edge or below its
    # lower end).
    l_uh = p[P.L_UH]
    d_uh = p[P.D_UH]
    edge_striker = z_sc - p[P.L_SU]
    edge_bushing = z_cbc - p[P.L_CB]
    frac_striker = orifice_open_fraction(edge_striker, l_uh, d_uh)
    frac_above_bushing = orifice_open_fraction(min(edge_striker, edge_bushing), l_uh, d_uh)
    frac_below_bushing = frac_striker - orifice_open_fraction(z_cbc, l_uh, d_uh)
    if frac_below_bushing < 0.0:
        frac_below_bushing = 0.0
    c_au = frac_above_bushing + frac_below_bushing

    # Upper chamber, Eqs. 3.14-3.17 from mass and energy conservation
    a_uc = p[P.A_UC]
    x = z_sc - z_pc - p[P.L_SP_MIN]
    nonphysical = 0.0
    if x <= 0.0 or pressure <= 0.0 or density <= 0.0:
        nonphysical = 1.0
    area_eff = c_au * p[P.A_UH] + p[P.LEAK_AREA]
    kappa = (gamma - 1.0) / gamma
    critical_ratio = (2.0 / (gamma + 1.0)) ** (1.0 / kappa)
    mdot_out = 0.0
    if area_eff > 0.0 and nonphysical == 0.0:
        if pressure >= p_a:
            p_up = pressure
            rho_up = density
            ratio = p_a / pressure
        else:
            p_up = p_a
            rho_up = p[P.RHO_A]
            ratio = pressure / p_a
        if p[P.CHOKED] > 0.5 and ratio < critical_ratio:
            ratio = critical_ratio
        speed = math.sqrt(2.0 / kappa * p_up / rho_up * max(1.0 - ratio**kappa, 0.0))
        mdot = area_eff * rho_up * ratio ** (1.0 / gamma) * speed
        mdot_out = mdot if pressure >= p_a else -mdot
    x_safe = x if x > 1e-9 else 1e-9
    volume_rate_term = v_pc - v_sc  # -(dV/dt)/A_UC
    if mdot_out >= 0.0:
        # outflow carries the chamber's own enthalpy
        dp = gamma * pressure / x_safe * (volume_rate_term - mdot_out / (density * a_uc))
    else:
        # inflow brings the atmosphere's stagnation enthalpy
        dp = gamma * pressure / x_safe * volume_rate_term - gamma * (
            p_a / p[P.RHO_A]
        ) * mdot_out / (a_uc * x_safe)
    drho = density / x_safe * volume_rate_term - mdot_out / (a_uc * x_safe)

    # Contact pairs, Eqs. 3.30-3.44: linear spring-damper, active while compressed
    clip = p[P.CLIP] > 0.5
    f_sb = 0.0
    gap_sb = z_sc - z_bc + p[P.L_BS_MIN]
    if gap_sb > 0.0:
        f_sb = p[P.K_SB] * gap_sb + p[P.C_SB] * (v_sc - v_bc)
        if clip and f_sb < 0.0:
            f_sb = 0.0
    f_bt = 0.0
    gap_bt = z_bc - z_tc + p[P.L_TB_MIN]
    if gap_bt > 0.0:
        f_bt = p[P.K_BT] * gap_bt + p[P.C_BT] * (v_bc - v_tc)
        if clip and f_bt < 0.0:
            f_bt = 0.0
    f_cb = 0.0
    gap_cb = p[P.L_BC_MIN] - z_bc
    if gap_cb > 0.0:
        f_cb = p[P.K_CB] * gap_cb - p[P.C_CB] * v_bc
        if clip and f_cb < 0.0:
            f_cb = 0.0

    # Workpiece, Eqs. 3.27-3.29: K_E in series with K_P || C_P
    z_e = y[S.Z_PLASTIC]
    elastic = y[S.Z_BIT] - (p[P.L_BC_MIN] + p[P.L_TB_MIN]) - z_e
    if p[P.TIP_SEPARATION] > 0.5 and elastic < 0.0:
        f_tg = 0.0
    else:
        f_tg = p[P.K_E] * elastic
    dz_e = (f_tg - p[P.K_P] * z_e) / p[P.C_P]

    # Hand-arm: F_dh = -(K[0,:]·[z_c, q] + C[0,:]·[dz_c, dq]); M q'' = -(K[1:,:]... )
    handle = z_c - p[P.HANDLE_REF]
    f_dh = -(hand_k[0, 0] * handle + hand_c[0, 0] * v_c)
    base = N_TOOL_STATES
    for j in range(n):
        f_dh -= hand_k[0, 1 + j] * y[base + j] + hand_c[0, 1 + j] * y[base + n + j]
    for i in range(n):
        force = -(hand_k[1 + i, 0] * handle + hand_c[1 + i, 0] * v_c)
        for j in range(n):
            force -= hand_k[1 + i, 1 + j] * y[base + j] + hand_c[1 + i, 1 + j] * y[base + n + j]
        work[i] = force
    for i in range(n):
        dydt[base + i] = y[base + n + i]
        acc = 0.0
        for k in range(n):
            acc += hand_minv[i, k] * work[k]
        dydt[base + n + i] = acc

    # Friction, Eqs. 3.22-3.23
    f_fs = p[P.C_FS] * v_sc
    f_ft = p[P.C_FT] * v_tc
    g = p[P.G]
    pressure_force = (pressure - p_a) * a_uc

    # Equations of motion, Eqs. 3.18 and 3.24-3.26 (absolute accelerations)
    a_body = (
        p[P.BODY_MASS_ONLY] * g
        + p[P.F_PUSH]
        + f_dh
        - f_cb
        - f_spring
        + f_ft
        + f_fs
        - pressure_force
    ) / p[P.M_C]
    a_striker = (p[P.M_S] * g + pressure_force - f_fs - f_sb) / p[P.M_S]
    a_bolt = (p[P.M_B] * g + f_spring + f_sb + f_cb - f_bt) / p[P.M_B]
    a_bit = (p[P.M_T] * g + f_bt - f_ft - f_tg) / p[P.M_T]

    dydt[S.Z_BODY] = v_c
    dydt[S.Z_STRIKER] = y[S.V_STRIKER]
    dydt[S.Z_BOLT] = y[S.V_BOLT]
    dydt[S.Z_BIT] = y[S.V_BIT]
    dydt[S.V_BODY] = a_body
    dydt[S.V_STRIKER] = a_striker
    dydt[S.V_BOLT] = a_bolt
    dydt[S.V_BIT] = a_bit
    dydt[S.PRESSURE] = dp
    dydt[S.DENSITY] = drho
    dydt[S.Z_PLASTIC] = dz_e

    aux[A.PISTON_POS] = z_pc
    aux[A.PISTON_VEL] = v_pc
    aux[A.ORIFICE_OPEN] = c_au
    aux[A.F_STRIKER_BOLT] = f_sb
    aux[A.F_BOLT_BIT] = f_bt
    aux[A.F_BOLT_BODY] = f_cb
    aux[A.F_SPRING] = f_spring
    aux[A.F_CUTTING] = f_tg
    aux[A.F_HAND_DYNAMIC] = f_dh
    aux[A.MASS_FLOW_OUT] = mdot_out
    aux[A.CHAMBER_LENGTH] = x
    aux[A.BUSHING_POS] = z_cbc
    aux[A.CRANK_ANGLE] = theta
    aux[A.NONPHYSICAL] = nonphysical


@nb.njit(cache=True)
def switches(y, p, sw):
    """Switching functions whose sign changes mark the model's non-smooth events.

    Contact onsets and ends (striker-bolt, bolt-bit, bolt-body), the bushing seating,
    the striker and bushing edges passing the orifice rims, the chamber pressure
    crossing atmospheric (flow reversal), with tip separation on the tip leaving the
    workpiece, and with clipping on the contact forces reaching zero. The integrator
    shortens a step to meet the first change (see ``integrate_dopri5``).
    """
    z_c = y[S.Z_BODY]
    z_sc = y[S.Z_STRIKER] - z_c
    z_bc = y[S.Z_BOLT] - z_c
    z_tc = y[S.Z_BIT] - z_c
    sw[0] = z_sc - z_bc + p[P.L_BS_MIN]
    sw[1] = z_bc - z_tc + p[P.L_TB_MIN]
    sw[2] = p[P.L_BC_MIN] - z_bc
    z_cbc_free = z_bc - p[P.L_UCD]
    sw[3] = z_cbc_free - p[P.L_CBC_MAX]
    z_cbc = min(z_cbc_free, p[P.L_CBC_MAX])
    rim_low = p[P.L_UH] + 0.5 * p[P.D_UH]
    rim_high = p[P.L_UH] - 0.5 * p[P.D_UH]
    edge_striker = z_sc - p[P.L_SU]
    edge_bushing = z_cbc - p[P.L_CB]
    sw[4] = edge_striker - rim_low
    sw[5] = edge_striker - rim_high
    sw[6] = edge_bushing - rim_low
    sw[7] = edge_bushing - rim_high
    sw[8] = z_cbc - rim_low
    sw[9] = z_cbc - rim_high
    sw[10] = y[S.PRESSURE] - p[P.P_A]
    if p[P.TIP_SEPARATION] > 0.5:
        sw[11] = y[S.Z_BIT] - (p[P.L_BC_MIN] + p[P.L_TB_MIN]) - y[S.Z_PLASTIC]
    else:
        sw[11] = 1.0
    if p[P.CLIP] > 0.5:  # clipped contact forces have a kink where they reach zero
        v_c = y[S.V_BODY]
        sw[12] = p[P.K_SB] * sw[0] + p[P.C_SB] * (y[S.V_STRIKER] - y[S.V_BOLT])
        sw[13] = p[P.K_BT] * sw[1] + p[P.C_BT] * (y[S.V_BOLT] - y[S.V_BIT])
        sw[14] = p[P.K_CB] * sw[2] - p[P.C_CB] * (y[S.V_BOLT] - v_c)
    else:
        sw[12] = sw[13] = sw[14] = 1.0
