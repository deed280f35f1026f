"""hammerstudy: vibration of a percussive chipping hammer coupled with the hand-arm system.

Implements the model of S. Wang, *Vibration analysis of a hand-held percussion tool
coupled with the hand-arm system*, MASc thesis, Concordia University (2014), with
the ISO 5349-1 metrics of hand-transmitted vibration.

>>> import hammerstudy as hs                                  # doctest: +SKIP
>>> m = hs.hand_arm_model("adewusi_6dof_p75", glove="dong_air_bladder")
>>> res = hs.simulate(["tool.speed_bpm=2600", "hav=iso10068_4dof"])
"""

__version__ = "0.1.0"

from .app.build import simulate  # noqa: E402
from .app.build_hand_arm import hand_arm_from_overrides as _hand_arm_from_overrides  # noqa: E402
from .metrics import weighted_rms, wh_weighting  # noqa: E402
from .models.contact import identify_contact  # noqa: E402


def hand_arm_model(name: str, glove: str | None = None, overrides=()):
    """The linear hand-arm model ``conf/hav/<name>.yaml``, bare (``glove=None``) or
    with ``conf/glove/<glove>.yaml``; see :class:`hammerstudy.models.hand_arm.HandArmModel`."""
    return _hand_arm_from_overrides(name, "none" if glove is None else glove, overrides)


__all__ = [
    "__version__",
    "hand_arm_model",
    "identify_contact",
    "simulate",
    "weighted_rms",
    "wh_weighting",
]
