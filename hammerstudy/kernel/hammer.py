"""The compiled kernel: right-hand side, integrators and the flat-array layout.

Everything jitted lives in this one module, with every compile-time constant it uses
(the index enums), because numba's on-disk cache (``cache=True``) is invalidated only
when the source file of a function changes: a jitted integrator in another file would
keep an inlined, stale right-hand side.

Inputs and outputs are flat float64 arrays grouped in three named tuples, so that one
compilation serves every design point (nothing is closed over):

* :class:`Model` — the parameter vector ``p`` (indexed by :class:`P`, filled by
  :func:`hammerstudy.kernel.pack.pack_model`) and the hand-arm coupling, the hand's
  equations of motion with its inverse mass matrix folded in ((2n+2)×(n+1));
* :class:`StepControl` — the settings of the adaptive integrator;
* :class:`Record` — what an integration writes: samples of the state, its derivative
  and the auxiliary outputs (:class:`A`) on a fixed grid, channel-major
  ``(channels, samples)`` so that reductions read contiguous channels; contact-onset
  times and striker velocities; the extremes over the measured span (:class:`Peak`);
  and the counters (:class:`Counter`).

The state ``y`` (:class:`S`) holds absolute positions, positive downward: ``z_C, z_S,
z_B, z_T`` (body, striker, bolt, bit) [m], their velocities [m/s], ``P_UC`` [Pa],
``rho_UC`` [kg/m^3], ``z_E`` (plastic-zone deformation of the workpiece) [m], then the
n hand-arm coordinates [m or rad] and their n velocities.

Integrators return a :class:`Status`: adaptive Dormand-Prince 5(4) with dense output
and switch location (:func:`integrate_dopri5`), and fixed-step classical RK4 as a
cross-check (:func:`integrate_rk4`). References: Dormand & Prince (1980), *J. Comput.
Appl. Math.* 6, 19-26; dense output and step control after Hairer, Nørsett & Wanner,
*Solving Ordinary Differential Equations I*, 2nd ed. (1993), §II.4-II.6 (DOPRI5),
§IV.2 (PI control). The equations are derived in ``docs/model.md``.

Speed (``benchmarks/README.md``, ``bench_solver.py``): the functions that allocate
nothing (:func:`rhs`, :func:`switches`, the sampling and switch-location helpers and
the stepping loop ``_dopri5``) are compiled with ``_nrt=False``, numba's long-standing
flag for code without its reference counting, which otherwise costs seven atomic
increments and decrements per call of :func:`rhs`; a function there that allocated
would fail to compile. The per-run constants the right-hand side would recompute on
every call are packed once by :func:`~hammerstudy.kernel.pack.pack_model`.
"""

from __future__ import annotations

import math
import time
from enum import IntEnum
from typing import NamedTuple

import numba as nb
import numpy as np

__all__ = [
    "P",
    "S",
    "A",
    "Switch",
    "Status",
    "Counter",
    "Peak",
    "Model",
    "StepControl",
    "Record",
    "STATUS_MESSAGES",
    "N_TOOL_STATES",
    "choked_mass_flux",
    "crank_sincos",
    "nozzle_mass_flux",
    "orifice_open_fraction",
    "rhs",
    "subsonic_mass_flux",
    "switches",
    "integrate_dopri5",
    "integrate_rk4",
    "leak_drift_rates",
]


class P(IntEnum):
    """Indices into the kernel's flat parameter vector ``p``.

    An ``IntEnum`` so that the compiled kernel reads its members as compile-time
    constants. The entries filled straight from a declared parameter are named by that
    field's declaration (``kernel="K_SB"`` in
    :class:`~hammerstudy.models.hammer.ToolParameters`, with its unit); the
    :data:`~hammerstudy.kernel.pack.DERIVED_ENTRIES` are computed by
    :func:`~hammerstudy.kernel.pack.pack_model`. The enum stays in this module because
    numba's cache is keyed to this file: a layout defined elsewhere could change under
    a stale compiled kernel.
    """

    OMEGA = 0  # crank speed [rad/s]
    CRANK_PHASE = 1  # crank angle at t = 0 [rad]
    R = 2  # r, crank radius [m]
    L_ROD = 3  # l_rod, connecting-rod length [m]
    A_UC = 4  # upper-chamber area [m^2]
    A_UH = 5  # total orifice area [m^2]
    D_UH = 6  # orifice diameter [m]
    L_UH = 7  # orifice centre position [m]
    L_SP_MIN = 8  # (L_SP)min [m]
    L_SU = 9  # striker reference to upper edge [m]
    L_BS_MIN = 10  # (L_BS)min [m]
    L_BC_MIN = 11  # (L_BC)min [m]
    L_TB_MIN = 12  # (L_TB)min [m]
    L_CBC_MAX = 13  # (L_CBC)max, bushing seat [m]
    L_UCD = 14  # upper control disk length [m]
    L_CB = 15  # control bushing length [m]
    F_S_MIN = 16  # (F_S)min, spring preload [N]
    K_S = 17  # spring rate [N/m]
    M_C = 18  # body mass plus the hand's contact (tissue) mass [kg]
    M_S = 19  # striker mass [kg]
    M_B = 20  # bolt mass [kg]
    M_T = 21  # bit mass [kg]
    C_FS = 22  # striker friction [N s/m]
    C_FT = 23  # bit friction [N s/m]
    K_SB = 24  # striker-bolt stiffness [N/m]
    C_SB = 25  # striker-bolt damping [N s/m]
    K_BT = 26  # bolt-bit stiffness [N/m]
    C_BT = 27  # bolt-bit damping [N s/m]
    K_CB = 28  # bolt-body stiffness [N/m]
    C_CB = 29  # bolt-body damping [N s/m]
    P_A = 30  # atmospheric pressure [Pa]
    RHO_A = 31  # atmospheric density [kg/m^3]
    GAMMA = 32  # heat-capacity ratio [-]
    G = 33  # gravity [m/s^2]
    CHOKED = 34  # 1.0: choked-flow option on
    CLIP = 35  # 1.0: contact forces clipped at zero
    LEAK_AREA = 36  # seal leak area [m^2]
    K_E = 37  # workpiece elastic stiffness [N/m]
    K_P = 38  # workpiece plastic stiffness [N/m]
    C_P = 39  # workpiece plastic damping [N s/m]
    TIP_SEPARATION = 40  # 1.0: the tip may leave the workpiece
    F_PUSH = 41  # net static push [N]
    BODY_MASS_ONLY = 42  # M_C without the contact mass: weight term [kg]
    HANDLE_REF = 43  # absolute body position where the hand's deviation is zero [m]
    PISTON_RUNNING = 44  # 0.0 stops the piston (checks)
    N_HAND = 45  # number of internal hand-arm coordinates
    SPIN_UP_S = 46  # crank speed ramps linearly from rest over this time [s] (0: none)
    # constants of the nozzle law, Eqs. 3.16-3.17, computed once per run from GAMMA
    KAPPA = 47  # (gamma - 1)/gamma [-]
    INV_GAMMA = 48  # 1/gamma [-]
    FLOW_SPEED_FACTOR = 49  # 2/kappa = 2 gamma/(gamma - 1) [-]
    CRITICAL_RATIO = 50  # (2/(gamma + 1))^(1/kappa), the pressure ratio of a sonic throat [-]
    CRITICAL_RATIO_POW_KAPPA = 51  # CRITICAL_RATIO^kappa [-]
    CRITICAL_RATIO_POW_INV_GAMMA = 52  # CRITICAL_RATIO^(1/gamma) [-]
    # reciprocals of the masses and of the plastic damping (a product is cheaper than a
    # quotient, and the right-hand side divides by each on every call)
    INV_M_C = 53  # 1/M_C [1/kg]
    INV_M_S = 54  # 1/M_S [1/kg]
    INV_M_B = 55  # 1/M_B [1/kg]
    INV_M_T = 56  # 1/M_T [1/kg]
    INV_C_P = 57  # 1/C_P [m/(N s)]
    SIZE = 58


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


class Switch(IntEnum):
    """Switching functions: where the right-hand side jumps.

    The contact gaps (positive in contact), where the damper force C*v appears or
    vanishes; the bushing seat (positive when seated), where the spring preload
    vanishes (Eq. 3.21); with ``clip_contact_forces`` on, the three contact forces,
    whose reaching zero ends a contact (constant otherwise). The integrator keeps each
    on one side (its *mode*) between located crossings. Kinks (orifice rims,
    ``P_UC = P_a``, the tip leaving the workpiece) are left to the error control:
    locating them cost a third more right-hand-side calls and moved no metric by more
    than 0.05 %.
    """

    STRIKER_BOLT_GAP = 0
    BOLT_BIT_GAP = 1
    BOLT_BODY_GAP = 2
    BUSHING_SEAT = 3
    STRIKER_BOLT_FORCE = 4
    BOLT_BIT_FORCE = 5
    BOLT_BODY_FORCE = 6
    COUNT = 7


N_SWITCHES = int(Switch.COUNT)

#: The third mode of the bushing seat: the bolt held at the seat (a sliding mode).
SEAT_HELD = 2.0
#: Two crossings of the bushing seat closer than this [s] mean the bolt slides along it:
#: neither side's motion leaves the seat, so the bolt is held there (Filippov).
SLIDE_DETECT_S = 1e-8


class Status(IntEnum):
    """What an integrator returns."""

    OK = 0
    NONPHYSICAL = 1
    NOT_FINITE = 2
    STEP_LIMIT = 3
    STEP_UNDERFLOW = 4
    WALL_TIME = 5
    CHATTERING = 6


#: One line per :class:`Status`, for error messages.
STATUS_MESSAGES = {
    Status.OK: "ok",
    Status.NONPHYSICAL: "non-physical state (chamber length <= 0 or pressure/density <= 0)",
    Status.NOT_FINITE: "state became NaN or infinite",
    Status.STEP_LIMIT: "step limit reached (sim.max_steps)",
    Status.STEP_UNDERFLOW: "step size underflow: the error control could not resolve the "
                           "motion",
    Status.WALL_TIME: "wall-time limit reached (sim.max_wall_s)",
    Status.CHATTERING: "a switch changed side repeatedly at one instant (chattering contact)",
}


class Counter(IntEnum):
    """Indices of the integrator's counters (``Record.counters``)."""

    ACCEPTED = 0
    REJECTED = 1
    RHS_CALLS = 2
    STRIKER_BOLT_ONSETS = 3
    BOLT_BIT_ONSETS = 4
    BOLT_BODY_ONSETS = 5
    STOP_TIME_S = 6  # where the integration ended [s]
    EVENT_RETRIES = 7  # steps redone to end at a located switch
    SWITCH_CROSSINGS = 8  # mode changes at located switches
    STEPS_AT_MAX_STEP = 9  # accepted steps as long as StepControl.max_step_s allows
    SIZE = 10


class Peak(IntEnum):
    """Indices of the extremes tracked over the measured span (``Record.peaks``)."""

    BIT_ACC_MAX = 0
    BIT_ACC_MIN = 1
    BODY_ACC_MAX = 2
    BODY_ACC_MIN = 3
    CUTTING_MAX = 4
    SIZE = 5


class Model(NamedTuple):
    """The system as flat arrays: parameters (:class:`P`) and the hand-arm coupling.

    ``hand_coupling`` (2n+2 rows, n+1 columns) maps ``[z_C - z_ref, q, dz_C/dt, dq/dt]``
    (the handle's deviation from the static equilibrium, the n internal coordinates and
    their velocities) to ``[F_dh, d^2q/dt^2]``: column 0 is minus the handle's row of
    the stiffness and damping matrices, columns 1..n are ``-M^-1 K[1:, :]`` and
    ``-M^-1 C[1:, :]`` (built by :func:`hammerstudy.kernel.pack.pack_model`).
    """

    parameters: np.ndarray  # (P.SIZE,)
    hand_coupling: np.ndarray  # (2n+2, n+1); column 0 [N/m, N s/m], the others [1/s^2, 1/s]


class StepControl(NamedTuple):
    """Settings of :func:`integrate_dopri5`.

    The error of a step is ``rms(e_i / (rtol (error_scale_i + error_relative_weight_i
    max|y_i|)))``; ``deadline`` is a ``time.perf_counter()`` value (0: none).
    """

    rtol: float
    error_scale: np.ndarray
    error_relative_weight: np.ndarray
    initial_step_s: float
    max_step_s: float
    max_steps: int
    deadline: float


class Record(NamedTuple):
    """What an integration writes.

    Samples at ``first_sample_s + j * sample_step_s`` for every column ``j`` of
    ``states`` / ``derivatives`` (:class:`S` rows) and ``aux`` (:class:`A` rows); the
    integration ends at the last sample. Onsets of the contact pairs and the extremes
    are counted after ``count_from_s``, the extremes ``peaks`` (rows x :class:`Peak`)
    in as many equal slices of the counted span as it has rows (one per revolution);
    the times of the striker-bolt onsets and the striker's absolute velocity there
    [m/s] go to ``onset_times`` / ``onset_velocities`` (as many as they hold).
    """

    first_sample_s: float
    sample_step_s: float
    states: np.ndarray
    derivatives: np.ndarray
    aux: np.ndarray
    count_from_s: float
    onset_times: np.ndarray
    onset_velocities: np.ndarray
    peaks: np.ndarray
    counters: np.ndarray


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


@nb.njit(cache=True, inline="always")
def nozzle_mass_flux(p_up, rho_up, ratio_pow_kappa, ratio_pow_inv_gamma, speed_factor):
    """Mass flux [kg/(s m^2)] of reversible adiabatic nozzle flow from the stagnation
    state ``p_up`` [Pa], ``rho_up`` [kg/m^3] to a pressure ratio r = p_down/p_up, given
    as its powers ``r^kappa`` and ``r^(1/gamma)`` (kappa = (gamma-1)/gamma) and
    ``speed_factor`` = 2/kappa (:attr:`P.FLOW_SPEED_FACTOR`).

    Wang (2014) Eqs. 3.16-3.17, the subsonic law ``rho_up r^(1/gamma) sqrt(2 gamma/(gamma-1)
    p_up/rho_up (1 - r^((gamma-1)/gamma)))``. The powers are arguments so that the
    orifice and the leak share them, and a choked throat (r held at
    :attr:`P.CRITICAL_RATIO`) takes the constant powers packed once per run.
    """
    speed = math.sqrt(speed_factor * p_up / rho_up * max(1.0 - ratio_pow_kappa, 0.0))
    return rho_up * ratio_pow_inv_gamma * speed


@nb.njit(cache=True, inline="always")
def subsonic_mass_flux(p_up, rho_up, ratio, p):
    """:func:`nozzle_mass_flux` at the pressure ratio ``ratio`` [-], the throat
    subsonic whatever the ratio (the thesis's orifice law); ``p`` the packed parameters.
    ``r^kappa = r / r^(1/gamma)``: one power, not two."""
    ratio_pow_inv_gamma = ratio ** p[P.INV_GAMMA]
    return nozzle_mass_flux(p_up, rho_up, ratio / ratio_pow_inv_gamma, ratio_pow_inv_gamma,
                            p[P.FLOW_SPEED_FACTOR])


@nb.njit(cache=True, inline="always")
def choked_mass_flux(p_up, rho_up, ratio, p):
    """:func:`nozzle_mass_flux` with the throat sonic below :attr:`P.CRITICAL_RATIO`
    (the ratio held there, its powers the packed constants), subsonic above it."""
    if ratio < p[P.CRITICAL_RATIO]:
        return nozzle_mass_flux(p_up, rho_up, p[P.CRITICAL_RATIO_POW_KAPPA],
                                p[P.CRITICAL_RATIO_POW_INV_GAMMA], p[P.FLOW_SPEED_FACTOR])
    return subsonic_mass_flux(p_up, rho_up, ratio, p)


#: fdlibm's minimax coefficients of sin and cos on [-pi/4, pi/4] (k_sin.c, k_cos.c;
#: Sun Microsystems 1993, freely distributable) and its Cody-Waite split of pi/2.
_SIN = (-1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04,
        2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10)
_COS = (4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05,
        -2.75573143513906633035e-07, 2.08757232129817482790e-09, -1.13596475577881948265e-11)
_PIO2_HI = 1.57079632673412561417e+00  # pi/2 to 33 bits: n * _PIO2_HI is exact for n < 2^20
_PIO2_LO = 6.07710050650619224932e-11  # pi/2 - _PIO2_HI
_TWO_OVER_PI = 6.36619772367581382433e-01
#: Beyond this angle [rad] the two-part reduction is not exact: the C library's.
CRANK_SINCOS_LIMIT_RAD = 1.0e6


@nb.njit(cache=True, inline="always")
def crank_sincos(theta):
    """``(sin theta, cos theta)`` of the crank angle [rad], both from one reduction.

    Two calls of the C library cost an eighth of the right-hand side; this is fdlibm's
    method (theta = n pi/2 + y, |y| <= pi/4, the two kernel polynomials, the quadrant
    from n mod 4), within 1.2e-16 of ``math.sin`` / ``math.cos`` for |theta| <
    :data:`CRANK_SINCOS_LIMIT_RAD` (``tests/test_kernel.py``), the C library's beyond.
    """
    if not (abs(theta) < CRANK_SINCOS_LIMIT_RAD):
        return math.sin(theta), math.cos(theta)
    n = math.floor(theta * _TWO_OVER_PI + 0.5)
    y = (theta - n * _PIO2_HI) - n * _PIO2_LO
    z = y * y
    sin_y = y + z * y * (_SIN[0] + z * (_SIN[1] + z * (_SIN[2] + z * (_SIN[3] + z * (
        _SIN[4] + z * _SIN[5])))))
    cos_y = 1.0 - (0.5 * z - z * (z * (_COS[0] + z * (_COS[1] + z * (_COS[2] + z * (
        _COS[3] + z * (_COS[4] + z * _COS[5])))))))
    quadrant = int(n) & 3
    if quadrant == 0:
        return sin_y, cos_y
    if quadrant == 1:
        return cos_y, -sin_y
    if quadrant == 2:
        return -sin_y, -cos_y
    return -cos_y, sin_y


@nb.njit(cache=True, _nrt=False)
def rhs(t, y, p, hand, mode, dydt, aux, work):
    """Time derivative of the state, Wang (2014) Eqs. 3.1-3.29 with the hand of Ch. 2.

    ``mode`` (indexed by :class:`Switch`, 1.0 on the positive side) says which
    branch each jump is on: which contacts are closed, whether the bushing is seated.
    Within a mode the right-hand side is smooth; the integrator changes the mode only
    at a located switch (:func:`integrate_dopri5`). Writes ``dydt`` and the derived
    quantities ``aux`` (indexed by :class:`A`). ``hand`` is the hand-arm coupling
    (:attr:`Model.hand_coupling`); ``work`` is scratch space of at least its columns.
    """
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
    ramp = p[P.SPIN_UP_S]
    if ramp > 0.0 and t < ramp:  # a motor starting: the speed ramps up from rest
        crank_speed = omega * t / ramp
        theta = 0.5 * omega * t * t / ramp + p[P.CRANK_PHASE]
    else:
        crank_speed = omega
        theta = omega * (t - 0.5 * ramp) + p[P.CRANK_PHASE]
    s, c = crank_sincos(theta)
    root = math.sqrt(l_rod * l_rod - r * r * s * s)
    z_pc = root - r * c
    v_pc = crank_speed * r * s * (1.0 - r * c / root)

    # Control bushing on the upper control disk or seated, Eq. 3.3; spring, Eq. 3.21.
    # Held (SEAT_HELD): the disk rests on the seated bushing and the bolt stays at the
    # seat with the force the spring preload shares out, found below (Filippov).
    z_cbc_free = z_bc - p[P.L_UCD]
    seat = mode[Switch.BUSHING_SEAT]
    if seat < 0.5:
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
    # Orifices: the thesis's subsonic nozzle law (choked only with tool.choked_flow);
    # the seal leak: the same nozzle law, always choked where the flow is sonic. Both
    # carry the upstream side's stagnation state, chamber or atmosphere.
    area_orifice = c_au * p[P.A_UH]
    leak_area = p[P.LEAK_AREA]
    mdot_out = 0.0
    if (area_orifice > 0.0 or leak_area > 0.0) and nonphysical == 0.0:
        if pressure >= p_a:
            p_up = pressure
            rho_up = density
            ratio = p_a / pressure
        else:
            p_up = p_a
            rho_up = p[P.RHO_A]
            ratio = pressure / p_a
        # Below the critical ratio a choked throat is sonic: its flux is that at the
        # critical ratio, whose powers are constants. Above it choked and subsonic flow
        # are one law, so the orifice and the leak share one pair of powers.
        sonic = ratio < p[P.CRITICAL_RATIO]
        choked_orifice = p[P.CHOKED] > 0.5
        subsonic_flux = 0.0
        if not sonic or (area_orifice > 0.0 and not choked_orifice):
            subsonic_flux = subsonic_mass_flux(p_up, rho_up, ratio, p)
        choked_flux = subsonic_flux
        if sonic and (leak_area > 0.0 or (area_orifice > 0.0 and choked_orifice)):
            choked_flux = choked_mass_flux(p_up, rho_up, ratio, p)
        mdot = 0.0
        if area_orifice > 0.0:
            mdot += area_orifice * (choked_flux if choked_orifice else subsonic_flux)
        if leak_area > 0.0:  # the leak's flow chokes where it is sonic
            mdot += leak_area * choked_flux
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

    # Contact pairs, Eqs. 3.30-3.44: linear spring-damper, active while compressed (and,
    # with clip_contact_forces, while the force is compressive: the force switches)
    f_sb = 0.0
    if mode[Switch.STRIKER_BOLT_GAP] > 0.5 and mode[Switch.STRIKER_BOLT_FORCE] > 0.5:
        gap_sb = z_sc - z_bc + p[P.L_BS_MIN]
        f_sb = p[P.K_SB] * gap_sb + p[P.C_SB] * (v_sc - v_bc)
    f_bt = 0.0
    if mode[Switch.BOLT_BIT_GAP] > 0.5 and mode[Switch.BOLT_BIT_FORCE] > 0.5:
        gap_bt = z_bc - z_tc + p[P.L_TB_MIN]
        f_bt = p[P.K_BT] * gap_bt + p[P.C_BT] * (v_bc - v_tc)
    f_cb = 0.0
    if mode[Switch.BOLT_BODY_GAP] > 0.5 and mode[Switch.BOLT_BODY_FORCE] > 0.5:
        gap_cb = p[P.L_BC_MIN] - z_bc
        f_cb = p[P.K_CB] * gap_cb - p[P.C_CB] * v_bc

    # Workpiece, Eqs. 3.27-3.29: K_E in series with K_P || C_P
    z_e = y[S.Z_PLASTIC]
    elastic = y[S.Z_BIT] - (p[P.L_BC_MIN] + p[P.L_TB_MIN]) - z_e
    if p[P.TIP_SEPARATION] > 0.5 and elastic < 0.0:
        f_tg = 0.0
    else:
        f_tg = p[P.K_E] * elastic
    dz_e = (f_tg - p[P.K_P] * z_e) * p[P.INV_C_P]

    # Hand-arm (Ch. 2): [F_dh, q''] = coupling . [z_c - z_ref, q, dz_c, dq], column by
    # column (the hand's rows are accumulated side by side)
    n = hand.shape[1] - 1
    base = N_TOOL_STATES
    handle = z_c - p[P.HANDLE_REF]
    for i in range(n + 1):
        work[i] = hand[0, i] * handle + hand[n + 1, i] * v_c
    for j in range(n):
        q = y[base + j]
        dq = y[base + n + j]
        for i in range(n + 1):
            work[i] += hand[1 + j, i] * q + hand[n + 2 + j, i] * dq
    f_dh = work[0]
    for i in range(n):
        dydt[base + i] = y[base + n + i]
        dydt[base + n + i] = work[1 + i]

    # Friction, Eqs. 3.22-3.23
    f_fs = p[P.C_FS] * v_sc
    f_ft = p[P.C_FT] * v_tc
    g = p[P.G]
    pressure_force = (pressure - p_a) * a_uc

    # Equations of motion, Eqs. 3.18 and 3.24-3.26 (absolute accelerations)
    body_force = p[P.BODY_MASS_ONLY] * g + p[P.F_PUSH] + f_dh - f_cb + f_ft + f_fs - pressure_force
    bolt_force = p[P.M_B] * g + f_sb + f_cb - f_bt
    if seat > SEAT_HELD - 0.5:  # the spring force that keeps the bolt with the body
        f_spring = (body_force / p[P.M_C] - bolt_force / p[P.M_B]) / (
            1.0 / p[P.M_B] + 1.0 / p[P.M_C])
    a_body = (body_force - f_spring) * p[P.INV_M_C]
    a_striker = (p[P.M_S] * g + pressure_force - f_fs - f_sb) * p[P.INV_M_S]
    a_bolt = (bolt_force + f_spring) * p[P.INV_M_B]
    a_bit = (p[P.M_T] * g + f_bt - f_ft - f_tg) * p[P.INV_M_T]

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


@nb.njit(cache=True, _nrt=False)
def switches(y, p, sw):
    """The switching functions (:class:`Switch`) at state ``y`` (see
    :func:`integrate_dopri5` for how their crossings are located)."""
    z_c = y[S.Z_BODY]
    z_bc = y[S.Z_BOLT] - z_c
    sw[Switch.STRIKER_BOLT_GAP] = (y[S.Z_STRIKER] - z_c) - z_bc + p[P.L_BS_MIN]
    sw[Switch.BOLT_BIT_GAP] = z_bc - (y[S.Z_BIT] - z_c) + p[P.L_TB_MIN]
    sw[Switch.BOLT_BODY_GAP] = p[P.L_BC_MIN] - z_bc
    sw[Switch.BUSHING_SEAT] = z_bc - p[P.L_UCD] - p[P.L_CBC_MAX]
    if p[P.CLIP] > 0.5:
        sw[Switch.STRIKER_BOLT_FORCE] = p[P.K_SB] * sw[Switch.STRIKER_BOLT_GAP] + p[P.C_SB] * (
            y[S.V_STRIKER] - y[S.V_BOLT])
        sw[Switch.BOLT_BIT_FORCE] = p[P.K_BT] * sw[Switch.BOLT_BIT_GAP] + p[P.C_BT] * (
            y[S.V_BOLT] - y[S.V_BIT])
        sw[Switch.BOLT_BODY_FORCE] = p[P.K_CB] * sw[Switch.BOLT_BODY_GAP] - p[P.C_CB] * (
            y[S.V_BOLT] - y[S.V_BODY])
    else:
        sw[Switch.STRIKER_BOLT_FORCE] = 1.0
        sw[Switch.BOLT_BIT_FORCE] = 1.0
        sw[Switch.BOLT_BODY_FORCE] = 1.0


# ------------------------------------------------------------------ integrators
AUX_SIZE = int(A.SIZE)


@nb.njit(cache=True, inline="always")
def _peak_row(t, record):
    """The row of ``record.peaks`` that holds time ``t``: the counted span
    ``[count_from_s, end]`` split into as many equal slices as the array has rows (one
    per revolution of a measured span)."""
    rows = record.peaks.shape[0]
    row = 0
    if rows > 1:
        t0 = record.count_from_s
        t_end = record.first_sample_s + (record.states.shape[1] - 1) * record.sample_step_s
        row = int((t - t0) / (t_end - t0) * rows)
        row = min(max(row, 0), rows - 1)
    return row


@nb.njit(cache=True)
def _sample_rows(record):
    """``starts[r]``: the first sample whose time :func:`_peak_row` puts in row ``r`` or
    later (``starts[rows]`` = the sample count), found by bisection with
    :func:`_peak_row` itself, so that the sampling pass gets every sample's row
    without a division and exactly as :func:`_peak_row` gives it (it is monotone in
    time)."""
    rows = record.peaks.shape[0]
    n_out = record.states.shape[1]
    starts = np.empty(rows + 1, np.int64)
    starts[0] = 0
    starts[rows] = n_out
    for r in range(1, rows):
        lo = starts[r - 1]  # row(t_lo) < r or lo is the first candidate
        hi = n_out
        while lo < hi:
            mid = (lo + hi) // 2
            if _peak_row(record.first_sample_s + mid * record.sample_step_s, record) >= r:
                hi = mid
            else:
                lo = mid + 1
        starts[r] = lo
    return starts


@nb.njit(cache=True, inline="always")
def _track_peaks_in_row(row, dy, aux, record):
    """Update the extremes of row ``row`` of ``record.peaks`` with the derivatives ``dy``
    and auxiliary outputs ``aux`` of one instant."""
    peaks = record.peaks[row]
    a = dy[S.V_BIT]
    if a > peaks[Peak.BIT_ACC_MAX]:
        peaks[Peak.BIT_ACC_MAX] = a
    if a < peaks[Peak.BIT_ACC_MIN]:
        peaks[Peak.BIT_ACC_MIN] = a
    a = dy[S.V_BODY]
    if a > peaks[Peak.BODY_ACC_MAX]:
        peaks[Peak.BODY_ACC_MAX] = a
    if a < peaks[Peak.BODY_ACC_MIN]:
        peaks[Peak.BODY_ACC_MIN] = a
    if aux[A.F_CUTTING] > peaks[Peak.CUTTING_MAX]:
        peaks[Peak.CUTTING_MAX] = aux[A.F_CUTTING]


@nb.njit(cache=True, inline="always")
def _track_peaks(t, dy, aux, record):
    """Update the extremes of the row of ``record.peaks`` that holds time ``t``."""
    _track_peaks_in_row(_peak_row(t, record), dy, aux, record)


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


#: Smallest step the error control may take before the run fails [s].
MIN_STEP_S = 1e-14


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
def _mode_from_signs(sw, mode):
    for k in range(N_SWITCHES):
        mode[k] = 1.0 if sw[k] > 0.0 else 0.0


@nb.njit(cache=True, inline="always")
def _flip(k, t, y, mode, record):
    """Change switch ``k``'s branch at time ``t``, state ``y``; count contact onsets."""
    mode[k] = 1.0 - mode[k]
    if mode[k] > 0.5 and t > record.count_from_s:
        _count_onset(k, t, y, record)


@nb.njit(cache=True, inline="always")
def _count_onset(k, t, y, record):
    """Count a contact closing (switch ``k`` to its positive side) at ``t``; keep the
    time and the striker's velocity of a striker-bolt onset."""
    counters = record.counters
    if k == Switch.STRIKER_BOLT_GAP:
        n = int(counters[Counter.STRIKER_BOLT_ONSETS])
        if n < record.onset_times.shape[0]:
            record.onset_times[n] = t
            record.onset_velocities[n] = y[S.V_STRIKER]
        counters[Counter.STRIKER_BOLT_ONSETS] += 1.0
    elif k == Switch.BOLT_BIT_GAP:
        counters[Counter.BOLT_BIT_ONSETS] += 1.0
    elif k == Switch.BOLT_BODY_GAP:
        counters[Counter.BOLT_BODY_ONSETS] += 1.0


@nb.njit(cache=True, _nrt=False)
def _sample(t, y, model, mode, j, record, dy, aux, work):
    rhs(t, y, model.parameters, model.hand_coupling, mode, dy, aux, work)
    for i in range(y.shape[0]):
        record.states[i, j] = y[i]
        record.derivatives[i, j] = dy[i]
    for i in range(aux.shape[0]):
        record.aux[i, j] = aux[i]


#: Switch times are located to this [s] on the dense output (about 4 ulp of t = 1 s).
EVENT_TIME_TOLERANCE_S = 1e-15
#: After a switch changes mode, its next crossing is looked for from this much later
#: [s]: the motion has left the switch by rounding's reach (1e-12 s at 0.01 m/s is
#: 1e-14 m), and a return within it counts as immediate.
LEAVE_SWITCH_S = 1e-12
#: Zero-length mode changes allowed at one instant before the run fails as chattering.
MAX_FLIPS_AT_ONE_INSTANT = 8


@nb.njit(cache=True, inline="always")
def _held_margin(f_spring, p):
    """How far the held bolt's seat force is inside (0, (F_S)min) [N]; the bushing
    seat's switching function while held."""
    return min(f_spring, p[P.F_S_MIN] - f_spring)


@nb.njit(cache=True, _nrt=False)
def _switch_at(k, t, y, model, mode, sw, dy, aux, work):
    """Switch ``k``'s function at ``(t, y)`` in ``mode`` (the held seat's comes from
    the right-hand side's seat force)."""
    p = model.parameters
    if k == Switch.BUSHING_SEAT and mode[k] > SEAT_HELD - 0.5:
        rhs(t, y, p, model.hand_coupling, mode, dy, aux, work)
        return _held_margin(aux[A.F_SPRING], p)
    switches(y, p, sw)
    return sw[k]


@nb.njit(cache=True, _nrt=False)
def _locate(k, t, h, lo, y, r2, r3, r4, r5, f_lo, f_hi, model, mode, yint, sw, dy, aux,
            work):
    """The last dense-output fraction of the step on the old side of switch ``k`` in
    ``(lo, 1]`` (``f_lo`` its value at ``lo``; Illinois regula falsi to
    :data:`EVENT_TIME_TOLERANCE_S`)."""
    hi = 1.0
    side = 0
    for _ in range(80):
        if (hi - lo) * h <= EVENT_TIME_TOLERANCE_S:
            break
        th = (lo * f_hi - hi * f_lo) / (f_hi - f_lo)
        if not (lo < th < hi):
            th = 0.5 * (lo + hi)
        _dense(y, r2, r3, r4, r5, th, yint)
        f_mid = _switch_at(k, t + th * h, yint, model, mode, sw, dy, aux, work)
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
    return lo


@nb.njit(cache=True, inline="always")
def _switches_in_mode(y, p, mode, aux, sw, changed):
    """The switching functions at ``y`` just after switch ``changed`` changed mode:
    that one sits at ~0 and is put on its new mode's side; a held seat's is its force
    margin (``aux`` holds the right-hand side's values at ``y``)."""
    switches(y, p, sw)
    if changed != Switch.BUSHING_SEAT or mode[changed] < SEAT_HELD - 0.5:
        sw[changed] = 1e-300 if mode[changed] > 0.5 else -1e-300
    if mode[Switch.BUSHING_SEAT] > SEAT_HELD - 0.5:
        sw[Switch.BUSHING_SEAT] = _held_margin(aux[A.F_SPRING], p)


@nb.njit(cache=True, _nrt=False)
def _change_mode(k, t, y, model, mode, record, last_seat_s, dy, aux, work):
    """The switch ``k`` is crossed at ``(t, y)``: change its mode (the bushing seat:
    lifted, seated or held) and count contact onsets; returns the time of the last
    seat change. May move the bolt onto the seat when it starts being held."""
    p = model.parameters
    if k != Switch.BUSHING_SEAT:
        _flip(k, t, y, mode, record)
        return last_seat_s
    if mode[k] > SEAT_HELD - 0.5:  # leaving the held mode: to the side the force says
        rhs(t, y, p, model.hand_coupling, mode, dy, aux, work)
        mode[k] = 1.0 if aux[A.F_SPRING] <= 0.5 * p[P.F_S_MIN] else 0.0
        return t
    if t - last_seat_s < SLIDE_DETECT_S:  # back at once: does the seat hold the bolt?
        previous = mode[k]
        mode[k] = SEAT_HELD
        rhs(t, y, p, model.hand_coupling, mode, dy, aux, work)
        if 0.0 < aux[A.F_SPRING] < p[P.F_S_MIN]:
            y[S.Z_BOLT] = y[S.Z_BODY] + p[P.L_UCD] + p[P.L_CBC_MAX]
            y[S.V_BOLT] = y[S.V_BODY]
            return t
        mode[k] = previous
    mode[k] = 1.0 - mode[k]
    return t


@nb.njit(cache=True)
def integrate_dopri5(y0, t0, model, control, record):
    """Integrate from ``t0`` to the last sample time of ``record`` (a :class:`Record`)
    with the adaptive Dormand-Prince 5(4) pair; returns a :class:`Status`.

    ``model`` is a :class:`Model`, ``control`` a :class:`StepControl`. The right-hand
    side is evaluated in a fixed *mode* (which contacts are closed, whether the bushing
    is seated; :func:`rhs`), so every step integrates a smooth system. When a step ends
    with a switching function on the other side of its mode, the first crossing is
    located on the dense output to :data:`EVENT_TIME_TOLERANCE_S`, the step is redone
    to end there, and the mode changes at that instant; the state is continuous across
    a switch (only its derivative jumps), so nothing else changes. No step is taken
    without error control: a step the control shrinks below ``MIN_STEP_S`` ends the run
    with ``Status.STEP_UNDERFLOW``.
    """
    ns = y0.shape[0]
    return _dopri5(y0.copy(), t0, model, control, record, np.empty((_DOPRI5_VECTORS, ns)),
                   np.empty((_DOPRI5_SWITCH_VECTORS, N_SWITCHES)), np.empty(AUX_SIZE),
                   np.empty(model.hand_coupling.shape[1]), _sample_rows(record))


#: Scratch vectors of :func:`_dopri5`: the seven stages, the trial and new states, the
#: interpolated state, the dense-output coefficients r2..r5 and one derivative.
_DOPRI5_VECTORS = 15
#: Scratch switching-function vectors: at the step start and end, at a trial point,
#: and the mode.
_DOPRI5_SWITCH_VECTORS = 4


@nb.njit(cache=True, _nrt=False)
def _dopri5(y, t0, model, control, record, vectors, switch_vectors, aux, work, sample_rows):
    """The steps of :func:`integrate_dopri5` from state ``y`` (overwritten), in the
    scratch arrays it allocates; ``sample_rows`` from :func:`_sample_rows`. Compiled
    without numba's reference counting of arrays (nothing here allocates): the counting
    cost a tenth of a right-hand-side call and more of the sampling pass."""
    p = model.parameters
    hand = model.hand_coupling
    rtol = control.rtol
    scale = control.error_scale
    rel_weight = control.error_relative_weight
    counters = record.counters
    ns = y.shape[0]
    n_out = record.states.shape[1]
    t_out0 = record.first_sample_s
    dt_out = record.sample_step_s
    t_count0 = record.count_from_s
    t_end = t_out0 + (n_out - 1) * dt_out
    k1 = vectors[0]
    k2 = vectors[1]
    k3 = vectors[2]
    k4 = vectors[3]
    k5 = vectors[4]
    k6 = vectors[5]
    k7 = vectors[6]
    ytmp = vectors[7]
    ynew = vectors[8]
    yint = vectors[9]
    r2 = vectors[10]
    r3 = vectors[11]
    r4 = vectors[12]
    r5 = vectors[13]
    dy = vectors[14]
    sw_old = switch_vectors[0]
    sw_new = switch_vectors[1]
    sw_mid = switch_vectors[2]
    mode = switch_vectors[3]
    sample_row = 0  # the peaks row of sample j (sample_rows[sample_row] <= j)

    t = t0
    switches(y, p, sw_old)
    _mode_from_signs(sw_old, mode)
    rhs(t, y, p, hand, mode, k1, aux, work)
    counters[Counter.RHS_CALLS] += 1
    last_seat_s = -1.0  # when the bushing seat last changed mode
    changed = -1  # the switch that last changed mode, and when
    t_changed = -1.0
    j = 0
    while j < n_out and t_out0 + j * dt_out <= t + 1e-15:
        if abs(t_out0 + j * dt_out - t) <= 1e-15:
            _sample(t, y, model, mode, j, record, dy, aux, work)
        j += 1

    h = min(control.initial_step_s, control.max_step_s)
    h_resume = -1.0  # step proposal saved while a step is cut short at a switch
    pending = -1  # the switch at which the current (shortened) step ends
    flips_here = 0  # zero-length mode changes at the current instant
    last_rejected = False
    err_old = 1e-4
    steps = 0
    # a step that would end this close to t_end is stretched to end on it, so that no
    # sliver of a step is left over
    end_slack = 1e-12 * (1.0 + abs(t_end))
    while t < t_end:
        if steps >= control.max_steps:
            counters[Counter.STOP_TIME_S] = t
            return Status.STEP_LIMIT
        steps += 1
        if control.deadline > 0.0 and (steps & 1023) == 0 and _past(control.deadline):
            counters[Counter.STOP_TIME_S] = t
            return Status.WALL_TIME
        final = False
        if t + h >= t_end - end_slack:
            h = t_end - t
            final = True
        if h < MIN_STEP_S:
            counters[Counter.STOP_TIME_S] = t
            return Status.STEP_UNDERFLOW
        for i in range(ns):
            ytmp[i] = y[i] + h * A21 * k1[i]
        rhs(t + C2 * h, ytmp, p, hand, mode, k2, aux, work)
        for i in range(ns):
            ytmp[i] = y[i] + h * (A31 * k1[i] + A32 * k2[i])
        rhs(t + C3 * h, ytmp, p, hand, mode, k3, aux, work)
        for i in range(ns):
            ytmp[i] = y[i] + h * (A41 * k1[i] + A42 * k2[i] + A43 * k3[i])
        rhs(t + C4 * h, ytmp, p, hand, mode, k4, aux, work)
        for i in range(ns):
            ytmp[i] = y[i] + h * (A51 * k1[i] + A52 * k2[i] + A53 * k3[i] + A54 * k4[i])
        rhs(t + C5 * h, ytmp, p, hand, mode, k5, aux, work)
        for i in range(ns):
            ytmp[i] = y[i] + h * (
                A61 * k1[i] + A62 * k2[i] + A63 * k3[i] + A64 * k4[i] + A65 * k5[i]
            )
        rhs(t + h, ytmp, p, hand, mode, k6, aux, work)
        for i in range(ns):
            ynew[i] = y[i] + h * (
                A71 * k1[i] + A73 * k3[i] + A74 * k4[i] + A75 * k5[i] + A76 * k6[i]
            )
        rhs(t + h, ynew, p, hand, mode, k7, aux, work)
        counters[Counter.RHS_CALLS] += 6
        err = 0.0
        for i in range(ns):
            e = h * (E1 * k1[i] + E3 * k3[i] + E4 * k4[i] + E5 * k5[i] + E6 * k6[i] + E7 * k7[i])
            sc = rtol * (scale[i] + rel_weight[i] * max(abs(y[i]), abs(ynew[i])))
            err += (e / sc) ** 2
        err = math.sqrt(err / ns)
        if not (err == err):  # NaN in the trial step: treat as a failed step
            err = 1e10
        if err > 1.0:
            h *= max(0.2, 0.9 * err**-0.2)
            last_rejected = True
            pending = -1  # the shortened step no longer ends at the switch
            counters[Counter.REJECTED] += 1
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
        if mode[Switch.BUSHING_SEAT] > SEAT_HELD - 0.5:  # aux holds the values at ynew
            sw_new[Switch.BUSHING_SEAT] = _held_margin(aux[A.F_SPRING], p)
        # the first switching function that ends the step on the other side of its mode
        first = 2.0
        first_k = -1
        for k in range(N_SWITCHES):
            if k == pending or (sw_new[k] > 0.0) == (mode[k] > 0.5):
                continue
            lo = 0.0
            f_lo = sw_old[k]
            if k == changed and t == t_changed:
                # this switch changed mode here, where its function is ~0 and may still
                # sit on the old side by rounding: look for its next crossing from a
                # moment later, once the motion has left the switch
                lo = min(LEAVE_SWITCH_S / h, 0.5)
                _dense(y, r2, r3, r4, r5, lo, yint)
                f_lo = _switch_at(k, t + lo * h, yint, model, mode, sw_mid, dy, aux, work)
            if (f_lo > 0.0) == (sw_new[k] > 0.0):
                th = 0.0  # across already: the motion returns to the old side at once
            else:
                th = _locate(k, t, h, lo, y, r2, r3, r4, r5, f_lo, sw_new[k], model, mode,
                             yint, sw_mid, dy, aux, work)
            if th < first:
                first = th
                first_k = k
        if first_k >= 0:
            if first * h <= EVENT_TIME_TOLERANCE_S:
                # the switch is at the step start: change its mode now, retry the step
                flips_here += 1
                if flips_here > MAX_FLIPS_AT_ONE_INSTANT:
                    counters[Counter.STOP_TIME_S] = t
                    return Status.CHATTERING
                last_seat_s = _change_mode(first_k, t, y, model, mode, record, last_seat_s,
                                           dy, aux, work)
                changed, t_changed = first_k, t
                counters[Counter.SWITCH_CROSSINGS] += 1
                rhs(t, y, p, hand, mode, k1, aux, work)
                counters[Counter.RHS_CALLS] += 1
                if t > t_count0:
                    _track_peaks(t, k1, aux, record)
                _switches_in_mode(y, p, mode, aux, sw_old, first_k)
                pending = -1
                continue
            if h_resume < 0.0:
                h_resume = h
            h = first * h
            pending = first_k
            counters[Counter.EVENT_RETRIES] += 1
            continue

        # accept
        for i in range(ns):
            if not (ynew[i] - ynew[i] == 0.0):
                counters[Counter.STOP_TIME_S] = t + h
                return Status.NOT_FINITE
        if aux[A.NONPHYSICAL] > 0.0:  # aux holds the values at (t + h, ynew)
            counters[Counter.STOP_TIME_S] = t + h
            return Status.NONPHYSICAL
        t_new = t_end if final else t + h
        if t_new > t_count0:
            # k7 and aux hold the values at the step end, before any switch there: steps
            # end at the switches, so this catches the extremes the grid falls beside
            _track_peaks(t_new, k7, aux, record)
        while j < n_out and t_out0 + j * dt_out <= t_new * (1.0 + 1e-15):
            tj = t_out0 + j * dt_out
            theta = (tj - t) / h
            _dense(y, r2, r3, r4, r5, theta, yint)
            _sample(tj, yint, model, mode, j, record, dy, aux, work)
            if tj >= t_count0:
                while j >= sample_rows[sample_row + 1]:
                    sample_row += 1
                _track_peaks_in_row(sample_row, dy, aux, record)
            j += 1
        counters[Counter.ACCEPTED] += 1
        if h >= control.max_step_s:
            counters[Counter.STEPS_AT_MAX_STEP] += 1
        t = t_new
        for i in range(ns):
            y[i] = ynew[i]
        for k in range(N_SWITCHES):
            sw_old[k] = sw_new[k]
        if pending >= 0:
            last_seat_s = _change_mode(pending, t, y, model, mode, record, last_seat_s, dy,
                                       aux, work)
            changed, t_changed = pending, t
            counters[Counter.SWITCH_CROSSINGS] += 1
            rhs(t, y, p, hand, mode, k1, aux, work)
            counters[Counter.RHS_CALLS] += 1
            if t > t_count0:
                _track_peaks(t, k1, aux, record)
            _switches_in_mode(y, p, mode, aux, sw_old, pending)
            pending = -1
        else:
            for i in range(ns):
                k1[i] = k7[i]
        flips_here = 0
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
        h = min(h_next, control.max_step_s)
    counters[Counter.STOP_TIME_S] = t
    return Status.OK


@nb.njit(cache=True)
def integrate_rk4(y0, t0, model, steps_per_sample, deadline, record):
    """Classical fixed-step RK4 with step ``record.sample_step_s / steps_per_sample``;
    returns a :class:`Status`.

    ``record.first_sample_s - t0`` must be a whole number of samples. A cross-check of
    the adaptive solver (the thesis integrated with 1e-6 s steps, §3.3.3): every stage
    takes its mode from the signs of the switching functions at its own state, as a
    fixed-step method without switch location does.
    """
    p = model.parameters
    hand = model.hand_coupling
    counters = record.counters
    ns = y0.shape[0]
    n_out = record.states.shape[1]
    dt_out = record.sample_step_s
    t_count0 = record.count_from_s
    h = dt_out / steps_per_sample
    n_lead = int(round((record.first_sample_s - t0) / dt_out)) * steps_per_sample
    n_total = n_lead + (n_out - 1) * steps_per_sample
    work = np.empty(hand.shape[1])
    aux = np.empty(AUX_SIZE)
    k1 = np.empty(ns)
    k2 = np.empty(ns)
    k3 = np.empty(ns)
    k4 = np.empty(ns)
    ytmp = np.empty(ns)
    dy = np.empty(ns)
    sw = np.empty(N_SWITCHES)
    mode = np.empty(N_SWITCHES)
    mode_old = np.empty(N_SWITCHES)
    y = y0.copy()
    switches(y, p, sw)
    _mode_from_signs(sw, mode)
    for k in range(N_SWITCHES):
        mode_old[k] = mode[k]
    if n_lead == 0:
        _sample(t0, y, model, mode, 0, record, dy, aux, work)
    for step in range(n_total):
        t = t0 + step * h
        if deadline > 0.0 and (step & 65535) == 0 and _past(deadline):
            counters[Counter.STOP_TIME_S] = t
            return Status.WALL_TIME
        switches(y, p, sw)
        _mode_from_signs(sw, mode)
        rhs(t, y, p, hand, mode, k1, aux, work)
        if t >= t_count0:
            _track_peaks(t, k1, aux, record)
        for i in range(ns):
            ytmp[i] = y[i] + 0.5 * h * k1[i]
        switches(ytmp, p, sw)
        _mode_from_signs(sw, mode)
        rhs(t + 0.5 * h, ytmp, p, hand, mode, k2, aux, work)
        for i in range(ns):
            ytmp[i] = y[i] + 0.5 * h * k2[i]
        switches(ytmp, p, sw)
        _mode_from_signs(sw, mode)
        rhs(t + 0.5 * h, ytmp, p, hand, mode, k3, aux, work)
        for i in range(ns):
            ytmp[i] = y[i] + h * k3[i]
        switches(ytmp, p, sw)
        _mode_from_signs(sw, mode)
        rhs(t + h, ytmp, p, hand, mode, k4, aux, work)
        for i in range(ns):
            y[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
        counters[Counter.RHS_CALLS] += 4
        counters[Counter.ACCEPTED] += 1
        t_new = t0 + (step + 1) * h
        for i in range(ns):
            if not (y[i] - y[i] == 0.0):
                counters[Counter.STOP_TIME_S] = t_new
                return Status.NOT_FINITE
        switches(y, p, sw)
        _mode_from_signs(sw, mode)
        for k in range(N_SWITCHES):
            if mode[k] != mode_old[k]:
                if mode[k] > 0.5 and t_new > t_count0:
                    _count_onset(k, t_new, y, record)
                mode_old[k] = mode[k]
        done = step + 1 - n_lead
        if done >= 0 and done % steps_per_sample == 0:
            _sample(t_new, y, model, mode, done // steps_per_sample, record, dy, aux, work)
            if aux[A.NONPHYSICAL] > 0.0:
                counters[Counter.STOP_TIME_S] = t_new
                return Status.NONPHYSICAL
    counters[Counter.STOP_TIME_S] = t0 + n_total * h
    return Status.OK


@nb.njit(cache=True)
def leak_drift_rates(pressure_pa, density_kg_m3, chamber_length_m, p, rates):
    """How fast a seal leak of unit area [1 m²] would change the trapped air of a sealed
    chamber, at each sample of a leak-free motion (docs/model.md, "The sealed state").

    The leak is the nozzle law of :func:`rhs`, choked where sonic. With the air mass
    ``m = rho_UC A_UC x`` and the adiabat's constant ``K = P_UC / rho_UC^gamma`` (both
    conserved while the chamber is sealed and leak-free), a leak ``mdot`` (out of the
    chamber, [kg/s]) gives

    * ``d ln m / dt = -mdot / m``;
    * ``d ln K / dt = 0`` for outflow (the remaining air expands isentropically), and
      ``gamma mdot / (A_UC x) (1/rho_UC - P_a/(rho_a P_UC))`` for inflow (``mdot < 0``:
      atmospheric air of stagnation enthalpy ``gamma/(gamma-1) P_a/rho_a`` mixes in),
      from Eqs. 3.14-3.15 with the leak term alone.

    Writes ``rates[0, i]`` = d ln m/dt and ``rates[1, i]`` = d ln K/dt per unit leak area
    [1/(s m²)] for the samples ``pressure_pa[i]``, ``density_kg_m3[i]``,
    ``chamber_length_m[i]``; ``p`` is the packed parameter vector (:class:`P`).
    """
    p_a = p[P.P_A]
    rho_a = p[P.RHO_A]
    gamma = p[P.GAMMA]
    a_uc = p[P.A_UC]
    for i in range(pressure_pa.size):
        pressure = pressure_pa[i]
        density = density_kg_m3[i]
        volume_per_area = chamber_length_m[i]
        mass_per_area = density * volume_per_area
        if pressure >= p_a:
            mdot = choked_mass_flux(pressure, density, p_a / pressure, p)
            rates[0, i] = -mdot / (mass_per_area * a_uc)
            rates[1, i] = 0.0
        else:
            mdot = -choked_mass_flux(p_a, rho_a, pressure / p_a, p)
            rates[0, i] = -mdot / (mass_per_area * a_uc)
            rates[1, i] = gamma * mdot / (a_uc * volume_per_area) * (
                1.0 / density - p_a / (rho_a * pressure))
