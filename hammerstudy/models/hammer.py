"""The electro-pneumatic chipping hammer (BOSCH 11313 EVS) of Wang (2014), Chapter 3.

Pure physics: frozen parameter dataclasses (values come from ``conf/tool`` and
``conf/workpiece``; nothing here holds a default number), their validation, the
static equilibrium the simulation starts from, and the packing of everything into
the flat float64 arrays that the compiled kernel (:mod:`hammerstudy.kernel`) takes.

Conventions (Wang 2014, §3.3.1): SI units, displacements positive **downward**,
origin at the crank centre, which moves with the tool body. ``z_C`` is the body's
absolute position; piston, striker, bolt and bit positions relative to the body are
``z_PC, z_SC, z_BC, z_TC``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from .validation import check_range

__all__ = [
    "ToolParameters",
    "WorkpieceParameters",
    "StaticEquilibrium",
    "orifice_area_m2",
    "static_equilibrium",
    "spring_force_n",
]


def _check(name: str, value: float, low: float | None, high: float | None, *, open_low=True,
           unit: str = "") -> None:
    check_range(name, value, low=low, high=high, open_low=open_low, open_high=True, unit=unit)


@dataclass(frozen=True)
class ToolParameters:
    """Chipping-hammer parameters, Wang (2014) Appendix and Table 3.4.

    Lengths [m], masses [kg], forces [N], stiffnesses [N/m], dampings [N s/m],
    pressures [Pa]. Field names match ``conf/tool/*.yaml``.
    """

    speed_bpm: float
    min_speed_bpm: float
    max_speed_bpm: float
    allow_speed_outside_range: bool
    crank_radius_m: float
    rod_length_m: float
    upper_chamber_area_m2: float
    orifice_count: int
    orifice_diameter_m: float
    orifice_position_m: float
    min_piston_striker_gap_m: float
    striker_upper_length_m: float
    min_bolt_striker_gap_m: float
    min_bolt_body_gap_m: float
    min_bit_bolt_gap_m: float
    max_bushing_position_m: float
    upper_disk_length_m: float
    bushing_length_m: float
    spring_preload_n: float
    spring_rate_n_per_m: float
    mass_body_kg: float
    mass_striker_kg: float
    mass_bolt_kg: float
    mass_bit_kg: float
    striker_friction_ns_per_m: float
    bit_friction_ns_per_m: float
    striker_bolt_stiffness_n_per_m: float
    striker_bolt_damping_ns_per_m: float
    bolt_bit_stiffness_n_per_m: float
    bolt_bit_damping_ns_per_m: float
    bolt_body_stiffness_n_per_m: float
    bolt_body_damping_ns_per_m: float
    atmospheric_pressure_pa: float
    atmospheric_density_kg_m3: float
    heat_capacity_ratio: float
    gravity_m_s2: float
    choked_flow: bool
    clip_contact_forces: bool
    leak_area_m2: float

    def __post_init__(self) -> None:
        positive = [
            f.name
            for f in fields(self)
            if f.name.endswith(("_kg", "_m", "_m2", "_kg_m3", "_pa", "bpm"))
            and not f.name.endswith("_per_m")
            and f.name != "leak_area_m2"
        ]
        for name in positive:
            _check(f"tool.{name}", float(getattr(self, name)), 0.0, None)
        for name in (
            "spring_preload_n",
            "spring_rate_n_per_m",
            "striker_friction_ns_per_m",
            "bit_friction_ns_per_m",
            "striker_bolt_damping_ns_per_m",
            "bolt_bit_damping_ns_per_m",
            "bolt_body_damping_ns_per_m",
            "leak_area_m2",
            "gravity_m_s2",
        ):
            _check(f"tool.{name}", float(getattr(self, name)), 0.0, None, open_low=False)
        for name in (
            "striker_bolt_stiffness_n_per_m",
            "bolt_bit_stiffness_n_per_m",
            "bolt_body_stiffness_n_per_m",
        ):
            _check(f"tool.{name}", float(getattr(self, name)), 0.0, None)
        if self.orifice_count < 1:
            raise ValueError(
                f"tool.orifice_count = {self.orifice_count} is out of range: must be >= 1"
            )
        _check("tool.heat_capacity_ratio", self.heat_capacity_ratio, 1.0, 5.0 / 3.0 + 1e-12)
        if self.min_speed_bpm > self.max_speed_bpm:
            raise ValueError(
                f"tool.min_speed_bpm = {self.min_speed_bpm:g} must not exceed "
                f"tool.max_speed_bpm = {self.max_speed_bpm:g}"
            )
        if not self.allow_speed_outside_range and not (
            self.min_speed_bpm <= self.speed_bpm <= self.max_speed_bpm
        ):
            raise ValueError(
                f"tool.speed_bpm = {self.speed_bpm:g} is out of range: the tool runs at "
                f"{self.min_speed_bpm:g}-{self.max_speed_bpm:g} bpm "
                "(set tool.allow_speed_outside_range=true to go beyond)"
            )
        if self.rod_length_m <= self.crank_radius_m:
            raise ValueError(
                f"tool.rod_length_m = {self.rod_length_m:g} must exceed tool.crank_radius_m = "
                f"{self.crank_radius_m:g} (slider-crank, Eq. 3.1)"
            )
        if self.bushing_length_m <= self.orifice_diameter_m:
            raise ValueError(
                f"tool.bushing_length_m = {self.bushing_length_m:g} must exceed "
                f"tool.orifice_diameter_m = {self.orifice_diameter_m:g}"
            )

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

    elastic_stiffness_n_per_m: float
    plastic_stiffness_n_per_m: float
    plastic_damping_ns_per_m: float
    tip_separation: bool

    def __post_init__(self) -> None:
        for f in (
            "elastic_stiffness_n_per_m",
            "plastic_stiffness_n_per_m",
            "plastic_damping_ns_per_m",
        ):
            _check(f"workpiece.{f}", float(getattr(self, f)), 0.0, None)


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
            f"push >= {tool.spring_preload_n - tool.mass_body_kg * g:.1f} N; "
            "or start from sim.initial_state=continuation"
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
