"""The electro-pneumatic chipping hammer (BOSCH 11313 EVS) of Wang (2014), Chapter 3.

Pure physics: frozen parameter dataclasses, each field declared once with its unit,
range and source (the values come from ``conf/tool`` and
``conf/workpiece``; nothing here holds a default number), and the static
equilibrium the simulation starts from. The compiled kernel
(:mod:`hammerstudy.kernel`) packs these declarations into its flat arrays.

Conventions (Wang 2014, §3.3.1): SI units, displacements positive **downward**,
origin at the crank centre, which moves with the tool body. ``z_C`` is the body's
absolute position; piston, striker, bolt and bit positions relative to the body are
``z_PC, z_SC, z_BC, z_TC``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .validation import check_declared, declared, non_negative, positive, relation_error

__all__ = [
    "ToolParameters",
    "WorkpieceParameters",
    "StaticEquilibrium",
    "orifice_area_m2",
    "static_equilibrium",
    "spring_force_n",
]


# Upper bounds of the declarations: physically generous (the tool and every variant of
# it lie far inside them). They are there so that a typo (a mass of 1e300) is refused
# with the key's name instead of being integrated into overflow.
MAX_SPEED = 1.0e5         # 1.7 kHz: 20 times the fastest percussive tool
MAX_LENGTH = 10.0
MAX_AREA = 1.0
MAX_MASS = 100.0           # a hand-held tool part
MAX_FORCE = 1.0e4
MAX_STIFFNESS = 1.0e12  # stiffer than a steel-on-steel Hertz contact (~1e9)
# above the critical damping 2 sqrt(k m) = 2e7 N s/m of the stiffest spring on the
# heaviest part: more damping than that only locks the contact
MAX_DAMPING = 1.0e8
MAX_PRESSURE = 1.0e7       # 100 bar of ambient air: the chamber model is an ideal gas
MAX_DENSITY = 1.0e3     # denser than air at MAX_PRESSURE
MAX_GRAVITY = 100.0      # 10 g


@dataclass(frozen=True)
class ToolParameters:
    """Chipping-hammer parameters, Wang (2014) Appendix and Table 3.4.

    Every field is declared once, with its unit, range, thesis symbol and source and
    the kernel entry it fills; the values are in ``conf/tool/*.yaml``.
    Lengths [m], masses [kg], forces [N], stiffnesses [N/m], dampings [N s/m],
    pressures [Pa]. See ``docs/model.md`` for the equations each enters.
    """

    speed_bpm: float = positive("blow rate (crank speed)", "bpm", symbol="n",
                                source="§3.2, §4.5.2", high=MAX_SPEED)
    min_speed_bpm: float = positive("slowest speed setting of the tool", "bpm",
                                    source="§3.2", high=MAX_SPEED)
    max_speed_bpm: float = positive("fastest speed setting of the tool", "bpm",
                                    source="§3.2", high=MAX_SPEED)
    allow_speed_outside_range: bool = declared(
        "run speeds outside the tool's min/max speed settings")
    crank_radius_m: float = positive("crank radius", "m", symbol="r", source="Eq. 3.1",
                                     high=MAX_LENGTH, kernel="R")
    rod_length_m: float = positive("connecting-rod length", "m", symbol="l_rod",
                                   source="Eq. 3.1", high=MAX_LENGTH, kernel="L_ROD")
    upper_chamber_area_m2: float = positive("upper-chamber cross-section", "m^2",
                                            symbol="A_UC", source="Eqs. 3.14-3.18",
                                            high=MAX_AREA, kernel="A_UC")
    orifice_count: int = declared("number of upper orifices", symbol="n_UH",
                                  source="Appendix (A_UH = 4 pi D_UH^2/4)", low=1, high=64)
    orifice_diameter_m: float = positive("upper orifice diameter", "m", symbol="D_UH",
                                         source="Eqs. 3.4-3.13", high=MAX_LENGTH, kernel="D_UH")
    orifice_position_m: float = positive("orifice centre below the crank centre", "m",
                                         symbol="L_UH", source="Eqs. 3.4-3.13",
                                         high=MAX_LENGTH, kernel="L_UH")
    min_piston_striker_gap_m: float = positive(
        "piston-striker distance at zero chamber length", "m", symbol="(L_SP)min",
        source="Eq. 3.14", high=MAX_LENGTH, kernel="L_SP_MIN")
    striker_upper_length_m: float = positive(
        "striker reference point to its upper edge", "m", symbol="L_SU",
        source="Eqs. 3.4-3.7", high=MAX_LENGTH, kernel="L_SU")
    min_bolt_striker_gap_m: float = positive(
        "striker-bolt distance at contact", "m", symbol="(L_BS)min", source="Eqs. 3.39, 3.42",
        high=MAX_LENGTH, kernel="L_BS_MIN")
    min_bolt_body_gap_m: float = positive(
        "bolt position at bolt-body contact", "m", symbol="(L_BC)min",
        source="Eqs. 3.27, 3.41, 3.44",
        high=MAX_LENGTH, kernel="L_BC_MIN")
    min_bit_bolt_gap_m: float = positive(
        "bolt-bit distance at contact", "m", symbol="(L_TB)min", source="Eqs. 3.27, 3.40, 3.43",
        high=MAX_LENGTH, kernel="L_TB_MIN")
    max_bushing_position_m: float = positive(
        "control-bushing seat (lower control disk)", "m", symbol="(L_CBC)max",
        source="Eqs. 3.3, 3.21", high=MAX_LENGTH, kernel="L_CBC_MAX")
    upper_disk_length_m: float = positive(
        "upper control disk: bolt to bushing", "m", symbol="L_UCD",
        source="Eq. 3.3 (not in thesis, docs/model.md#values-the-thesis-does-not-give)",
        high=MAX_LENGTH, kernel="L_UCD")
    bushing_length_m: float = positive(
        "control-bushing length", "m", symbol="L_CB",
        source="Eqs. 3.5, 3.9, 3.11, 3.13 "
               "(not in thesis, docs/model.md#values-the-thesis-does-not-give)",
        high=MAX_LENGTH, kernel="L_CB")
    spring_preload_n: float = non_negative("control-spring preload", "N", symbol="(F_S)min",
                                           source="Eq. 3.21", high=MAX_FORCE, kernel="F_S_MIN")
    spring_rate_n_per_m: float = non_negative(
        "control-spring rate", "N/m", symbol="k_S",
        source="Eq. 3.21 (not in thesis, docs/model.md#values-the-thesis-does-not-give)",
        high=MAX_STIFFNESS, kernel="K_S")
    mass_body_kg: float = positive("tool-body mass", "kg", symbol="M_C", source="Eq. 3.18",
                                   high=MAX_MASS)
    mass_striker_kg: float = positive("striker mass", "kg", symbol="M_S", source="Eq. 3.24",
                                      high=MAX_MASS, kernel="M_S")
    mass_bolt_kg: float = positive("impact-bolt mass", "kg", symbol="M_B", source="Eq. 3.25",
                                   high=MAX_MASS, kernel="M_B")
    mass_bit_kg: float = positive("tool-bit mass", "kg", symbol="M_T", source="Eq. 3.26",
                                  high=MAX_MASS, kernel="M_T")
    striker_friction_ns_per_m: float = non_negative(
        "striker viscous friction", "N s/m", symbol="c_FS", source="Eq. 3.22",
        high=MAX_DAMPING, kernel="C_FS")
    bit_friction_ns_per_m: float = non_negative(
        "tool-bit viscous friction", "N s/m", symbol="c_FT", source="Eq. 3.23",
        high=MAX_DAMPING, kernel="C_FT")
    striker_bolt_stiffness_n_per_m: float = positive(
        "striker-bolt contact stiffness", "N/m", symbol="K_SB", source="Table 3.4",
        high=MAX_STIFFNESS, kernel="K_SB")
    striker_bolt_damping_ns_per_m: float = non_negative(
        "striker-bolt contact damping", "N s/m", symbol="C_SB", source="Table 3.4",
        high=MAX_DAMPING, kernel="C_SB")
    bolt_bit_stiffness_n_per_m: float = positive(
        "bolt-bit contact stiffness", "N/m", symbol="K_BT", source="Table 3.4",
        high=MAX_STIFFNESS, kernel="K_BT")
    bolt_bit_damping_ns_per_m: float = non_negative(
        "bolt-bit contact damping", "N s/m", symbol="C_BT", source="Table 3.4",
        high=MAX_DAMPING, kernel="C_BT")
    bolt_body_stiffness_n_per_m: float = positive(
        "bolt-body contact stiffness", "N/m", symbol="K_CB", source="Table 3.4",
        high=MAX_STIFFNESS, kernel="K_CB")
    bolt_body_damping_ns_per_m: float = non_negative(
        "bolt-body contact damping", "N s/m", symbol="C_CB", source="Table 3.4",
        high=MAX_DAMPING, kernel="C_CB")
    atmospheric_pressure_pa: float = positive("atmospheric pressure", "Pa", symbol="P_a",
                                              source="Appendix", high=MAX_PRESSURE, kernel="P_A")
    atmospheric_density_kg_m3: float = positive("atmospheric air density", "kg/m^3",
                                                symbol="rho_a", source="Appendix",
                                                high=MAX_DENSITY, kernel="RHO_A")
    heat_capacity_ratio: float = declared("heat-capacity ratio of air", symbol="gamma",
                                          source="Appendix", low=1.0, high=5.0 / 3.0,
                                          open_low=True, kernel="GAMMA")
    gravity_m_s2: float = non_negative("gravitational acceleration", "m/s^2", symbol="g",
                                       source="Appendix", high=MAX_GRAVITY, kernel="G")
    choked_flow: bool = declared("sonic limit on the orifice and leak flow",
                                 source="beyond the thesis", kernel="CHOKED")
    clip_contact_forces: bool = declared("contact forces never tensile",
                                         source="beyond the thesis", kernel="CLIP")
    leak_area_m2: float = non_negative("always-open seal leak of the upper chamber", "m^2",
                                       source="beyond the thesis",
                                       high=MAX_AREA, kernel="LEAK_AREA")
    handle_mass_kg: float = non_negative(
        "handle mass on a flexible mount (0: rigid handle)", "kg", symbol="m_h",
        source="beyond the thesis, docs/model.md#flexible-handle", high=MAX_MASS, default=0.0)
    handle_stiffness_n_per_m: float = positive(
        "handle-mount stiffness", "N/m", symbol="k_h",
        source="beyond the thesis, docs/model.md#flexible-handle",
        high=MAX_STIFFNESS, default=1.0e6)
    handle_damping_ns_per_m: float = non_negative(
        "handle-mount damping", "N s/m", symbol="c_h",
        source="beyond the thesis, docs/model.md#flexible-handle", high=MAX_DAMPING, default=100.0)

    def __post_init__(self) -> None:
        check_declared(self, "tool")
        if self.handle_mass_kg >= self.mass_body_kg:
            raise relation_error(self, "tool", "handle_mass_kg", "must be below",
                                 "mass_body_kg", "the handle is part of the body")
        if self.min_speed_bpm > self.max_speed_bpm:
            raise relation_error(self, "tool", "min_speed_bpm", "must not exceed",
                                 "max_speed_bpm")
        if not self.allow_speed_outside_range and not (
            self.min_speed_bpm <= self.speed_bpm <= self.max_speed_bpm
        ):
            raise ValueError(
                f"tool.speed_bpm = {self.speed_bpm:g} is out of range: the tool runs at "
                f"{self.min_speed_bpm:g}-{self.max_speed_bpm:g} bpm "
                "(set tool.allow_speed_outside_range=true to go beyond)"
            )
        if self.crank_radius_m >= self.rod_length_m:
            raise relation_error(self, "tool", "crank_radius_m", "must be below",
                                 "rod_length_m", "slider-crank, Eq. 3.1")
        if self.orifice_diameter_m >= self.bushing_length_m:
            raise relation_error(self, "tool", "orifice_diameter_m", "must be below",
                                 "bushing_length_m", "the orifices open and close along "
                                 "the control bushing, Eqs. 3.4-3.13")

    @property
    def crank_speed_rad_s(self) -> float:
        """Crank angular speed ω_c [rad/s]: one blow per revolution (Eq. 3.1)."""
        return 2.0 * math.pi * self.speed_bpm / 60.0

    @property
    def revolution_s(self) -> float:
        """Duration of one crank revolution [s]."""
        return 60.0 / self.speed_bpm


@dataclass(frozen=True)
class WorkpieceParameters:
    """Steel-ball energy dissipator, Wang (2014) Eqs. 3.27-3.29 and Table 3.1.

    An elastic zone ``K_E`` in series with a plastic zone ``K_P`` parallel to ``C_P``.
    ``tip_separation`` lets the tool tip leave the workpiece (compression-only contact,
    the thesis's own suggested extension); the thesis keeps it in contact.
    """

    elastic_stiffness_n_per_m: float = positive("elastic-zone stiffness", "N/m",
                                                symbol="K_E", source="Table 3.1, Eq. 3.27",
                                                high=MAX_STIFFNESS, kernel="K_E")
    plastic_stiffness_n_per_m: float = positive("plastic-zone stiffness", "N/m",
                                                symbol="K_P", source="Table 3.1, Eq. 3.28",
                                                high=MAX_STIFFNESS, kernel="K_P")
    plastic_damping_ns_per_m: float = positive("plastic-zone damping", "N s/m",
                                               symbol="C_P", source="Table 3.1, Eq. 3.28",
                                               high=MAX_DAMPING, kernel="C_P")
    tip_separation: bool = declared("the tool tip may leave the workpiece",
                                    source="beyond the thesis (§5 suggestion)",
                                    kernel="TIP_SEPARATION")

    def __post_init__(self) -> None:
        check_declared(self, "workpiece")


def orifice_area_m2(tool: ToolParameters) -> float:
    """Total area of the upper orifices ``A_UH`` [m²]: ``n·π·D_UH²/4`` (4 × 3.96 mm holes
    give the Appendix's 4.9265e-5 m²)."""
    return tool.orifice_count * math.pi * tool.orifice_diameter_m**2 / 4.0


def spring_force_n(tool: ToolParameters, bolt_position_m: float) -> float:
    """Control-spring force on the bolt ``F_S`` [N], Eq. 3.21 (0 once the bushing seats)."""
    z_cbc = bolt_position_m - tool.upper_disk_length_m
    if z_cbc >= tool.max_bushing_position_m:
        return 0.0
    return tool.spring_preload_n + tool.spring_rate_n_per_m * (tool.max_bushing_position_m - z_cbc)


@dataclass(frozen=True)
class StaticEquilibrium:
    """Positions [m] and forces [N] with the piston stopped and ``P_UC = P_a``."""

    body_m: float
    striker_rel_m: float
    bolt_rel_m: float
    bit_rel_m: float
    plastic_zone_m: float
    cutting_force_n: float
    bolt_body_force_n: float
    spring_force_n: float


def static_equilibrium(
    tool: ToolParameters, workpiece: WorkpieceParameters, push_n: float
) -> StaticEquilibrium:
    """Static equilibrium of Eqs. 3.18, 3.24-3.29 with atmospheric chamber pressure.

    The striker rests on the bolt, the bolt on the bit and (under the push) on the
    body's upper control disk; the whole weight plus the push goes into the workpiece.
    Solved in closed form but for the bolt position, where the bolt-body contact and
    the spring share the body's load (a monotonic piecewise-linear equation).
    """
    g = tool.gravity_m_s2
    total_weight = (
        tool.mass_body_kg + tool.mass_striker_kg + tool.mass_bolt_kg + tool.mass_bit_kg
    ) * g
    cutting = total_weight + push_n
    plastic = cutting / workpiece.plastic_stiffness_n_per_m
    tip_indent = plastic + cutting / workpiece.elastic_stiffness_n_per_m
    body_load = tool.mass_body_kg * g + push_n  # carried by F_CB + F_S
    if body_load < tool.spring_preload_n:
        # F_S jumps from (F_S)min to 0 where the bushing seats (Eq. 3.21): below the
        # preload no bolt position balances the body, and no static start exists
        raise ValueError(
            f"hav.push_n = {push_n:g} N is too small for a static start: the body weight "
            f"plus the push ({body_load:.1f} N) must reach the control-spring preload "
            f"tool.spring_preload_n = {tool.spring_preload_n:g} N (Eq. 3.21), i.e. "
            f"push >= {tool.spring_preload_n - tool.mass_body_kg * g:.1f} N"
        )

    def residual(z_bc: float) -> float:
        f_cb = tool.bolt_body_stiffness_n_per_m * max(tool.min_bolt_body_gap_m - z_bc, 0.0)
        return f_cb + spring_force_n(tool, z_bc) - body_load

    lo = tool.min_bolt_body_gap_m - body_load / tool.bolt_body_stiffness_n_per_m - 1e-3
    hi = tool.min_bolt_body_gap_m + 0.05
    if residual(lo) < 0.0 or residual(hi) > 0.0:
        raise ValueError(
            "no static equilibrium: the push and the body weight cannot be carried by the "
            "bolt-body contact and the control spring"
        )
    for _ in range(200):  # bisection; the residual is monotonic decreasing
        mid = 0.5 * (lo + hi)
        if residual(mid) > 0.0:
            lo = mid
        else:
            hi = mid
    z_bc = 0.5 * (lo + hi)
    f_s = spring_force_n(tool, z_bc)
    f_cb = body_load - f_s
    f_sb = tool.mass_striker_kg * g
    f_bt = cutting - tool.mass_bit_kg * g
    z_sc = z_bc - tool.min_bolt_striker_gap_m + f_sb / tool.striker_bolt_stiffness_n_per_m
    z_tc = z_bc + tool.min_bit_bolt_gap_m - f_bt / tool.bolt_bit_stiffness_n_per_m
    # F_TG = K_E[(z_TC + z_C) - ((L_BC)min + (L_TB)min) - z_E], Eq. 3.27
    z_c = tip_indent + tool.min_bolt_body_gap_m + tool.min_bit_bolt_gap_m - z_tc
    return StaticEquilibrium(
        body_m=z_c,
        striker_rel_m=z_sc,
        bolt_rel_m=z_bc,
        bit_rel_m=z_tc,
        plastic_zone_m=plastic,
        cutting_force_n=cutting,
        bolt_body_force_n=f_cb,
        spring_force_n=f_s,
    )
