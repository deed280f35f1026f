"""Structured-config schemas: the type and allowed range of every config value.

The values themselves live in ``conf/`` (one YAML per option, each value with its
source); these dataclasses hold only types, ``MISSING`` and ranges, so that a typo or
a wrong type fails when Hydra composes the configuration, and an out-of-range value
fails in :func:`validate` with the key's dotted name and the allowed range.

A range is attached to a field with :func:`ranged`; ``low``/``high`` are inclusive
unless ``open_low``/``open_high`` say otherwise.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING

from ..models.validation import check_range

__all__ = ["ranged", "register_schemas", "validate", "ConfigRangeError"]


class ConfigRangeError(ValueError):
    """A configuration value is outside its allowed range."""


def ranged(
    low: float | None = None,
    high: float | None = None,
    *,
    open_low: bool = False,
    open_high: bool = False,
    default: Any = MISSING,
    unit: str = "",
    choices: tuple | None = None,
) -> Any:
    """A dataclass field with an allowed range (or set of choices) in its metadata."""
    return field(
        default=default,
        metadata={
            "low": low,
            "high": high,
            "open_low": open_low,
            "open_high": open_high,
            "unit": unit,
            "choices": choices,
        },
    )


def positive(unit: str = "", default: Any = MISSING) -> Any:
    return ranged(0.0, None, open_low=True, unit=unit, default=default)


def non_negative(unit: str = "", default: Any = MISSING) -> Any:
    return ranged(0.0, None, unit=unit, default=default)


def check_value(name: str, value: Any, meta: dict) -> None:
    """Raise :class:`ConfigRangeError` naming ``name`` if ``value`` violates ``meta``."""
    if meta.get("choices"):
        if value not in meta["choices"]:
            allowed = ", ".join(repr(c) for c in meta["choices"])
            raise ConfigRangeError(f"{name} = {value!r} is not allowed: must be one of {allowed}")
        return
    if meta.get("low") is None and meta.get("high") is None:
        return
    try:
        check_range(
            name,
            value,
            low=meta["low"],
            high=meta["high"],
            open_low=meta["open_low"],
            open_high=meta["open_high"],
            unit=meta.get("unit", ""),
        )
    except ValueError as error:
        raise ConfigRangeError(str(error)) from None


def validate(obj: Any, prefix: str) -> None:
    """Check every ranged field of the dataclass instance ``obj`` (recursively)."""
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        name = f"{prefix}.{f.name}" if prefix else f.name
        if dataclasses.is_dataclass(value):
            validate(value, name)
        elif f.metadata:
            check_value(name, value, f.metadata)


def validate_top_level(config: Any) -> None:
    """Check the ranged top-level fields of a :class:`ConfigSchema` instance (the groups
    are checked as they are converted)."""
    for f in dataclasses.fields(config):
        if f.metadata and not dataclasses.is_dataclass(getattr(config, f.name)):
            check_value(f.name, getattr(config, f.name), f.metadata)
    validate(config.study, "study")


# --------------------------------------------------------------------------- hand-arm
@dataclass
class HandArmBase:
    """Fields common to every hand-arm option (conf/hav/*.yaml)."""

    kind: str = ranged(choices=("rigid", "one_dof", "serial_chain", "bent_arm"))
    source: str = ""
    push_n: float = ranged(0.0, 300.0, unit="N")
    grip_n: float = ranged(0.0, 300.0, unit="N")


@dataclass
class RigidHandSchema(HandArmBase):
    """No hand-arm dynamics: the static push force only (``hav=none``)."""


@dataclass
class OneDofSchema(HandArmBase):
    """Reynolds & Soedel (1972) single-DOF model, Wang (2014) Table 2.4."""

    mass_kg: float = positive("kg")
    stiffness_n_per_m: float = positive("N/m")
    damping_ns_per_m: float = non_negative("N s/m")


@dataclass
class SerialChainSchema(HandArmBase):
    """ISO 10068:1998 four-DOF model, Wang (2014) Table 2.5: masses from the handle
    contact mass inward, springs/dampers from the handle side to ground."""

    masses_kg: list[float] = field(default_factory=lambda: MISSING)
    stiffnesses_n_per_m: list[float] = field(default_factory=lambda: MISSING)
    dampings_ns_per_m: list[float] = field(default_factory=lambda: MISSING)


@dataclass
class BentArmSchema(HandArmBase):
    """Adewusi (2009) six-DOF bent-arm model, Wang (2014) Eqs. 2.1-2.9, Table 2.2."""

    finger_tissue_mass_kg: float = positive("kg")
    finger_mass_kg: float = positive("kg")
    palm_tissue_mass_kg: float = positive("kg")
    palm_mass_kg: float = positive("kg")
    forearm_mass_kg: float = positive("kg")
    upper_arm_mass_kg: float = positive("kg")
    trunk_mass_kg: float = positive("kg")
    upper_arm_inertia_kg_m2: float = positive("kg m^2")
    trunk_inertia_kg_m2: float = positive("kg m^2")
    elbow_lever_m: float = positive("m")
    shoulder_lever_m: float = positive("m")
    trunk_height_m: float = positive("m")
    finger_tissue_damping_ns_per_m: float = non_negative("N s/m")
    palm_tissue_damping_ns_per_m: float = non_negative("N s/m")
    finger_palm_damping_ns_per_m: float = non_negative("N s/m")
    wrist_damping_ns_per_m: float = non_negative("N s/m")
    elbow_damping_ns_per_m: float = non_negative("N s/m")
    shoulder_damping_ns_per_m: float = non_negative("N s/m")
    elbow_rotational_damping_nms_per_rad: float = non_negative("N m s/rad")
    shoulder_rotational_damping_nms_per_rad: float = non_negative("N m s/rad")
    trunk_rotational_damping_nms_per_rad: float = non_negative("N m s/rad")
    finger_tissue_stiffness_n_per_m: float = positive("N/m")
    palm_tissue_stiffness_n_per_m: float = positive("N/m")
    finger_palm_stiffness_n_per_m: float = positive("N/m")
    wrist_stiffness_n_per_m: float = positive("N/m")
    elbow_stiffness_n_per_m: float = positive("N/m")
    shoulder_stiffness_n_per_m: float = positive("N/m")
    elbow_rotational_stiffness_nm_per_rad: float = positive("N m/rad")
    shoulder_rotational_stiffness_nm_per_rad: float = positive("N m/rad")
    trunk_rotational_stiffness_nm_per_rad: float = positive("N m/rad")


@dataclass
class GloveSchema:
    """Anti-vibration glove (conf/glove/*.yaml); Dong et al. (2009), Wang (2014) Table 2.1.

    ``kind: none`` is the bare hand; ``kind: two_point`` adds glove masses and
    visco-elastic layers at the finger and palm driving points (Eqs. 2.10-2.18)."""

    kind: str = ranged(choices=("none", "two_point"))
    source: str = ""
    finger_mass_kg: float = non_negative("kg", default=0.0)
    finger_stiffness_n_per_m: float = non_negative("N/m", default=0.0)
    finger_damping_ns_per_m: float = non_negative("N s/m", default=0.0)
    palm_mass_kg: float = non_negative("kg", default=0.0)
    palm_stiffness_n_per_m: float = non_negative("N/m", default=0.0)
    palm_damping_ns_per_m: float = non_negative("N s/m", default=0.0)


HAND_ARM_SCHEMAS = {
    "rigid": RigidHandSchema,
    "one_dof": OneDofSchema,
    "serial_chain": SerialChainSchema,
    "bent_arm": BentArmSchema,
}


def register_schemas() -> None:
    """Store the schemas in Hydra's ConfigStore (idempotent).

    Each ``conf/hav/<option>.yaml`` names its schema first in its defaults list
    (``- bent_arm_schema``), the pattern of Hydra's "static schema with many configs".
    """
    cs = ConfigStore.instance()
    for kind, schema in HAND_ARM_SCHEMAS.items():
        cs.store(group="hav", name=f"{kind}_schema", node=schema)
    cs.store(group="glove", name="glove_schema", node=GloveSchema)
    _register_tool_schemas(cs)


def _register_tool_schemas(cs: ConfigStore) -> None:
    """Tool, workpiece, solver and top-level schemas."""
    cs.store(group="tool", name="tool_schema", node=ToolSchema)
    cs.store(group="workpiece", name="workpiece_schema", node=WorkpieceSchema)
    cs.store(group="solver", name="solver_schema", node=SolverSchema, package="sim")
    cs.store(group="study", name="study_schema", node=StudySchema)
    cs.store(name="config_schema", node=ConfigSchema)


# ------------------------------------------------------------------------------ tool
@dataclass
class ToolSchema:
    """Chipping hammer (conf/tool/*.yaml); Wang (2014) Appendix and Table 3.4."""

    source: str = ""
    speed_bpm: float = positive("bpm")
    min_speed_bpm: float = positive("bpm")
    max_speed_bpm: float = positive("bpm")
    allow_speed_outside_range: bool = MISSING
    crank_radius_m: float = positive("m")
    rod_length_m: float = positive("m")
    upper_chamber_area_m2: float = positive("m^2")
    orifice_count: int = ranged(1, 64)
    orifice_diameter_m: float = positive("m")
    orifice_position_m: float = positive("m")
    min_piston_striker_gap_m: float = positive("m")
    striker_upper_length_m: float = positive("m")
    min_bolt_striker_gap_m: float = positive("m")
    min_bolt_body_gap_m: float = positive("m")
    min_bit_bolt_gap_m: float = positive("m")
    max_bushing_position_m: float = positive("m")
    upper_disk_length_m: float = positive("m")
    bushing_length_m: float = positive("m")
    spring_preload_n: float = non_negative("N")
    spring_rate_n_per_m: float = non_negative("N/m")
    mass_body_kg: float = positive("kg")
    mass_striker_kg: float = positive("kg")
    mass_bolt_kg: float = positive("kg")
    mass_bit_kg: float = positive("kg")
    striker_friction_ns_per_m: float = non_negative("N s/m")
    bit_friction_ns_per_m: float = non_negative("N s/m")
    striker_bolt_stiffness_n_per_m: float = positive("N/m")
    striker_bolt_damping_ns_per_m: float = non_negative("N s/m")
    bolt_bit_stiffness_n_per_m: float = positive("N/m")
    bolt_bit_damping_ns_per_m: float = non_negative("N s/m")
    bolt_body_stiffness_n_per_m: float = positive("N/m")
    bolt_body_damping_ns_per_m: float = non_negative("N s/m")
    atmospheric_pressure_pa: float = positive("Pa")
    atmospheric_density_kg_m3: float = positive("kg/m^3")
    heat_capacity_ratio: float = ranged(1.0, 5.0 / 3.0, open_low=True)
    gravity_m_s2: float = non_negative("m/s^2")
    choked_flow: bool = MISSING
    clip_contact_forces: bool = MISSING
    leak_area_m2: float = non_negative("m^2")


@dataclass
class WorkpieceSchema:
    """Workpiece (conf/workpiece/*.yaml); Wang (2014) Table 3.1, Eqs. 3.27-3.29."""

    source: str = ""
    elastic_stiffness_n_per_m: float = positive("N/m")
    plastic_stiffness_n_per_m: float = positive("N/m")
    plastic_damping_ns_per_m: float = positive("N s/m")
    tip_separation: bool = MISSING


@dataclass
class SolverSchema:
    """Integration and measurement settings (conf/solver/*.yaml, package ``sim``)."""

    method: str = ranged(choices=("dopri5", "rk4"))
    duration_s: float = ranged(0.0, 120.0, open_low=True, unit="s")
    measure_s: float = ranged(0.0, 120.0, open_low=True, unit="s")
    rtol: float = ranged(1e-13, 1e-2, unit="")
    max_step_s: float = ranged(0.0, 1e-3, open_low=True, unit="s")
    event_min_step_s: float = ranged(0.0, 1e-5, open_low=True, unit="s")
    rk4_step_s: float = ranged(0.0, 1e-4, open_low=True, unit="s")
    sample_rate_hz: float = ranged(5000.0, 2e6, unit="Hz")
    initial_state: str = ranged(choices=("static", "continuation"))
    record: str = ranged(choices=("measured", "full"))
    settle_tolerance: float = ranged(0.0, 1.0, open_low=True)
    max_steps: int = ranged(1000, 10**9)
    max_wall_s: float = ranged(0.0, 86400.0, unit="s")


@dataclass
class StudySchema:
    """What a job runs (conf/study/*.yaml): one simulation, a design or the thesis.

    ``design`` names a study file in ``studies/`` (``studies/<design>.yaml``) or a path.
    The values shared by every option are in ``conf/study/_common.yaml``.
    """

    kind: str = ranged(choices=("single", "grid", "sobol", "morris", "chapter4"))
    design: str = MISSING
    name: str = MISSING
    n: int = ranged(2, 2**20)
    second_order: bool = MISSING
    levels: int = ranged(2, 64)
    trajectories: int = ranged(2, 10000)
    seed: int = ranged(0, 2**32 - 1)
    n_jobs: int = ranged(-1, 256)
    num_resamples: int = ranged(10, 100000)
    conf_level: float = ranged(0.5, 1.0, open_high=True)
    impute: str = ranged(choices=("none", "mean", "median"))
    store_dir: str = MISSING
    progress: bool = MISSING
    executor: str = ranged(choices=("loky", "dask"))
    dask_address: str = MISSING


@dataclass
class ConfigSchema:
    """The top-level configuration: one field per config group, and the recording."""

    tool: ToolSchema = MISSING
    hav: Any = MISSING
    glove: GloveSchema = MISSING
    workpiece: WorkpieceSchema = MISSING
    sim: SolverSchema = MISSING
    study: StudySchema = MISSING
    #: ``off``, ``save`` (an .rrd in the run directory) or ``spawn`` (open the viewer)
    rerun: str = ranged(choices=("off", "save", "spawn"))
    #: skip runs already stored with status ok (or weak-regime) in the same store
    resume: bool = MISSING
    #: rerun them anyway (their new rows supersede the old ones)
    force: bool = MISSING
