"""Daily vibration exposure and its health-risk measures (ISO 5349-1, EU 2002/44/EC).

All accelerations are frequency-weighted r.m.s. values [m/s²]; times in hours [h].

The model gives one axis (``z_h``, along the tool). ISO 5349-1 (on measurements in fewer
than three axes) estimates the vibration total value from the axis of greatest
vibration with a multiplying factor between 1.0 and 1.7, reported with the value:
``a_hv = exposure.axis_factor · a_hw`` (:class:`ExposureSettings`). Every exposure
metric here is of that ``a_hv``.

:func:`exposure_class` is the one place that decides a verdict against the EU values;
:func:`laboratory_validation` the model's error against the laboratory (thesis Table
4.5), read from the thesis's tables shipped with the package.

References
----------
ISO 5349-1:2001, Eq. (1) (vibration total value), Eq. (2) (daily exposure A(8)),
measurements in one or two axes (the multiplying factor 1.0 to 1.7, reported with its
justification),
Annex C (dose–response: years to 10 % prevalence of finger blanching).
Directive 2002/44/EC of the European Parliament and of the Council (vibration),
Article 3 (hand-arm exposure action and limit values).
Wang (2014), §1.2 (Eq. 1.1 and the A(8) discussion).
"""

from __future__ import annotations

import csv
import functools
import math
from dataclasses import dataclass

import numpy as np

from hammerstudy.data import thesis_tables_csv
from hammerstudy.metrics.signal import _require_non_negative, _require_positive_array
from hammerstudy.models.validation import check_declared, declared, quantities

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
    "axis_factor_range",
    "EXPOSURE_METRICS",
    "exposure_metrics",
    "BELOW_ACTION",
    "ABOVE_ACTION",
    "ABOVE_LIMIT",
    "EXPOSURE_CLASSES",
    "exposure_class",
    "LaboratoryValidation",
    "laboratory_validation",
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

    ISO 5349-1, Eq. (1). hammerstudy models one axis (z_h) and estimates a_hv from it
    with ``exposure.axis_factor`` (:func:`exposure_metrics`).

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
    """The operator's daily use of the tool and how the one modelled axis stands for the
    vibration total value (config section ``exposure``; the values and their reasons
    are in ``conf/config.yaml``, the factor's justification in docs/model.md)."""

    daily_hours: float = declared("daily exposure time of the operator", unit="h",
                                  source="ISO 5349-1 Eq. (2)", low=0.0, high=24.0,
                                  open_low=True)
    axis_factor: float = declared(
        "multiplying factor from the one modelled axis to the vibration total value "
        "(a_hv = axis_factor x a_hw)", source="ISO 5349-1, one or two measured axes (1.0 to "
        "1.7); docs/model.md#exposure-and-health-risk", low=1.0, high=1.7)

    def __post_init__(self) -> None:
        check_declared(self, "exposure")


def axis_factor_range() -> tuple[float, float]:
    """The two ends of the allowed ``exposure.axis_factor``, (1.0, 1.7), from its
    declaration (ISO 5349-1)."""
    q = quantities(ExposureSettings)["axis_factor"]
    return float(q.low), float(q.high)


#: The exposure metrics every run reports, from its weighted handle r.m.s.
EXPOSURE_METRICS = (
    "a8_m_s2",
    "time_to_action_value_h",
    "time_to_limit_value_h",
    "years_to_10pct_blanching",
)


def exposure_metrics(a_hw_m_s2: float, settings: ExposureSettings) -> dict[str, float]:
    """A(8) at ``settings.daily_hours`` and the times and years that follow from it, of
    the vibration total value ``a_hv = settings.axis_factor · a_hw`` (ISO 5349-1 Eq. 1
    estimated from the one modelled axis).

    A tool that does not vibrate never reaches either EU value: its times and years are
    infinite. An a_hw that is not a number gives none either (NaN), not the verdict of
    a tool that does not vibrate.
    """
    a_hv = settings.axis_factor * float(a_hw_m_s2)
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


#: The verdict classes of a daily exposure A(8) against the EU values (2002/44/EC):
#: a value is "above" only once it exceeds the value (Art. 3 acts when a value is
#: exceeded), so A(8) = 2.5 m/s² exactly is below the action value.
BELOW_ACTION = "below the action value"
ABOVE_ACTION = "above the action value"
ABOVE_LIMIT = "above the limit value"
EXPOSURE_CLASSES = (BELOW_ACTION, ABOVE_ACTION, ABOVE_LIMIT)


def exposure_class(a8_m_s2: float) -> str:
    """The verdict class of a daily exposure A(8) [m/s²]: one of
    :data:`EXPOSURE_CLASSES` (> 5 m/s²: above the limit value; > 2.5 m/s²: above the
    action value; else below it). The one place the EU values decide a verdict; a
    value that is not a number has none (ValueError)."""
    a8 = float(a8_m_s2)
    if math.isnan(a8):
        raise ValueError("a8_m_s2 is not a number: it has no exposure verdict")
    if a8 > EU_LIMIT_VALUE_M_S2:
        return ABOVE_LIMIT
    if a8 > EU_ACTION_VALUE_M_S2:
        return ABOVE_ACTION
    return BELOW_ACTION


@dataclass(frozen=True)
class LaboratoryValidation:
    """The model against the laboratory: weighted (``a_hw``) and unweighted handle
    r.m.s. [m/s²] of the thesis's model and of the laboratory, Wang (2014) Table 4.5
    (the laboratory: the mean of trials 2 and 3 of Table 4.2, 1830 bpm, 78 N push;
    the model: the thesis's tool with the hand-arm model ``hand``)."""

    hand: str
    lab_a_hw_m_s2: float
    model_a_hw_m_s2: float
    lab_rms_m_s2: float
    model_rms_m_s2: float

    @property
    def a_hw_ratio(self) -> float:
        """The laboratory ratio, laboratory a_hw over the model's: what a model a_hw is
        multiplied by to read as the laboratory would have measured it."""
        return self.lab_a_hw_m_s2 / self.model_a_hw_m_s2

    @property
    def a_hw_error(self) -> float:
        """The model's relative error in a_hw against the laboratory (+0.33: 33 % high)."""
        return self.model_a_hw_m_s2 / self.lab_a_hw_m_s2 - 1.0

    @property
    def rms_error(self) -> float:
        """The model's relative error in the unweighted handle r.m.s."""
        return self.model_rms_m_s2 / self.lab_rms_m_s2 - 1.0


#: Table 4.5's row of the laboratory, and of the thesis's model with the hand-arm model
#: its Chapter 4 uses throughout (and the package's default ``hav``).
_LAB_CASE = "lab_mean_trials_2_3"
_MODEL_CASE = "adewusi_6dof_p75"


@functools.cache
def laboratory_validation() -> LaboratoryValidation:
    """The model's validation error against the laboratory, read from the thesis's
    Table 4.5 in ``hammerstudy/data/thesis_tables.csv`` (the one place the laboratory
    ratio comes from)."""
    values: dict[tuple[str, str], float] = {}
    for row in csv.DictReader(thesis_tables_csv().splitlines()):
        if row["table"] == "4.5":
            values[(row["case"], row["quantity"])] = float(row["value"])
    try:
        return LaboratoryValidation(
            hand=_MODEL_CASE,
            lab_a_hw_m_s2=values[(_LAB_CASE, "handle_acc_hw_rms")],
            model_a_hw_m_s2=values[(_MODEL_CASE, "handle_acc_hw_rms")],
            lab_rms_m_s2=values[(_LAB_CASE, "handle_acc_rms")],
            model_rms_m_s2=values[(_MODEL_CASE, "handle_acc_rms")])
    except KeyError as missing:  # pragma: no cover - the shipped table has them
        raise ValueError(f"thesis_tables.csv: Table 4.5 has no {missing} row") from None
