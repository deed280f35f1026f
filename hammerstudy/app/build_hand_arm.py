"""Hand-arm models from the Hydra configuration (``hav=<option>``, ``glove=<option>``).

The app layer's converter for the hand-arm groups: it checks the ranges of the
structured config (:func:`hammerstudy.app.schema.validate`), turns ``cfg.hav`` /
``cfg.glove`` into the frozen parameter dataclasses of
:mod:`hammerstudy.models.hand_arm` and builds the model; ``hand_arm_from_overrides``
composes the configuration first.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

from omegaconf import OmegaConf

from hammerstudy.models.hand_arm import (
    BentArmParameters,
    GloveParameters,
    HandArmModel,
    OneDofParameters,
    RigidParameters,
    SerialChainParameters,
    build_hand_arm,
)

from .compose import CONF_DIR, compose
from .schema import validate

__all__ = [
    "available_options",
    "hand_arm_parameters",
    "glove_parameters",
    "hand_arm_from_overrides",
]

#: The parameter dataclass of each ``kind`` of hand-arm option.
PARAMETER_CLASSES = {
    "rigid": RigidParameters,
    "one_dof": OneDofParameters,
    "serial_chain": SerialChainParameters,
    "bent_arm": BentArmParameters,
}


def available_options(group: str) -> list[str]:
    """Names of the options of a config group (the YAML files in ``conf/<group>/``;
    ``_``-prefixed files are shared bases, not options)."""
    return sorted(p.stem for p in (CONF_DIR / group).glob("*.yaml") if not p.stem.startswith("_"))


def _check_option(group: str, name: str) -> None:
    options = available_options(group)
    if name not in options:
        raise ValueError(
            f"unknown {group} option {name!r}: available options are {', '.join(options)}"
        )


def _fields(schema_object) -> dict:
    values = dataclasses.asdict(schema_object)
    values.pop("kind")
    values.pop("source")
    return values


def hand_arm_parameters(hav_schema_object):
    """The model-layer parameters of a composed ``cfg.hav`` (as its schema dataclass)."""
    validate(hav_schema_object, "hav")
    return _prefixed("hav", PARAMETER_CLASSES[hav_schema_object.kind], _fields(hav_schema_object))


def glove_parameters(glove_schema_object) -> GloveParameters | None:
    """The glove parameters of a composed ``cfg.glove``; ``None`` for ``kind: none``."""
    validate(glove_schema_object, "glove")
    if glove_schema_object.kind == "none":
        return None
    return _prefixed("glove", GloveParameters, _fields(glove_schema_object))


def _prefixed(group: str, cls, fields: dict):
    """Build ``cls(**fields)``; its errors name the field with its group (``hav.x``)."""
    try:
        return cls(**fields)
    except ValueError as error:
        text = str(error)
        raise ValueError(text if text.startswith(f"{group}.") else f"{group}.{text}") from None


def hand_arm_from_overrides(
    name: str, glove: str = "none", overrides: Sequence[str] = ()
) -> HandArmModel:
    """Build the hand-arm model of ``conf/hav/<name>.yaml`` with ``conf/glove/<glove>.yaml``.

    ``overrides`` are further Hydra overrides, e.g. ``["hav.upper_arm_inertia_kg_m2=0.061"]``.
    """
    _check_option("hav", name)
    _check_option("glove", glove)
    cfg = compose([f"hav={name}", f"glove={glove}", *overrides])
    params = hand_arm_parameters(OmegaConf.to_object(cfg.hav))
    glove_params = glove_parameters(OmegaConf.to_object(cfg.glove))
    return build_hand_arm(params, glove_params)
