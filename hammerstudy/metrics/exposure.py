"""Daily vibration exposure and its health-risk measures (ISO 5349-1, EU 2002/44/EC).

All accelerations are frequency-weighted r.m.s. values [m/s²]; times in hours [h].

References
----------
ISO 5349-1:2001, Eq. (1) (vibration total value), Eq. (2) (daily exposure A(8)),
Annex C (dose–response: years to 10 % prevalence of finger blanching).
Directive 2002/44/EC of the European Parliament and of the Council (vibration),
Article 3 (hand-arm exposure action and limit values).
Wang (2014), §1.2 (Eq. 1.1 and the A(8) discussion).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hammerstudy.metrics.signal import _require_non_negative, _require_positive_array
from hammerstudy.models.validation import check_declared, declared

__all__ = [
    "REFERENCE_DURATION_H",
    "EU_ACTION_VALUE_M_S2",
    "EU_LIMIT_VALUE_M_S2",
    "vector_sum",
    "daily_exposure_a8",
    "time_to_reach_a8",
    "time_to_action_value_h",
    "time_to_limit_value_h",
    "years_to_10pct_blanching",
    "ExposureSettings",
    "EXPOSURE_METRICS",
    "exposure_metrics",
    "exposure_verdict",
]

REFERENCE_DURATION_H = 8.0
"""Reference duration T0 of the daily exposure A(8) [h] (ISO 5349-1, Eq. 2)."""
EU_ACTION_VALUE_M_S2 = 2.5
"""Daily exposure action value A(8) for hand-arm vibration [m/s²] (2002/44/EC, Art. 3)."""
EU_LIMIT_VALUE_M_S2 = 5.0
"""Daily exposure limit value A(8) for hand-arm vibration [m/s²] (2002/44/EC, Art. 3)."""

_MAX_DAILY_EXPOSURE_H = 24.0


def _as_output(value):
    return float(value) if np.ndim(value) == 0 else value


def vector_sum(*axes_m_s2):
    """Vibration total value ``a_hv = sqrt(a_hwx² + a_hwy² + a_hwz²)`` [m/s²].

    ISO 5349-1, Eq. (1). hammerstudy models one axis (z_h), for which
    ``a_hv = a_hwz``.

    Parameters
    ----------
    *axes_m_s2 : float or array_like
        Weighted r.m.s. acceleration of each axis [m/s²], finite and >= 0; at least
        one axis. Arrays broadcast.

    Returns
    -------
    float or numpy.ndarray
        ``a_hv`` [m/s²].
    """
    if not axes_m_s2:
        raise ValueError("axes_m_s2 is empty: must give at least one axis value")
    squares = [
        _require_non_negative(axis, f"axes_m_s2[{index}]") ** 2
        for index, axis in enumerate(axes_m_s2)
    ]
    return _as_output(np.sqrt(sum(squares)))


def daily_exposure_a8(a_hv, exposure_time_h):
    """Daily vibration exposure ``A(8) = a_hv · sqrt(T / 8 h)`` [m/s²].

    ISO 5349-1, Eq. (2).

    Parameters
    ----------
    a_hv : float or array_like
        Vibration total value [m/s²], finite and >= 0.
    exposure_time_h : float or array_like
        Daily exposure duration T [h], in [0, 24].

    Returns
    -------
    float or numpy.ndarray
        A(8) [m/s²].
    """
    acceleration = _require_non_negative(a_hv, "a_hv")
    duration = np.asarray(exposure_time_h, dtype=np.float64)
    if not (
        np.isfinite(duration).all()
        and (duration >= 0.0).all()
        and (duration <= _MAX_DAILY_EXPOSURE_H).all()
    ):
        raise ValueError(
            f"exposure_time_h = {exposure_time_h!r} is out of range: must be in [0, 24] h"
        )
    return _as_output(acceleration * np.sqrt(duration / REFERENCE_DURATION_H))


def time_to_reach_a8(a_hv, a8_target):
    """Daily exposure time [h] at which ``A(8)`` reaches ``a8_target``.

    Inverse of ISO 5349-1, Eq. (2): ``T = 8 h · (a8_target / a_hv)²``. The result may
    exceed 24 h, meaning the target is not reached within a day.

    Parameters
    ----------
    a_hv : float or array_like
        Vibration total value [m/s²], finite and > 0.
    a8_target : float or array_like
        Daily exposure to reach [m/s²], finite and > 0.

    Returns
    -------
    float or numpy.ndarray
        Exposure time [h].
    """
    acceleration = _require_positive_array(a_hv, "a_hv")
    target = _require_positive_array(a8_target, "a8_target")
    return _as_output(REFERENCE_DURATION_H * (target / acceleration) ** 2)


def time_to_action_value_h(a_hv):
    """Daily exposure time [h] to reach the EU action value A(8) = 2.5 m/s².

    Directive 2002/44/EC, Art. 3(1)(b); ``T = 8 h · (2.5 / a_hv)²``.

    Parameters
    ----------
    a_hv : float or array_like
        Vibration total value [m/s²], finite and > 0.

    Returns
    -------
    float or numpy.ndarray
        Exposure time [h].
    """
    return time_to_reach_a8(a_hv, EU_ACTION_VALUE_M_S2)


def time_to_limit_value_h(a_hv):
    """Daily exposure time [h] to reach the EU limit value A(8) = 5 m/s².

    Directive 2002/44/EC, Art. 3(1)(a); ``T = 8 h · (5 / a_hv)²``.

    Parameters
    ----------
    a_hv : float or array_like
        Vibration total value [m/s²], finite and > 0.

    Returns
    -------
    float or numpy.ndarray
        Exposure time [h].
    """
    return time_to_reach_a8(a_hv, EU_LIMIT_VALUE_M_S2)


def years_to_10pct_blanching(a8):
    """Group mean exposure [years] to 10 % prevalence of finger blanching.

    ISO 5349-1, Annex C, Eq. (C.1): ``D_y = 31.8 · A(8)^-1.06``, with A(8) in m/s²
    (7 m/s² gives 4.04 years). An empirical group relation, not a prediction for
    an individual.

    Parameters
    ----------
    a8 : float or array_like
        Daily exposure A(8) [m/s²], finite and > 0.

    Returns
    -------
    float or numpy.ndarray
        Years of exposure ``D_y``.
    """
    exposure = _require_positive_array(a8, "a8")
    return _as_output(31.8 * exposure**-1.06)


@dataclass(frozen=True)
class ExposureSettings:
    """The operator's daily use of the tool (config group ``exposure``)."""

    daily_hours: float = declared("daily exposure time of the operator", unit="h",
                                  source="ISO 5349-1 Eq. (2)", low=0.0, high=24.0,
                                  open_low=True)

    def __post_init__(self) -> None:
        check_declared(self, "exposure")


#: The exposure metrics every run reports, from its weighted handle r.m.s.
EXPOSURE_METRICS = (
    "a8_m_s2",
    "time_to_action_value_h",
    "time_to_limit_value_h",
    "years_to_10pct_blanching",
)


def exposure_metrics(a_hw_m_s2: float, settings: ExposureSettings) -> dict[str, float]:
    """A(8) at ``settings.daily_hours`` and the times and years that follow from it.

    ``a_hw_m_s2`` is the weighted r.m.s. of the one modelled axis, so ``a_hv = a_hw``
    (ISO 5349-1 Eq. 1). A tool that does not vibrate never reaches either EU value:
    its times and years are infinite. An a_hw that is not a number gives none either
    (NaN), not the verdict of a tool that does not vibrate.
    """
    a_hv = float(a_hw_m_s2)
    if math.isnan(a_hv):
        return dict.fromkeys(EXPOSURE_METRICS, math.nan)
    if not a_hv > 0.0:
        return {"a8_m_s2": 0.0, "time_to_action_value_h": math.inf,
                "time_to_limit_value_h": math.inf, "years_to_10pct_blanching": math.inf}
    a8 = daily_exposure_a8(a_hv, settings.daily_hours)
    return {
        "a8_m_s2": a8,
        "time_to_action_value_h": time_to_action_value_h(a_hv),
        "time_to_limit_value_h": time_to_limit_value_h(a_hv),
        "years_to_10pct_blanching": years_to_10pct_blanching(a8),
    }


def exposure_verdict(metrics: dict[str, float], daily_hours: float) -> str:
    """One line: ``"A(8) at 4 h: 5.2 m/s² — above the EU limit value; limit reached
    after 3.7 h"``."""
    a8 = metrics["a8_m_s2"]
    hours = f"{daily_hours:g} h"
    action, limit = metrics["time_to_action_value_h"], metrics["time_to_limit_value_h"]
    if a8 > EU_LIMIT_VALUE_M_S2:
        where = f"above the EU limit value; limit reached after {_hours(limit)}"
    elif a8 > EU_ACTION_VALUE_M_S2:
        where = (f"above the EU action value, below the limit value; action value reached "
                 f"after {_hours(action)}, limit after {_hours(limit)}")
    else:
        where = f"below the EU action value; action value reached after {_hours(action)}"
    return f"A(8) at {hours}: {a8:.2f} m/s² — {where}"


def _hours(value: float) -> str:
    if not math.isfinite(value):
        return "never"
    if value >= 24.0:
        return "more than 24 h"
    if value < 1.0:
        return f"{60.0 * value:.0f} min"
    return f"{value:.1f} h"
