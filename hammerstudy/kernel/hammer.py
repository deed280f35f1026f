"""The compiled kernel: right-hand side, integrators and the flat-array layout.

Everything jitted lives in this one module, with every compile-time constant it uses
(the index enums :class:`P`, :class:`S`, :class:`A`), because numba's on-disk cache
(``cache=True``) is invalidated only when the source file of a function changes: a
jitted integrator in another file would keep an inlined, stale right-hand side.

Arrays, all float64 and passed as arguments (nothing is closed over, so one
compilation serves every design point):

* ``p`` — the parameters, indexed by :class:`P` (:func:`pack_parameters`);
* ``hand_minv`` (n×n), ``hand_k``, ``hand_c`` ((n+1)×(n+1), index 0 the handle) — the
  hand-arm model;
* ``y`` — the state (:class:`S`), absolute positions positive downward: ``z_C, z_S,
  z_B, z_T`` (body, striker, bolt, bit) [m], their velocities [m/s], ``P_UC`` [Pa],
  ``rho_UC`` [kg/m^3], ``z_E`` (plastic-zone deformation of the workpiece) [m], then
  the n hand-arm coordinates and their n velocities.

Integrators: adaptive Dormand-Prince 5(4) with dense output and switch location, and
fixed-step classical RK4 as a cross-check. Both write the state, its derivative and
the auxiliary outputs on a fixed sampling grid (channel-major, ``(channels,
samples)``, so that reductions read contiguous channels) and return a status code
(:data:`STATUS`). References: Dormand & Prince (1980), *J. Comput. Appl. Math.* 6,
19-26; dense output and step control after Hairer, Nørsett & Wanner, *Solving
Ordinary Differential Equations I*, 2nd ed. (1993), §II.4-II.6 (DOPRI5), §IV.2 (PI
control).
"""

from __future__ import annotations

import math
import time
from enum import IntEnum

import numba as nb
import numpy as np

from ..models.hammer import ToolParameters, WorkpieceParameters, orifice_area_m2
from ..models.hand_arm import HandArmModel

__all__ = [
    "P",
    "S",
    "A",
    "PEAK",
    "STAT",
    "STATUS",
    "N_TOOL_STATES",
    "N_SWITCHES",
    "orifice_open_fraction",
    "rhs",
    "switches",
    "integrate_dopri5",
    "integrate_rk4",
    "pack_parameters",
    "n_states",
]


class P(IntEnum):
    """Indices into the kernel's flat parameter array (see :func:`pack_parameters`).

    An ``IntEnum`` so the compiled kernel reads its members as compile-time constants."""

    OMEGA = 0  # crank speed [rad/s]
    CRANK_PHASE = 1  # crank angle at t = 0 [rad]
    R = 2  # crank radius [m]
    L_ROD = 3
    A_UC = 4
    A_UH = 5  # total orifice area [m^2]
    D_UH = 6
    L_UH = 7
    L_SP_MIN = 8
    L_SU = 9
    L_BS_MIN = 10
    L_BC_MIN = 11
    L_TB_MIN = 12
    L_CBC_MAX = 13
    L_UCD = 14
    L_CB = 15
    F_S_MIN = 16
    K_S = 17
    M_C = 18  # body mass plus the hand's contact (tissue) mass [kg]
    M_S = 19
    M_B = 20
    M_T = 21
    C_FS = 22
    C_FT = 23
    K_SB = 24
    C_SB = 25
    K_BT = 26
    C_BT = 27
    K_CB = 28
    C_CB = 29
    P_A = 30
    RHO_A = 31
    GAMMA = 32
    G = 33
    CHOKED = 34  # 1.0: choked-flow option on
    CLIP = 35  # 1.0: contact forces clipped at zero
    LEAK_AREA = 36
    K_E = 37
    K_P = 38
    C_P = 39
    TIP_SEPARATION = 40
    F_PUSH = 41
    BODY_MASS_ONLY = 42  # M_C without the contact mass: weight term [kg]
    HANDLE_REF = 43  # absolute body position where the hand's deviation is zero [m]
    PISTON_RUNNING = 44  # 0.0 stops the piston (checks)
    N_HAND = 45  # number of internal hand-arm coordinates
    SIZE = 46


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


#: Switching functions: the places where the right-hand side jumps (contact gaps,
#: where the damper force C*v appears or vanishes; the bushing seat, where the spring
#: preload vanishes). Kinks (orifice rims, P_UC = P_a, a clipped force reaching zero,
#: the tip leaving the workpiece) are left to the error control: locating them cost a
#: third more right-hand-side calls and moved no metric by more than 0.05 %. With
#: ``clip_contact_forces`` on, the force reaching zero ends a contact, so it is located
#: too (switches 4-6, constant otherwise).
N_SWITCHES = 7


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
    """Switching functions whose sign changes mark jumps of the right-hand side:
    the striker-bolt, bolt-bit and bolt-body contact gaps (positive in contact), the
    bushing seat (positive when seated) and, with clipping on, the three contact forces.
    The integrator lands a step just before the first change and crosses it with a tiny
    step (see :func:`integrate_dopri5`).
    """
    z_c = y[S.Z_BODY]
    z_bc = y[S.Z_BOLT] - z_c
    sw[0] = (y[S.Z_STRIKER] - z_c) - z_bc + p[P.L_BS_MIN]
    sw[1] = z_bc - (y[S.Z_BIT] - z_c) + p[P.L_TB_MIN]
    sw[2] = p[P.L_BC_MIN] - z_bc
    sw[3] = z_bc - p[P.L_UCD] - p[P.L_CBC_MAX]
    if p[P.CLIP] > 0.5:
        sw[4] = p[P.K_SB] * sw[0] + p[P.C_SB] * (y[S.V_STRIKER] - y[S.V_BOLT])
        sw[5] = p[P.K_BT] * sw[1] + p[P.C_BT] * (y[S.V_BOLT] - y[S.V_BIT])
        sw[6] = p[P.K_CB] * sw[2] - p[P.C_CB] * (y[S.V_BOLT] - y[S.V_BODY])
    else:
        sw[4] = sw[5] = sw[6] = 1.0


# ------------------------------------------------------------------ integrators
AUX_SIZE = int(A.SIZE)

#: Return codes of the integrators.
STATUS = {
    0: "ok",
    1: "non-physical state (chamber length <= 0 or pressure/density <= 0)",
    2: "state became NaN or infinite",
    3: "step limit reached",
    4: "step size underflow",
    5: "wall-time limit reached (sim.max_wall_s)",
}


class STAT(IntEnum):
    """Indices of the integrator statistics array."""

    ACCEPTED = 0
    REJECTED = 1
    RHS_CALLS = 2
    STRIKER_BOLT_ONSETS = 3
    BOLT_BIT_ONSETS = 4
    BOLT_BODY_ONSETS = 5
    T_STOP = 6
    EVENT_RETRIES = 7
    SIZE = 8


class PEAK(IntEnum):
    """Indices of the extrema tracked over the measured window (``peaks`` array)."""

    BIT_ACC_MAX = 0
    BIT_ACC_MIN = 1
    BODY_ACC_MAX = 2
    BODY_ACC_MIN = 3
    CUTTING_MAX = 4
    SIZE = 5


@nb.njit(cache=True, inline="always")
def _track_peaks(dy, aux, peaks):
    a = dy[S.V_BIT]
    if a > peaks[PEAK.BIT_ACC_MAX]:
        peaks[PEAK.BIT_ACC_MAX] = a
    if a < peaks[PEAK.BIT_ACC_MIN]:
        peaks[PEAK.BIT_ACC_MIN] = a
    a = dy[S.V_BODY]
    if a > peaks[PEAK.BODY_ACC_MAX]:
        peaks[PEAK.BODY_ACC_MAX] = a
    if a < peaks[PEAK.BODY_ACC_MIN]:
        peaks[PEAK.BODY_ACC_MIN] = a
    if aux[A.F_CUTTING] > peaks[PEAK.CUTTING_MAX]:
        peaks[PEAK.CUTTING_MAX] = aux[A.F_CUTTING]


# Dormand-Prince 5(4) tableau
C2, C3, C4, C5 = 1.0 / 5.0, 3.0 / 10.0, 4.0 / 5.0, 8.0 / 9.0
A21 = 1.0 / 5.0
A31, A32 = 3.0 / 40.0, 9.0 / 40.0
A41, A42, A43 = 44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0
A51, A52, A53, A54 = 19372.0 / 6561.0, -25360.0 / 2187.0, 64448.0 / 6561.0, -212.0 / 729.0
A61, A62, A63, A64, A65 = (
    9017.0 / 3168.0,
    -355.0 / 33.0,
    46732.0 / 5247.0,
    49.0 / 176.0,
    -5103.0 / 18656.0,
)
A71, A73, A74, A75, A76 = 35.0 / 384.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0, 11.0 / 84.0
E1, E3, E4, E5, E6, E7 = (
    71.0 / 57600.0,
    -71.0 / 16695.0,
    71.0 / 1920.0,
    -17253.0 / 339200.0,
    22.0 / 525.0,
    -1.0 / 40.0,
)
D1, D3, D4, D5, D6, D7 = (
    -12715105075.0 / 11282082432.0,
    87487479700.0 / 32700410799.0,
    -10690763975.0 / 1880347072.0,
    701980252875.0 / 199316789632.0,
    -1453857185.0 / 822651844.0,
    69997945.0 / 29380423.0,
)


@nb.njit(cache=True)
def _past(deadline):
    """Whether the wall clock is past ``deadline`` (a ``time.perf_counter()`` value)."""
    with nb.objmode(now="float64"):
        now = time.perf_counter()
    return now > deadline


@nb.njit(cache=True, inline="always")
def _dense(r1, r2, r3, r4, r5, theta, out):
    t1 = 1.0 - theta
    for i in range(out.shape[0]):
        out[i] = r1[i] + theta * (r2[i] + t1 * (r3[i] + theta * (r4[i] + t1 * r5[i])))


@nb.njit(cache=True, inline="always")
def _count_onsets(sw_old, sw_new, t_new, onset_times, stats):
    if sw_old[0] <= 0.0 < sw_new[0]:
        k = int(stats[STAT.STRIKER_BOLT_ONSETS])
        if k < onset_times.shape[0]:
            onset_times[k] = t_new
        stats[STAT.STRIKER_BOLT_ONSETS] += 1.0
    if sw_old[1] <= 0.0 < sw_new[1]:
        stats[STAT.BOLT_BIT_ONSETS] += 1.0
    if sw_old[2] <= 0.0 < sw_new[2]:
        stats[STAT.BOLT_BODY_ONSETS] += 1.0


@nb.njit(cache=True)
def _sample(t, y, p, minv, hk, hc, j, out_y, out_dy, out_aux, dy, aux, work):
    rhs(t, y, p, minv, hk, hc, dy, aux, work)
    for i in range(y.shape[0]):
        out_y[i, j] = y[i]
        out_dy[i, j] = dy[i]
    for i in range(aux.shape[0]):
        out_aux[i, j] = aux[i]


@nb.njit(cache=True)
def integrate_dopri5(
    y0,
    t0,
    p,
    minv,
    hk,
    hc,
    rtol,
    scale,
    rel_weight,
    h_init,
    h_max,
    h_event_min,
    t_out0,
    dt_out,
    out_y,
    out_dy,
    out_aux,
    t_count0,
    max_steps,
    onset_times,
    peaks,
    stats,
    deadline,
):
    """Integrate from ``t0`` to the last sample time ``t_out0 + (n_out - 1) dt_out``.

    Error control: ``err = rms(e_i / (rtol (scale_i + rel_weight_i max|y_i|)))``.
    A step over which a switching function changes sign is shortened to end just
    before the first change (located on the dense output by Illinois regula falsi),
    which is then crossed by a step of at most ``h_event_min``, so contact onsets and
    releases and the orifice edges are resolved rather than smeared over a long step. Onsets of the
    three contact pairs after ``t_count0`` are counted in ``stats``; the times of the
    striker-bolt onsets go to ``onset_times`` (as many as it holds). ``deadline`` (a
    ``time.perf_counter()`` value, 0 for none) stops the run with status 5.
    """
    ns = y0.shape[0]
    n_out = out_y.shape[1]
    t_end = t_out0 + (n_out - 1) * dt_out
    nhand = max(minv.shape[0], 1)
    work = np.empty(nhand)
    aux = np.empty(AUX_SIZE)
    k1 = np.empty(ns)
    k2 = np.empty(ns)
    k3 = np.empty(ns)
    k4 = np.empty(ns)
    k5 = np.empty(ns)
    k6 = np.empty(ns)
    k7 = np.empty(ns)
    ytmp = np.empty(ns)
    ynew = np.empty(ns)
    yint = np.empty(ns)
    r2 = np.empty(ns)
    r3 = np.empty(ns)
    r4 = np.empty(ns)
    r5 = np.empty(ns)
    dy = np.empty(ns)
    sw_old = np.empty(N_SWITCHES)
    sw_new = np.empty(N_SWITCHES)
    sw_mid = np.empty(N_SWITCHES)

    y = y0.copy()
    t = t0
    rhs(t, y, p, minv, hk, hc, k1, aux, work)
    stats[STAT.RHS_CALLS] += 1
    switches(y, p, sw_old)
    j = 0
    while j < n_out and t_out0 + j * dt_out <= t + 1e-15:
        if abs(t_out0 + j * dt_out - t) <= 1e-15:
            _sample(t, y, p, minv, hk, hc, j, out_y, out_dy, out_aux, dy, aux, work)
        j += 1

    h = min(h_init, h_max)
    h_resume = -1.0  # step proposal saved while a step is cut short at a switch
    last_rejected = False
    err_old = 1e-4
    steps = 0
    while t < t_end:
        if steps >= max_steps:
            stats[STAT.T_STOP] = t
            return 3
        steps += 1
        if deadline > 0.0 and (steps & 1023) == 0 and _past(deadline):
            stats[STAT.T_STOP] = t
            return 5
        if t + h > t_end:
            h = t_end - t
        if h < 1e-14:
            stats[STAT.T_STOP] = t
            return 4
        if h <= 2.0 * h_event_min:
            # the step across a jump (or the last sliver before t_end): explicit Euler,
            # exact to O(h * jump) ~ 1e-7 m/s, for 1 RHS call instead of 6
            for i in range(ns):
                ynew[i] = y[i] + h * k1[i]
            rhs(t + h, ynew, p, minv, hk, hc, k7, aux, work)
            stats[STAT.RHS_CALLS] += 1
            err = 0.0
            for i in range(ns):
                r2[i] = ynew[i] - y[i]
                r3[i] = 0.0
                r4[i] = r2[i] - h * k7[i]
                r5[i] = 0.0
            switches(ynew, p, sw_new)
        else:
            for i in range(ns):
                ytmp[i] = y[i] + h * A21 * k1[i]
            rhs(t + C2 * h, ytmp, p, minv, hk, hc, k2, aux, work)
            for i in range(ns):
                ytmp[i] = y[i] + h * (A31 * k1[i] + A32 * k2[i])
            rhs(t + C3 * h, ytmp, p, minv, hk, hc, k3, aux, work)
            for i in range(ns):
                ytmp[i] = y[i] + h * (A41 * k1[i] + A42 * k2[i] + A43 * k3[i])
            rhs(t + C4 * h, ytmp, p, minv, hk, hc, k4, aux, work)
            for i in range(ns):
                ytmp[i] = y[i] + h * (A51 * k1[i] + A52 * k2[i] + A53 * k3[i] + A54 * k4[i])
            rhs(t + C5 * h, ytmp, p, minv, hk, hc, k5, aux, work)
            for i in range(ns):
                ytmp[i] = y[i] + h * (
                    A61 * k1[i] + A62 * k2[i] + A63 * k3[i] + A64 * k4[i] + A65 * k5[i]
                )
            rhs(t + h, ytmp, p, minv, hk, hc, k6, aux, work)
            for i in range(ns):
                ynew[i] = y[i] + h * (
                    A71 * k1[i] + A73 * k3[i] + A74 * k4[i] + A75 * k5[i] + A76 * k6[i]
                )
            rhs(t + h, ynew, p, minv, hk, hc, k7, aux, work)
            stats[STAT.RHS_CALLS] += 6
            err = 0.0
            for i in range(ns):
                e = h * (
                    E1 * k1[i] + E3 * k3[i] + E4 * k4[i] + E5 * k5[i] + E6 * k6[i] + E7 * k7[i]
                )
                sc = rtol * (scale[i] + rel_weight[i] * max(abs(y[i]), abs(ynew[i])))
                err += (e / sc) ** 2
            err = math.sqrt(err / ns)
            if not (err == err):  # NaN in the trial step: treat as a failed step
                err = 1e10
            if err > 1.0:
                h *= max(0.2, 0.9 * err**-0.2)
                last_rejected = True
                stats[STAT.REJECTED] += 1
                continue

            # dense-output coefficients (also used to locate switches)
            for i in range(ns):
                r2[i] = ynew[i] - y[i]
                r3[i] = h * k1[i] - r2[i]
                r4[i] = r2[i] - h * k7[i] - r3[i]
                r5[i] = h * (
                    D1 * k1[i] + D3 * k3[i] + D4 * k4[i] + D5 * k5[i] + D6 * k6[i] + D7 * k7[i]
                )
            switches(ynew, p, sw_new)
            # Locate the first switch on the dense output (Illinois regula falsi) and land
            # just *before* it: the right-hand side jumps there (a contact releasing under
            # damper tension drops C*v to zero, the seating bushing drops the spring
            # preload), and a step ending past the jump would see the new branch in its
            # last stages. The switch is then crossed by a step of at most h_event_min.
            before_first = 2.0
            after_first = 2.0
            for k in range(N_SWITCHES):
                if (sw_old[k] > 0.0) != (sw_new[k] > 0.0):
                    lo, hi = 0.0, 1.0
                    f_lo, f_hi = sw_old[k], sw_new[k]
                    side = 0
                    for _ in range(8):
                        th = (lo * f_hi - hi * f_lo) / (f_hi - f_lo)
                        _dense(y, r2, r3, r4, r5, th, yint)
                        switches(yint, p, sw_mid)
                        f_mid = sw_mid[k]
                        if (f_mid > 0.0) == (f_lo > 0.0):
                            lo, f_lo = th, f_mid
                            if side == -1:
                                f_hi *= 0.5
                            side = -1
                        else:
                            hi, f_hi = th, f_mid
                            if side == 1:
                                f_lo *= 0.5
                            side = 1
                        if (hi - lo) * h < h_event_min:
                            break
                    if hi < after_first:
                        after_first = hi
                        before_first = lo
            if after_first <= 1.0:
                if before_first * h > h_event_min:
                    h_cut = before_first * h
                else:
                    h_cut = after_first * h + h_event_min
                if h_cut < h * (1.0 - 1e-6) and h > 2.0 * h_event_min:
                    if h_resume < 0.0:
                        h_resume = h
                    h = h_cut
                    stats[STAT.EVENT_RETRIES] += 1
                    continue

        # accept
        for i in range(ns):
            if not (ynew[i] - ynew[i] == 0.0):
                stats[STAT.T_STOP] = t + h
                return 2
        if aux[A.NONPHYSICAL] > 0.0:  # aux holds the values at (t + h, ynew)
            stats[STAT.T_STOP] = t + h
            return 1
        t_new = t + h
        if t_new > t_count0:
            _count_onsets(sw_old, sw_new, t_new, onset_times, stats)
            # k7 and aux hold the values at the step end: steps land just before the
            # jumps, so this catches the extremes the sampling grid may fall beside
            _track_peaks(k7, aux, peaks)
        while j < n_out and t_out0 + j * dt_out <= t_new * (1.0 + 1e-15):
            tj = t_out0 + j * dt_out
            theta = (tj - t) / h
            _dense(y, r2, r3, r4, r5, theta, yint)
            _sample(tj, yint, p, minv, hk, hc, j, out_y, out_dy, out_aux, dy, aux, work)
            if tj >= t_count0:
                _track_peaks(dy, aux, peaks)
            j += 1
        stats[STAT.ACCEPTED] += 1
        t = t_new
        for i in range(ns):
            y[i] = ynew[i]
            k1[i] = k7[i]
        for k in range(N_SWITCHES):
            sw_old[k] = sw_new[k]
        # PI step-size control (Hairer, Nørsett & Wanner 1993, §IV.2; DOPRI5's beta = 0.04)
        fac = min(10.0, max(0.2, 0.9 * max(err, 1e-10) ** -0.17 * err_old**0.04))
        err_old = max(err, 1e-4)
        if last_rejected:
            fac = min(fac, 1.0)
        last_rejected = False
        h_next = h * fac
        if h_resume > 0.0:
            h_next = max(h_next, h_resume)
            h_resume = -1.0
        h = min(h_next, h_max)
    stats[STAT.T_STOP] = t
    return 0


@nb.njit(cache=True)
def integrate_rk4(
    y0,
    t0,
    p,
    minv,
    hk,
    hc,
    steps_per_sample,
    t_out0,
    dt_out,
    out_y,
    out_dy,
    out_aux,
    t_count0,
    onset_times,
    peaks,
    stats,
    deadline,
):
    """Classical fixed-step RK4 with step ``dt_out / steps_per_sample``.

    ``t_out0 - t0`` must be a whole number of samples. Used as a cross-check of the
    adaptive solver (the thesis integrated with 1e-6 s steps, §3.3.3).
    """
    ns = y0.shape[0]
    n_out = out_y.shape[1]
    h = dt_out / steps_per_sample
    n_lead = int(round((t_out0 - t0) / dt_out)) * steps_per_sample
    n_total = n_lead + (n_out - 1) * steps_per_sample
    nhand = max(minv.shape[0], 1)
    work = np.empty(nhand)
    aux = np.empty(AUX_SIZE)
    k1 = np.empty(ns)
    k2 = np.empty(ns)
    k3 = np.empty(ns)
    k4 = np.empty(ns)
    ytmp = np.empty(ns)
    dy = np.empty(ns)
    sw_old = np.empty(N_SWITCHES)
    sw_new = np.empty(N_SWITCHES)
    y = y0.copy()
    switches(y, p, sw_old)
    if n_lead == 0:
        _sample(t0, y, p, minv, hk, hc, 0, out_y, out_dy, out_aux, dy, aux, work)
    for step in range(n_total):
        t = t0 + step * h
        if deadline > 0.0 and (step & 65535) == 0 and _past(deadline):
            stats[STAT.T_STOP] = t
            return 5
        rhs(t, y, p, minv, hk, hc, k1, aux, work)
        if t >= t_count0:
            _track_peaks(k1, aux, peaks)
        for i in range(ns):
            ytmp[i] = y[i] + 0.5 * h * k1[i]
        rhs(t + 0.5 * h, ytmp, p, minv, hk, hc, k2, aux, work)
        for i in range(ns):
            ytmp[i] = y[i] + 0.5 * h * k2[i]
        rhs(t + 0.5 * h, ytmp, p, minv, hk, hc, k3, aux, work)
        for i in range(ns):
            ytmp[i] = y[i] + h * k3[i]
        rhs(t + h, ytmp, p, minv, hk, hc, k4, aux, work)
        for i in range(ns):
            y[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
        stats[STAT.RHS_CALLS] += 4
        stats[STAT.ACCEPTED] += 1
        t_new = t0 + (step + 1) * h
        for i in range(ns):
            if not (y[i] - y[i] == 0.0):
                stats[STAT.T_STOP] = t_new
                return 2
        switches(y, p, sw_new)
        if t_new > t_count0:
            _count_onsets(sw_old, sw_new, t_new, onset_times, stats)
        for k in range(N_SWITCHES):
            sw_old[k] = sw_new[k]
        done = step + 1 - n_lead
        if done >= 0 and done % steps_per_sample == 0:
            _sample(
                t_new,
                y,
                p,
                minv,
                hk,
                hc,
                done // steps_per_sample,
                out_y,
                out_dy,
                out_aux,
                dy,
                aux,
                work,
            )
            if aux[A.NONPHYSICAL] > 0.0:
                stats[STAT.T_STOP] = t_new
                return 1
    stats[STAT.T_STOP] = t0 + n_total * h
    return 0


def n_states(n_hand: int) -> int:
    """Length of the state vector for a hand-arm model with ``n_hand`` coordinates."""
    return N_TOOL_STATES + 2 * n_hand


# ------------------------------------------------------------------ packing
def pack_parameters(
    tool: ToolParameters,
    workpiece: WorkpieceParameters,
    hand: HandArmModel,
    *,
    handle_reference_m: float,
    crank_phase_rad: float = 0.0,
    piston_running: bool = True,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Flatten the model into kernel arrays.

    Returns ``(params, hand_minv, hand_k, hand_c)``: the parameter vector indexed by
    :class:`P`; the inverse hand mass matrix (n×n); and the hand stiffness and damping
    matrices ((n+1)×(n+1), index 0 the handle), all C-contiguous float64.
    """
    p = np.zeros(P.SIZE)
    p[P.OMEGA] = tool.crank_speed_rad_s
    p[P.CRANK_PHASE] = crank_phase_rad
    p[P.R] = tool.crank_radius_m
    p[P.L_ROD] = tool.rod_length_m
    p[P.A_UC] = tool.upper_chamber_area_m2
    p[P.A_UH] = orifice_area_m2(tool)
    p[P.D_UH] = tool.orifice_diameter_m
    p[P.L_UH] = tool.orifice_position_m
    p[P.L_SP_MIN] = tool.min_piston_striker_gap_m
    p[P.L_SU] = tool.striker_upper_length_m
    p[P.L_BS_MIN] = tool.min_bolt_striker_gap_m
    p[P.L_BC_MIN] = tool.min_bolt_body_gap_m
    p[P.L_TB_MIN] = tool.min_bit_bolt_gap_m
    p[P.L_CBC_MAX] = tool.max_bushing_position_m
    p[P.L_UCD] = tool.upper_disk_length_m
    p[P.L_CB] = tool.bushing_length_m
    p[P.F_S_MIN] = tool.spring_preload_n
    p[P.K_S] = tool.spring_rate_n_per_m
    p[P.M_C] = tool.mass_body_kg + hand.contact_mass_kg
    p[P.M_S] = tool.mass_striker_kg
    p[P.M_B] = tool.mass_bolt_kg
    p[P.M_T] = tool.mass_bit_kg
    p[P.C_FS] = tool.striker_friction_ns_per_m
    p[P.C_FT] = tool.bit_friction_ns_per_m
    p[P.K_SB] = tool.striker_bolt_stiffness_n_per_m
    p[P.C_SB] = tool.striker_bolt_damping_ns_per_m
    p[P.K_BT] = tool.bolt_bit_stiffness_n_per_m
    p[P.C_BT] = tool.bolt_bit_damping_ns_per_m
    p[P.K_CB] = tool.bolt_body_stiffness_n_per_m
    p[P.C_CB] = tool.bolt_body_damping_ns_per_m
    p[P.P_A] = tool.atmospheric_pressure_pa
    p[P.RHO_A] = tool.atmospheric_density_kg_m3
    p[P.GAMMA] = tool.heat_capacity_ratio
    p[P.G] = tool.gravity_m_s2
    p[P.CHOKED] = float(tool.choked_flow)
    p[P.CLIP] = float(tool.clip_contact_forces)
    p[P.LEAK_AREA] = tool.leak_area_m2
    p[P.K_E] = workpiece.elastic_stiffness_n_per_m
    p[P.K_P] = workpiece.plastic_stiffness_n_per_m
    p[P.C_P] = workpiece.plastic_damping_ns_per_m
    p[P.TIP_SEPARATION] = float(workpiece.tip_separation)
    p[P.F_PUSH] = hand.push_n
    p[P.BODY_MASS_ONLY] = tool.mass_body_kg
    p[P.HANDLE_REF] = handle_reference_m
    p[P.PISTON_RUNNING] = float(piston_running)
    n = len(hand.coordinate_names)
    p[P.N_HAND] = n
    if n:
        minv = np.ascontiguousarray(np.linalg.inv(hand.mass_matrix), dtype=np.float64)
    else:
        minv = np.zeros((0, 0))
    k = np.ascontiguousarray(hand.stiffness_matrix, dtype=np.float64).reshape(n + 1, n + 1)
    c = np.ascontiguousarray(hand.damping_matrix, dtype=np.float64).reshape(n + 1, n + 1)
    return p, minv, k, c
