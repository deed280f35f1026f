"""Structured-config schemas for Hydra, generated from the parameter declarations.

The values live in ``conf/`` (one YAML per option, each value with its
source); the types, units and ranges live in the parameter dataclasses of the lower
layers (:class:`~hammerstudy.models.hammer.ToolParameters`, the hand-arm and glove
parameters, :class:`~hammerstudy.sim.settings.SimulationSettings`, ...), each field
declared once. This module turns each of them into a Hydra schema with the same
fields and types and no values (``MISSING``), so that a typo or a wrong type fails
when Hydra composes the configuration; ranges are checked when the app builds the
dataclasses (:mod:`hammerstudy.app.build`), with the key's dotted name.
"""

from __future__ import annotations

import dataclasses
import typing
from dataclasses import dataclass, field, make_dataclass
from typing import Any

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING

from ..metrics.exposure import ExposureSettings
from ..models.hammer import ToolParameters, WorkpieceParameters
from ..models.hand_arm import HAND_ARM_KINDS, GloveParameters
from ..models.validation import check_declared, declared, field_types
from ..sim.settings import SimulationSettings
from ..study.settings import StudySettings

__all__ = ["register_schemas", "schema_of", "ConfigSchema", "GLOVE_KINDS", "SCHEMAS"]

#: The glove kinds of ``conf/glove`` options: the bare hand, or a two-point glove.
GLOVE_KINDS = {"none": None, "two_point": GloveParameters}


def _schema_type(kind: Any) -> Any:
    """The OmegaConf type of a declared field's type (tuples become lists)."""
    if typing.get_origin(kind) is tuple:
        return list[typing.get_args(kind)[0]]
    return kind


def schema_of(cls: type | None, name: str, *, kind: str | None = None) -> type:
    """A Hydra schema dataclass with the fields of ``cls`` (types only, no values), a
    ``source`` text and, for the hand-arm and glove options, their ``kind``."""
    specs: list[tuple[str, Any, Any]] = []
    if kind is not None:
        specs.append(("kind", str, field(default=MISSING)))
    specs.append(("source", str, field(default="")))
    if cls is not None:
        for f_name, f_type in field_types(cls).items():
            specs.append((f_name, _schema_type(f_type), field(default=MISSING)))
    schema = make_dataclass(name, specs)
    schema.__module__ = __name__
    schema.__doc__ = f"Hydra schema of {cls.__name__ if cls else 'the bare hand'}."
    return schema


#: (group, name in the ConfigStore, schema) of every generated schema.
SCHEMAS: list[tuple[str, str, type]] = [
    ("tool", "tool_schema", schema_of(ToolParameters, "ToolSchema")),
    ("workpiece", "workpiece_schema", schema_of(WorkpieceParameters, "WorkpieceSchema")),
    *[("hav", f"{kind}_schema", schema_of(cls, f"{cls.__name__}Schema", kind=kind))
      for kind, cls in HAND_ARM_KINDS.items()],
    *[("glove", f"{kind}_schema", schema_of(cls, f"Glove{kind.title()}Schema", kind=kind))
      for kind, cls in GLOVE_KINDS.items()],
]
#: ``exposure`` is a plain section of config.yaml (one value, no options).
ExposureSchema = schema_of(ExposureSettings, "ExposureSchema")
_SOLVER_SCHEMA = make_dataclass(
    "SolverSchema",
    [(n, _schema_type(t), field(default=MISSING))
     for n, t in field_types(SimulationSettings).items()],
)
_STUDY_SCHEMA = make_dataclass(
    "StudySchema",
    [(n, _schema_type(t), field(default=MISSING)) for n, t in field_types(StudySettings).items()],
)


@dataclass
class ConfigSchema:
    """The top-level configuration: one field per config group, and the run options."""

    tool: Any = MISSING
    hav: Any = MISSING
    glove: Any = MISSING
    workpiece: Any = MISSING
    exposure: ExposureSchema = MISSING  # type: ignore[valid-type]
    sim: Any = MISSING
    study: Any = MISSING
    rerun: str = declared("time-series recording: an .rrd in the run directory, or the "
                          "viewer", choices=("off", "save", "spawn"), default=MISSING)
    resume: bool = declared("skip runs already stored (status ok or weak-regime) in the "
                            "same store", default=MISSING)
    force: bool = declared("rerun stored runs anyway (their new rows supersede the old)",
                           default=MISSING)


def check_run_options(config: Any) -> None:
    """Check the top-level run options (``rerun``, ``resume``, ``force``) of a
    :class:`ConfigSchema` object."""
    check_declared(config)


def register_schemas() -> None:
    """Store the schemas in Hydra's ConfigStore (idempotent).

    Each option names its schema first in its defaults list (``- bent_arm_schema``),
    the pattern of Hydra's "static schema with many configs"."""
    cs = ConfigStore.instance()
    for group, name, schema in SCHEMAS:
        cs.store(group=group, name=name, node=schema)
    cs.store(group="solver", name="solver_schema", node=_SOLVER_SCHEMA, package="sim")
    cs.store(group="study", name="study_schema", node=_STUDY_SCHEMA)
    cs.store(name="config_schema", node=ConfigSchema)


def plain_values(schema_object: Any) -> dict:
    """A composed schema object's values, without ``source`` and ``kind``."""
    values = dataclasses.asdict(schema_object)
    values.pop("source", None)
    values.pop("kind", None)
    return values
