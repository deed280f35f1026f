"""hammerstudy: vibration of a percussive chipping hammer coupled with the hand-arm system.

Implements the model of S. Wang, *Vibration analysis of a hand-held percussion tool
coupled with the hand-arm system*, MASc thesis, Concordia University (2014), with
the ISO 5349-1 metrics of hand-transmitted vibration (``docs/model.md``).

>>> import hammerstudy as hs                                              # doctest: +SKIP
>>> res = hs.simulate(["tool.speed_bpm=2600", "hav=iso10068_4dof"])       # Hydra overrides
>>> res = hs.simulate({"tool.speed_bpm": 2600, "hav": "iso10068_4dof"})   # or a mapping
>>> case = hs.default_case()                                              # the dataclasses
>>> res = hs.simulate_case(case.with_values({"tool.mass_striker_kg": 0.21}))
>>> m = hs.hand_arm_model("adewusi_6dof_p75", glove="dong_air_bladder")

The names below are imported on first use, so that importing a lower layer
(``hammerstudy.models``, ``.kernel``, ``.metrics``) loads neither Hydra nor pandas;
type checkers see them through the ``TYPE_CHECKING`` imports.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

from ._version import __version__

#: public name -> (module, attribute)
_PUBLIC = {
    "simulate": ("hammerstudy.app.build", "simulate"),
    "periodic_orbit": ("hammerstudy.app.build", "periodic_orbit"),
    "hand_arm_model": ("hammerstudy.app.build", "hand_arm_model"),
    "default_case": ("hammerstudy.app.build", "default_case"),
    "simulate_case": ("hammerstudy.sim.run", "simulate_case"),
    "Case": ("hammerstudy.sim.case", "Case"),
    "SimulationResult": ("hammerstudy.sim.run", "SimulationResult"),
    "SimulationSettings": ("hammerstudy.sim.settings", "SimulationSettings"),
    "ExposureSettings": ("hammerstudy.metrics.exposure", "ExposureSettings"),
    "ToolParameters": ("hammerstudy.models.hammer", "ToolParameters"),
    "WorkpieceParameters": ("hammerstudy.models.hammer", "WorkpieceParameters"),
    "RigidParameters": ("hammerstudy.models.hand_arm", "RigidParameters"),
    "OneDofParameters": ("hammerstudy.models.hand_arm", "OneDofParameters"),
    "SerialChainParameters": ("hammerstudy.models.hand_arm", "SerialChainParameters"),
    "BentArmParameters": ("hammerstudy.models.hand_arm", "BentArmParameters"),
    "GloveParameters": ("hammerstudy.models.hand_arm", "GloveParameters"),
    "identify_contact": ("hammerstudy.models.contact", "identify_contact"),
    "weighted_rms": ("hammerstudy.metrics", "weighted_rms"),
    "wh_weighting": ("hammerstudy.metrics", "wh_weighting"),
}
_MODULES = ("results",)

__all__ = [
    "__version__",
    "simulate",
    "periodic_orbit",
    "hand_arm_model",
    "default_case",
    "simulate_case",
    "Case",
    "SimulationResult",
    "SimulationSettings",
    "ExposureSettings",
    "ToolParameters",
    "WorkpieceParameters",
    "RigidParameters",
    "OneDofParameters",
    "SerialChainParameters",
    "BentArmParameters",
    "GloveParameters",
    "identify_contact",
    "weighted_rms",
    "wh_weighting",
    "results",
]

if TYPE_CHECKING:  # pragma: no cover - what the lazy names are, for type checkers
    from . import results
    from .app.build import default_case, hand_arm_model, periodic_orbit, simulate
    from .metrics import weighted_rms, wh_weighting
    from .metrics.exposure import ExposureSettings
    from .models.contact import identify_contact
    from .models.hammer import ToolParameters, WorkpieceParameters
    from .models.hand_arm import (
        BentArmParameters,
        GloveParameters,
        OneDofParameters,
        RigidParameters,
        SerialChainParameters,
    )
    from .sim.case import Case
    from .sim.run import SimulationResult, simulate_case
    from .sim.settings import SimulationSettings


def __getattr__(name: str):
    if name in _PUBLIC:
        module, attribute = _PUBLIC[name]
        value = getattr(importlib.import_module(module), attribute)
        globals()[name] = value
        return value
    if name in _MODULES:
        return importlib.import_module(f"hammerstudy.{name}")
    raise AttributeError(f"module 'hammerstudy' has no attribute {name!r}")


def __dir__():
    return sorted([*globals(), *_PUBLIC, *_MODULES])
