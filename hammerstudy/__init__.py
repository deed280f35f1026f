"""hammerstudy: vibration of a percussive chipping hammer coupled with the hand-arm system.

Implements the model of S. Wang, *Vibration analysis of a hand-held percussion tool
coupled with the hand-arm system*, MASc thesis, Concordia University (2014), with
the ISO 5349-1 metrics of hand-transmitted vibration.

>>> import hammerstudy as hs                                  # doctest: +SKIP
>>> m = hs.hand_arm_model("adewusi_6dof_p75", glove="dong_air_bladder")
>>> res = hs.simulate(["tool.speed_bpm=2600", "hav=iso10068_4dof"])

The names below are imported on first use, so that importing a lower layer
(``hammerstudy.models``, ``.kernel``, ``.metrics``) loads neither Hydra nor pandas.
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

#: public name -> (module, attribute)
_PUBLIC = {
    "simulate": ("hammerstudy.app.build", "simulate"),
    "identify_contact": ("hammerstudy.models.contact", "identify_contact"),
    "weighted_rms": ("hammerstudy.metrics", "weighted_rms"),
    "wh_weighting": ("hammerstudy.metrics", "wh_weighting"),
}

__all__ = ["__version__", "hand_arm_model", *_PUBLIC]


def hand_arm_model(name: str, glove: str | None = None, overrides=()):
    """The linear hand-arm model ``conf/hav/<name>.yaml``, bare (``glove=None``) or
    with ``conf/glove/<glove>.yaml``; see :class:`hammerstudy.models.hand_arm.HandArmModel`."""
    from .app.build_hand_arm import hand_arm_from_overrides

    return hand_arm_from_overrides(name, "none" if glove is None else glove, overrides)


def __getattr__(name: str):
    if name in _PUBLIC:
        module, attribute = _PUBLIC[name]
        value = getattr(importlib.import_module(module), attribute)
        globals()[name] = value
        return value
    if name == "results":
        return importlib.import_module("hammerstudy.results")
    raise AttributeError(f"module 'hammerstudy' has no attribute {name!r}")


def __dir__():
    return sorted([*globals(), *_PUBLIC, "results"])
