"""Range checks with messages that name the field and the allowed range.

Shared by the parameter dataclasses of every model and by the config schemas, so a
bad value reads the same wherever it is caught:
``tool.mass_body_kg = -1.0 is out of range: must be > 0 kg``.
"""

from __future__ import annotations

import math

__all__ = ["describe_range", "check_range"]


def describe_range(
    low: float | None, high: float | None, *, open_low: bool = True, open_high: bool = False,
    unit: str = "",
) -> str:
    """``"> 0 kg"``, ``">= 0 and <= 300 N"``; ``"finite"`` when unbounded."""
    unit_text = f" {unit}" if unit else ""
    parts = []
    if low is not None:
        parts.append(("> " if open_low else ">= ") + f"{low:g}{unit_text}")
    if high is not None:
        parts.append(("< " if open_high else "<= ") + f"{high:g}{unit_text}")
    return " and ".join(parts) if parts else "finite"


def check_range(
    name: str,
    value: float,
    *,
    low: float | None = 0.0,
    open_low: bool = True,
    high: float | None = None,
    open_high: bool = False,
    unit: str = "",
) -> float:
    """Return ``float(value)``; raise ValueError naming ``name`` if it is not a finite
    number within the range."""
    allowed = describe_range(low, high, open_low=open_low, open_high=open_high, unit=unit)
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} = {value!r} is not a number: must be {allowed}") from None
    bad = not math.isfinite(number)
    if low is not None:
        bad |= number <= low if open_low else number < low
    if high is not None:
        bad |= number >= high if open_high else number > high
    if bad:
        raise ValueError(f"{name} = {value!r} is out of range: must be {allowed}")
    return number
