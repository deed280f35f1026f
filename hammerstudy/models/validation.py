"""Declared quantities: every parameter is one dataclass field with its unit, range and
source, and its checks follow from that declaration.

A parameter class (``ToolParameters``, ``BentArmParameters``, ``SimulationSettings``,
...) declares each field with :func:`declared` (or :func:`positive` /
:func:`non_negative`). The declaration is the one place that says what the field is:

* its description, thesis symbol and source (equation or table of Wang (2014));
* its unit and allowed range or choices;
* for the tool and workpiece, the entry of the compiled kernel's parameter vector it
  fills (``kernel="K_SB"``), so the kernel packing is derived from it.

:func:`check_declared` (called from each class's ``__post_init__``) converts and checks
every declared field, so a bad value reads the same wherever it is caught:
``tool.mass_body_kg = -1.0 is out of range: must be > 0 kg``. The Hydra schemas of
the app layer are generated from the same declarations.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from functools import cache
from typing import Any

__all__ = [
    "Quantity",
    "declared",
    "positive",
    "non_negative",
    "quantities",
    "check_declared",
    "describe_range",
    "check_range",
    "unit_hint",
    "relation_error",
]


@dataclass(frozen=True)
class Quantity:
    """What a declared field is: description, unit, thesis symbol and source, range.

    ``low``/``high`` are inclusive unless ``open_low``/``open_high``; ``choices``
    replaces the range for text fields; ``kernel`` names the entry of the kernel's
    parameter vector (:class:`hammerstudy.kernel.hammer.P`) the field fills.
    """

    description: str
    unit: str = ""
    symbol: str = ""
    source: str = ""
    low: float | None = None
    high: float | None = None
    open_low: bool = False
    open_high: bool = False
    choices: tuple[str, ...] | None = None
    kernel: str | None = None

    def allowed(self) -> str:
        """The allowed values as text: ``"> 0 kg"``, ``"one of 'a', 'b'"``."""
        if self.choices:
            return "one of " + ", ".join(repr(c) for c in self.choices)
        return describe_range(self.low, self.high, open_low=self.open_low,
                              open_high=self.open_high, unit=self.unit)


def declared(
    description: str,
    *,
    unit: str = "",
    symbol: str = "",
    source: str = "",
    low: float | None = None,
    high: float | None = None,
    open_low: bool = False,
    open_high: bool = False,
    choices: Sequence[str] | None = None,
    kernel: str | None = None,
    default: Any = dataclasses.MISSING,
) -> Any:
    """A dataclass field carrying its :class:`Quantity` in ``metadata["quantity"]``."""
    quantity = Quantity(description, unit, symbol, source, low, high, open_low, open_high,
                        None if choices is None else tuple(choices), kernel)
    return dataclasses.field(default=default, metadata={"quantity": quantity})


def positive(description: str, unit: str = "", **kwargs: Any) -> Any:
    """A declared field that must be ``> 0``."""
    return declared(description, unit=unit, low=0.0, open_low=True, **kwargs)


def non_negative(description: str, unit: str = "", **kwargs: Any) -> Any:
    """A declared field that must be ``>= 0``."""
    return declared(description, unit=unit, low=0.0, **kwargs)


@cache
def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def quantities(cls: type | object) -> dict[str, Quantity]:
    """``{field name: Quantity}`` of the declared fields of a dataclass (or instance)."""
    cls = cls if isinstance(cls, type) else type(cls)
    return {f.name: f.metadata["quantity"] for f in dataclasses.fields(cls)
            if "quantity" in f.metadata}


def field_types(cls: type) -> dict[str, Any]:
    """The resolved type annotations of a dataclass's fields."""
    return dict(_hints(cls))


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) or (
        type(value).__module__ == "numpy" and hasattr(value, "dtype")
        and value.dtype.kind in "iuf"
    )


def _convert(name: str, value: Any, kind: Any, quantity: Quantity) -> Any:
    """``value`` as the field's type, or a one-line ValueError naming ``name``."""
    allowed = quantity.allowed()
    if kind is bool:
        if not isinstance(value, bool) and not (
            type(value).__module__ == "numpy" and getattr(value, "dtype", None) is not None
            and value.dtype.kind == "b"
        ):
            raise ValueError(f"{name} = {value!r} is not allowed: must be true or false")
        return bool(value)
    if kind is str:
        if not isinstance(value, str):
            raise ValueError(f"{name} = {value!r} is not allowed: must be {allowed}")
        if quantity.choices and value not in quantity.choices:
            raise ValueError(f"{name} = {value!r} is not allowed: must be {allowed}")
        return value
    if kind is int:
        if not _is_number(value) or float(value) != math.floor(float(value)):
            raise ValueError(f"{name} = {value!r} is not allowed: must be an integer, "
                             f"{allowed}")
        number = int(value)
        check_range(name, number, low=quantity.low, high=quantity.high,
                    open_low=quantity.open_low, open_high=quantity.open_high,
                    unit=quantity.unit)
        return number
    if kind is float:
        if not _is_number(value):
            raise ValueError(f"{name} = {value!r} is not a number: must be {allowed}")
        return check_range(name, value, low=quantity.low, high=quantity.high,
                           open_low=quantity.open_low, open_high=quantity.open_high,
                           unit=quantity.unit)
    if typing.get_origin(kind) is tuple:
        item_kind = typing.get_args(kind)[0]
        what = "names, each " if item_kind is str else "numbers "
        if isinstance(value, str | bytes) or not isinstance(value, Iterable):
            raise ValueError(f"{name} = {value!r} is not allowed: must be a list of "
                             f"{what}{allowed}")
        items = list(value)
        if not items:
            raise ValueError(f"{name} = [] is not allowed: must be a non-empty list of "
                             f"{what}{allowed}")
        return tuple(_convert(f"{name}[{i}]", v, item_kind, quantity)
                     for i, v in enumerate(items))
    raise TypeError(f"{name}: no conversion for declared type {kind!r}")  # pragma: no cover


def check_declared(obj: Any, prefix: str = "") -> None:
    """Convert and check every declared field of the dataclass instance ``obj`` in
    place (frozen dataclasses included); the message names ``prefix.field``."""
    hints = _hints(type(obj))
    for f in dataclasses.fields(obj):
        quantity = f.metadata.get("quantity")
        if quantity is None:
            continue
        name = f"{prefix}.{f.name}" if prefix else f.name
        value = _convert(name, getattr(obj, f.name), hints[f.name], quantity)
        object.__setattr__(obj, f.name, value)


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
    number within the range.

    The message names the bound the value breaks (``must be > 0 kg`` for -1, ``must be
    <= 100 kg`` for 1e300), and the whole range for a value that is not finite."""
    allowed = describe_range(low, high, open_low=open_low, open_high=open_high, unit=unit)
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} = {value!r} is not a number: must be {allowed}") from None
    if not math.isfinite(number):
        raise ValueError(f"{name} = {value!r} is out of range: must be a finite number, "
                         f"{allowed}")
    if low is not None and (number <= low if open_low else number < low):
        side = describe_range(low, None, open_low=open_low, unit=unit)
        raise ValueError(f"{name} = {value!r} is out of range: must be {side}")
    if high is not None and (number >= high if open_high else number > high):
        side = describe_range(None, high, open_high=open_high, unit=unit)
        raise ValueError(f"{name} = {value!r} is out of range: must be {side}"
                         + unit_hint(name, number, unit, high))
    return number


#: A length [m] or area [m²] at least this large in a key of the tool (whose parts are
#: centimetres long) was most likely typed in millimetres (mm²).
_MM_LENGTH_M = 1.0
_MM_AREA_M2 = 1.0e-2


def unit_hint(name: str, value: float, unit: str, high: float | None = None) -> str:
    """``"; the unit is m: 4 is 4 m (4 mm is tool.orifice_diameter_m=0.004)"`` for a
    length of 1 m or more (an area of 0.01 m² or more), the size of a value typed in
    millimetres (mm²), when the value in metres would be allowed (``<= high``);
    ``""`` otherwise."""
    for si, small, symbol, scale in (("m", _MM_LENGTH_M, "m", 1e-3),
                                     ("m^2", _MM_AREA_M2, "m²", 1e-6)):
        converted = value * scale
        if unit == si and abs(value) >= small and (high is None or converted <= high):
            return (f"; the unit is {symbol}: {value:g} is {value:g} {symbol} ({value:g} "
                    f"m{symbol} is {name}={converted:g})")
    return ""


def relation_error(obj: Any, prefix: str, name: str, relation: str, other: str,
                   why: str = "") -> ValueError:
    """The one-line error of a relation between two declared fields of ``obj`` that does
    not hold: both keys with their values, units and allowed ranges, the reason
    (``why``) and, for a length or area the size of millimetres, the unit it is in::

        tool.orifice_diameter_m = 4 m must be below tool.bushing_length_m = 0.033 m (the
        orifice lies in the bushing); tool.orifice_diameter_m is in m, allowed > 0 m and
        <= 10 m; the unit is m: 4 is 4 m (4 mm is tool.orifice_diameter_m=0.004)
    """
    declared_ = quantities(obj)

    def key(field: str) -> tuple[str, str, Quantity]:
        q = declared_[field]
        value = getattr(obj, field)
        unit = f" {q.unit}" if q.unit else ""
        return f"{prefix}.{field}", f"{value:g}{unit}", q

    a, a_value, qa = key(name)
    b, b_value, qb = key(other)
    text = f"{a} = {a_value} {relation} {b} = {b_value}" + (f" ({why})" if why else "")
    for field, full, q in ((name, a, qa), (other, b, qb)):
        hint = unit_hint(full, float(getattr(obj, field)), q.unit, q.high)
        if hint or field == name:
            text += f"; {full} is in {q.unit or 'no unit'}, allowed {q.allowed()}{hint}"
    return ValueError(text)
