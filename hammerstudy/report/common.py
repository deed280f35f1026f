"""Helpers shared by the reports: Markdown tables, number formatting, figures, the
factor table, metric checks, and what a column *is*.

Every report writes into one output directory and returns the path of its
``report.md``, whose images are linked relatively, so the directory can be moved or
published as a whole. No report module knows Hydra or the model: they take analysis
results of :mod:`hammerstudy.study.sensitivity` or a plain results frame.

Labels
------
:func:`column_info` / :func:`column_label` say what a store column or factor is in
words and units, so no axis, legend or table header shows a raw key:

* ``cfg.<group>.<field>`` and design factors ``<group>.<field>``: the parameter's
  declaration (:func:`hammerstudy.models.validation.quantities` of the class that
  :data:`hammerstudy.sim.case.GROUPS` names), e.g. ``"blow rate [bpm]"``;
* metrics: the catalogue (:func:`hammerstudy.sim.catalogue.axis_label`), e.g.
  ``"handle a_hw [m/s²]"``;
* ``group.<g>``: the option group (``"hand-arm model"``), whose options
  :func:`variant_label` names in words (``"6-DOF bent arm, 75 N push"``).

Unknown names fall back to themselves.

Plots show some SI units in a handier one (:data:`DISPLAY_UNITS`: pressures in kPa,
lengths in mm, areas in mm²): :func:`display_unit` gives the unit and the factor a
value is multiplied by, :func:`display_label` / :func:`display_scale` the same for a
column, so the tables keep the stored SI values and the plots read "P_UC max [kPa]"
with ticks 250, 300, … instead of a "1e5" multiplier; :func:`plain_axes` turns off
matplotlib's offset and scientific-notation tick text on every axis of a figure.
:func:`short_description` cuts a study file's description to one line for the plots'
titles, which :func:`title_figure` sets (the study id, when given, in small grey type
below the plot).

:data:`REGIME_STYLE` gives each regime its colour, marker and legend name,
:data:`ORBIT_NAMES` every orbit label its words and :data:`ORBIT_STYLE` the mark of the
non-periodic orbits (:data:`MARKED_ORBITS`: quasi-periodic, chaotic, unstable and not
converged, measured as
long-run means) on the maps; :func:`regime_share_lines` is a section the design and
grid reports share (the exposure section is :mod:`hammerstudy.report.exposure`, the
regime map :mod:`hammerstudy.report.regime_map`).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import re
import typing
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

__all__ = [
    "check_metrics", "META_COLUMNS", "PLOTTED_STATUSES", "DIGITS", "factor_info", "factor_lines",
    "finite", "fmt_g", "fmt_pm", "rounded_pair", "UNCERTAINTY_DIGITS", "md", "md_table", "fmt_num",
    "pyplot", "save_figure", "select_rows", "slug",
    "unique_slugs",
    "ColumnInfo", "column_info", "column_label", "short_label", "named", "pretty_unit", "fmt_value",
    "GROUP_NAMES", "VARIANT_NAMES", "variant_label", "variant_columns", "variant_groups",
    "REGIME_NAMES", "REGIME_MEANINGS", "ORBIT_MEANINGS", "REGIME_STYLE", "regime_style",
    "ORBIT_NAMES", "ORBIT_STYLE", "MARKED_ORBITS", "orbit_name", "orbit_style",
    "regime_guide", "regime_share_lines", "working_mask", "labels_of", "borderline_mask",
    "borderline_line",
    "DISPLAY_UNITS", "display_unit", "display_label", "display_scale", "plain_axes",
    "TITLE_CHARS", "short_description", "title_figure",
]

#: Record columns that are bookkeeping, never metrics (see the runner).
META_COLUMNS = ("sample_index", "status", "error", "kind")
#: Row statuses whose metrics a grid report plots (the store's ``ok`` and
#: ``weak-regime``; ``failed`` rows have none).
PLOTTED_STATUSES = ("ok", "weak-regime")

DIGITS = 3


# --------------------------------------------------------------------------------------
# small helpers
# --------------------------------------------------------------------------------------
def check_metrics(requested: Iterable[str], available: Iterable[str]) -> None:
    """Raise a one-line ``ValueError`` if any of ``requested`` is not in ``available``.

    ``unknown metric 'x' in report: available metrics are a, b, c``.
    """
    available = list(available)
    unknown = [m for m in requested if m not in available]
    if not unknown:
        return
    avail = ", ".join(map(str, available)) if available else "(none)"
    if len(unknown) == 1:
        head = f"unknown metric {unknown[0]!r}"
    else:
        head = "unknown metrics " + ", ".join(repr(m) for m in unknown)
    raise ValueError(f"{head} in report: available metrics are {avail}")


def select_rows(
    requested: Sequence[str] | None, available: Sequence[str], what: str = "metrics"
) -> list[str]:
    if requested is None:
        return list(available)
    if isinstance(requested, str):
        requested = [requested]
    requested = list(requested)
    if not requested:
        raise ValueError(f"{what}: no metric requested")
    check_metrics(requested, available)
    return list(dict.fromkeys(requested))


def slug(name: str) -> str:
    """A file-name-safe form of a metric/factor name (dots and dashes kept)."""
    s = re.sub(r"[^\w.\-]+", "_", str(name)).strip("._")
    return s or "unnamed"


def unique_slugs(names: Sequence[str]) -> dict[str, str]:
    out: dict[str, str] = {}
    used: set[str] = set()
    for n in names:
        base = s = slug(n)
        k = 2
        while s in used:
            s = f"{base}_{k}"
            k += 1
        used.add(s)
        out[n] = s
    return out


def md(text: Any) -> str:
    """Escape a value for a Markdown table cell."""
    return str(text).replace("|", r"\|").replace("\n", " ")


def md_table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> list[str]:
    lines = ["| " + " | ".join(md(h) for h in header) + " |"]
    lines.append("|" + "|".join("---" for _ in header) + "|")
    lines += ["| " + " | ".join(md(c) for c in row) + " |" for row in rows]
    return lines


def finite(x: Any) -> bool:
    try:
        return math.isfinite(float(x))
    except (TypeError, ValueError):
        return False


def fmt_num(x: Any, digits: int = DIGITS) -> str:
    return f"{float(x):.{digits}f}" if finite(x) else "n/a"


def fmt_g(x: Any) -> str:
    return f"{float(x):.4g}" if finite(x) else "n/a"


#: Significant digits of an uncertainty (a half-width) in :func:`fmt_pm`.
UNCERTAINTY_DIGITS = 2


def rounded_pair(value: Any, half_width: Any) -> tuple[str, str]:
    """``(value, half-width)`` as texts rounded together: the half-width to
    :data:`UNCERTAINTY_DIGITS` significant digits and the value to the same decimal
    place (``3.40712, 0.05863`` → ``("3.407", "0.059")``); without a positive finite
    half-width, the value by :func:`fmt_g` and ``""``."""
    if not finite(value):
        return "n/a", ""
    if not (finite(half_width) and float(half_width) > 0):
        return fmt_g(value), ""
    v, h0 = float(value), float(half_width)
    place = UNCERTAINTY_DIGITS - 1 - math.floor(math.log10(h0))
    h = round(h0, place)
    if math.floor(math.log10(h)) != math.floor(math.log10(h0)):
        place -= 1  # 0.0996 rounds up to 0.10: one digit fewer
        h = round(h0, place)
    decimals = max(place, 0)
    return f"{round(v, place):.{decimals}f}", f"{h:.{decimals}f}"


def fmt_pm(value: Any, half_width: Any, unit: str = "") -> str:
    """A value rounded to its uncertainty (:func:`rounded_pair`): ``3.40712, 0.05863``
    → ``"3.407 ± 0.059"``, ``1755.3, 23.4`` → ``"1755 ± 23"``, ``483007, 1234`` →
    ``"483000 ± 1200"``; without a positive finite half-width, the value alone. The one
    place every report rounds a value with its interval."""
    text, half = rounded_pair(value, half_width)
    tail = f" {unit}" if unit and text != "n/a" else ""
    return f"{text} ± {half}{tail}" if half else f"{text}{tail}"


def pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig: Any, path: Path) -> Path:
    plt = pyplot()
    fig.tight_layout()
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)
    return path


def factor_info(factors: Iterable[Any] | None) -> list[dict[str, Any]]:
    """Factors given as :class:`~hammerstudy.study.design.Factor`, mappings
    (``name, low, high[, scale, units]``), ``(name, low, high[, units])`` tuples or
    bare names → uniform dicts."""
    out = []
    for i, f in enumerate(factors or ()):
        if isinstance(f, str):
            d: dict[str, Any] = {"name": f}
        elif isinstance(f, Mapping):
            d = dict(f)
        elif isinstance(f, tuple | list):
            d = dict(zip(("name", "low", "high", "units"), f, strict=False))
        elif hasattr(f, "name"):
            d = {
                k: getattr(f, k)
                for k in ("name", "low", "high", "scale", "units", "unit")
                if hasattr(f, k)
            }
        else:
            raise ValueError(f"factors[{i}]: expected a Factor, mapping or name, got {f!r}")
        if "name" not in d:
            raise ValueError(f"factors[{i}]: no 'name' in {f!r}")
        if "units" not in d and "unit" in d:
            d["units"] = d.pop("unit")
        out.append(d)
    return out


def factor_lines(factors: list[dict[str, Any]]) -> list[str]:
    """The factor table: what each factor is (words, symbol, unit from its
    declaration), its key and its range."""
    if not factors:
        return []
    rows = []
    for d in factors:
        info = column_info(d["name"], unit=d.get("units"))
        rows.append(
            (
                info.name,
                f"`{d['name']}`",
                info.symbol,
                fmt_g(d["low"]) if "low" in d else "",
                fmt_g(d["high"]) if "high" in d else "",
                d.get("scale", "linear") if "low" in d else "",
                info.unit,
                info.source,
            )
        )
    keep = [i for i in range(8) if i in (0, 1, 6) or any(r[i] for r in rows)]
    header = ("factor", "key", "symbol", "low", "high", "scale", "unit", "source")
    return [
        "",
        "Factors (sampled uniformly on [low, high]; log: uniform in log10):",
        "",
        *md_table([header[i] for i in keep], [[r[i] for i in keep] for r in rows]),
    ]


# --------------------------------------------------------------------------------------
# what a column is: labels and units
# --------------------------------------------------------------------------------------
_SUPERSCRIPT = str.maketrans("0123456789-", "⁰¹²³⁴⁵⁶⁷⁸⁹⁻")
_ITEM = re.compile(r"^(.*)\[(\d+)\]$")


def pretty_unit(unit: str) -> str:
    """``"m/s^2"`` → ``"m/s²"``, ``"kg m^2"`` → ``"kg m²"`` (powers as superscripts)."""
    return re.sub(r"\^(-?\d+)", lambda m: m.group(1).translate(_SUPERSCRIPT), str(unit or ""))


@dataclass(frozen=True)
class ColumnInfo:
    """What a column or factor is: ``name`` in words, ``unit``, the long
    ``description``, thesis ``symbol`` and ``source`` (empty when not known)."""

    key: str
    name: str
    unit: str = ""
    description: str = ""
    symbol: str = ""
    source: str = ""

    @property
    def label(self) -> str:
        """``"blow rate [bpm]"`` (no brackets without a unit)."""
        return f"{self.name} [{self.unit}]" if self.unit else self.name


#: What the option groups (``group.<g>`` columns) are.
GROUP_NAMES = {
    "hav": "hand-arm model",
    "glove": "glove",
    "tool": "tool",
    "workpiece": "workpiece",
    "solver": "integrator",
    "study": "study kind",
}

#: The shipped options of each group in words (unknown options keep their name).
VARIANT_NAMES: dict[str, dict[str, str]] = {
    "hav": {
        "adewusi_6dof_p75": "6-DOF bent arm, 75 N push",
        "adewusi_6dof_p50": "6-DOF bent arm, 50 N push",
        "iso10068_4dof": "4-DOF ISO 10068",
        "reynolds_soedel_1dof": "1-DOF Reynolds & Soedel",
        "none": "rigid hand (no hand-arm model)",
    },
    "glove": {"dong_air_bladder": "air-bladder glove", "none": "bare hand"},
    "tool": {"bosch_11313evs": "Bosch 11313 EVS"},
    "workpiece": {"energy_dissipator": "steel-ball energy dissipator"},
    "solver": {"dopri5": "Dormand-Prince 5(4), adaptive", "rk4": "RK4, fixed step"},
}

_SPECIAL = {
    "status": ColumnInfo("status", "run status"),
    "regime": ColumnInfo("regime", "regime"),
    "orbit": ColumnInfo("orbit", "orbit"),
    "sample_index": ColumnInfo("sample_index", "design row"),
}


@functools.cache
def _group_classes() -> dict[str, tuple[type, ...]]:
    """Config prefix → the parameter classes that can fill it (every hand-arm kind
    for ``hav``), from :data:`~hammerstudy.sim.case.GROUPS` and the Case annotations."""
    from ..sim.case import GROUPS, Case

    hints = typing.get_type_hints(Case)
    out: dict[str, tuple[type, ...]] = {}
    for prefix, attr in GROUPS.items():
        kind = hints.get(attr)
        args = typing.get_args(kind) or (kind,)
        out[prefix] = tuple(a for a in args if isinstance(a, type) and dataclasses.is_dataclass(a))
    return out


def _declaration(key: str):
    """``(Quantity, item index or None)`` of a ``cfg.<group>.<field>[i]`` or
    ``<group>.<field>`` key, or None."""
    from ..models.validation import quantities

    k = key[4:] if key.startswith("cfg.") else key
    item = None
    m = _ITEM.match(k)
    if m:
        k, item = m.group(1), int(m.group(2))
    group, _, name = k.partition(".")
    if not name or "." in name:
        return None
    for cls in _group_classes().get(group, ()):
        q = quantities(cls).get(name)
        if q is not None:
            return q, item
    return None


def _short(description: str) -> str:
    """The description as a label: without a trailing parenthetical remark
    (``"blow rate (crank speed)"`` → ``"blow rate"``), and a long one cut at its first
    ``":"`` or ``";"`` (``"how the measured cycle is reached: 'orbit' ..."`` → ``"how
    the measured cycle is reached"``)."""
    text = re.sub(r"\s*\([^()]*\)\s*$", "", description).strip() or description
    if len(text) > 40:
        text = re.split(r"[:;] ", text, maxsplit=1)[0]
    return text


@functools.lru_cache(maxsize=4096)
def _column_info(key: str, unit: str | None) -> ColumnInfo:
    from ..sim.catalogue import METRICS

    if key in METRICS:
        m = METRICS[key]
        return ColumnInfo(key, m.label, pretty_unit(m.unit), m.description)
    if key in _SPECIAL:
        return _SPECIAL[key]
    if key.startswith("group."):
        group = key[len("group."):]
        return ColumnInfo(key, GROUP_NAMES.get(group, group))
    found = _declaration(key)
    if found is not None:
        q, item = found
        name = _short(q.description)
        symbol = q.symbol
        if item is not None:
            name = f"{name}, item {item + 1}"
            symbol = ""
        return ColumnInfo(key, name, pretty_unit(q.unit or unit or ""), q.description, symbol,
                          q.source)
    return ColumnInfo(key, key, pretty_unit(unit or ""))


def column_info(key: str, unit: str | None = None) -> ColumnInfo:
    """What the column or factor ``key`` is (see the module doc); ``unit`` is used
    when the key has no declaration (e.g. the ``units`` of a test factor)."""
    return _column_info(str(key), unit or None)


def column_label(key: str, unit: str | None = None) -> str:
    """``"blow rate [bpm]"``, ``"handle a_hw [m/s²]"``, ``"hand-arm model"``."""
    return column_info(key, unit).label


def short_label(key: str) -> str:
    """The words without the unit: ``"blow rate"``."""
    return column_info(key).name


def named(key: str, unit: str | None = None) -> str:
    """``"blow rate (`tool.speed_bpm`)"``, or just ``"`x1`"`` for a key without words."""
    name = column_info(key, unit).name
    return f"{name} (`{key}`)" if name != key else f"`{key}`"


def variant_label(column: str, option: Any) -> str:
    """An option of a ``group.<g>`` column in words (``adewusi_6dof_p75`` → ``"6-DOF
    bent arm, 75 N push"``); unknown options, and values of other columns, as they are."""
    group = str(column).removeprefix("group.")
    return VARIANT_NAMES.get(group, {}).get(str(option), str(option))


def variant_columns(frame: pd.DataFrame, exclude: Iterable[str] = ("group.study",)) -> list[str]:
    """The ``group.<g>`` columns whose option varies over the frame's rows."""
    skip = set(exclude)
    return [c for c in frame.columns if str(c).startswith("group.") and c not in skip
            and frame[c].astype(object).where(frame[c].notna(), "").nunique() > 1]


def variant_groups(frame: pd.DataFrame, vcols: Sequence[str]) -> list[tuple[str, pd.Series]]:
    """One ``(name, row mask)`` per combination of the ``vcols`` options, in order of
    appearance, named in words (``"6-DOF bent arm, 75 N push, bare hand"``)."""
    vcols = list(vcols)
    keys = frame[vcols].astype(object).where(frame[vcols].notna(), "none")
    return [(", ".join(variant_label(c, v) for c, v in zip(vcols, combo, strict=True)),
             (keys == pd.Series(combo, index=vcols)).all(axis=1))
            for combo in dict.fromkeys(keys.itertuples(index=False, name=None))]


def fmt_value(value: Any, unit: str = "") -> str:
    """A level with its unit: ``"1300 bpm"``, ``"0.00475 m"``, ``"none"``."""
    if isinstance(value, bool | np.bool_):
        text = "yes" if value else "no"
    elif isinstance(value, int | float | np.number):
        text = fmt_g(value)
    else:
        return str(value)
    return f"{text} {unit}" if unit else text


# --------------------------------------------------------------------------------------
# what an axis shows: display units, plain tick labels, titles
# --------------------------------------------------------------------------------------
#: SI units that the plots show in another unit: unit (as :func:`pretty_unit` writes
#: it) → ``(display unit, factor a value in the SI unit is multiplied by)``.
DISPLAY_UNITS: dict[str, tuple[str, float]] = {
    "Pa": ("kPa", 1e-3),
    "m": ("mm", 1e3),
    "m²": ("mm²", 1e6),
}


def display_unit(unit: str | None) -> tuple[str, float]:
    """``(unit shown on an axis, scale)`` of a value in ``unit``: ``"Pa"`` → ``("kPa",
    1e-3)``, ``"m"`` → ``("mm", 1e3)``, ``"m^2"`` → ``("mm²", 1e6)``; other units as
    they are (written by :func:`pretty_unit`) with scale 1."""
    u = pretty_unit(unit or "").strip()
    return DISPLAY_UNITS.get(u, (u, 1.0))


def display_label(key: str, unit: str | None = None) -> str:
    """:func:`column_label` in the display unit: ``"P_UC max [kPa]"``, ``"upper orifice
    diameter [mm]"``, ``"blow rate [bpm]"``."""
    info = column_info(key, unit)
    shown, _ = display_unit(info.unit)
    return f"{info.name} [{shown}]" if shown else info.name


def display_scale(key: str, unit: str | None = None) -> float:
    """What a stored value of column ``key`` is multiplied by to be plotted against
    :func:`display_label` (1e-3 for Pa, 1e3 for m, 1e6 for m², else 1)."""
    return display_unit(column_info(key, unit).unit)[1]


def _plain_number(x: float, _pos: Any = None) -> str:
    return f"{x:.6g}" if finite(x) else ""


@functools.cache
def _plain_log_formatter():
    from matplotlib.ticker import LogFormatter

    class PlainLogFormatter(LogFormatter):
        """A log axis labelled ``0.1, 0.2, 1, 10`` (no ``10⁻¹`` or ``1e+04``)."""

        def _num_to_string(self, x, vmin, vmax):
            return _plain_number(x)

    return PlainLogFormatter


def plain_axes(fig_or_ax: Any) -> None:
    """No offset (``"1e6"``, ``"+1.013e5"``) and no scientific notation on any axis of a
    figure (or of one axes): linear axes keep their ScalarFormatter without offset or
    multiplier; log axes are labelled with plain numbers (``0.2``, ``1``, ``1000``);
    categorical and fixed tick labels are left as they are."""
    from matplotlib.ticker import LogFormatter, ScalarFormatter

    axes = getattr(fig_or_ax, "axes", None)
    if not isinstance(axes, list):
        axes = [fig_or_ax]
    plain_log = _plain_log_formatter()
    for ax in axes:
        for axis in (ax.xaxis, ax.yaxis):
            for get, set_, minor in ((axis.get_major_formatter, axis.set_major_formatter,
                                      False),
                                     (axis.get_minor_formatter, axis.set_minor_formatter,
                                      True)):
                fmt = get()
                if isinstance(fmt, ScalarFormatter):
                    fmt.set_useOffset(False)
                    fmt.set_scientific(False)
                elif isinstance(fmt, LogFormatter) and not isinstance(fmt, plain_log):
                    set_(plain_log(base=getattr(fmt, "_base", 10.0),
                                   labelOnlyBase=fmt.labelOnlyBase if minor else False,
                                   minor_thresholds=getattr(fmt, "minor_thresholds", None)))


#: A plot's title holds at most this many characters of the study's description.
TITLE_CHARS = 80


def short_description(text: Any, limit: int = TITLE_CHARS) -> str:
    """A study file's description as one line of at most ``limit`` characters: white
    space (newlines too) collapsed, cut at a word boundary with ``"…"`` when longer."""
    line = " ".join(str(text or "").split())
    if len(line) <= limit:
        return line
    cut = line[: limit - 1]
    if " " in cut[limit // 2:]:
        cut = cut[: cut.rindex(" ")]
    return cut.rstrip(" ,;:.-–") + "…"


def title_figure(fig: Any, description: str = "", study_id: str = "") -> None:
    """Title ``fig`` with the study's description (:func:`short_description`, bold, above
    the axes' own titles) and, when given, the study id in small grey type at the bottom
    right; nothing without a description."""
    text = short_description(description)
    if not text:
        return
    fig.suptitle(text, fontsize=11, fontweight="bold")
    if study_id:
        fig.text(0.995, 0.002, f"study {study_id}", fontsize=7, color="0.45", ha="right",
                 va="bottom")


# --------------------------------------------------------------------------------------
# regimes and orbits
# --------------------------------------------------------------------------------------
#: Regime labels in words (legends).
REGIME_NAMES = {
    "working": "working cycle",
    "sealed": "sealed",
    "no_impact": "no impact",
    "multi_impact": "multi-impact",
    "skipped_blows": "skipped blows",
    "failed": "failed (no result)",
}
#: What each regime means (the store's ``regime`` column, sim/measure.py).
REGIME_MEANINGS = {
    "working": "one blow in every crank revolution and the orifices open: the tool's "
    "working cycle",
    "sealed": "the upper orifices never open: the chamber is a trapped air spring",
    "no_impact": "the striker never hits the bolt",
    "multi_impact": "some revolution holds more than one blow",
    "skipped_blows": "some revolution holds no blow (and none holds two)",
    "failed": "the run failed: no metrics (the error is in the store)",
}
#: What each orbit label means (the store's ``orbit`` column, sim/orbit.py), in the
#: order the tables list them.
ORBIT_MEANINGS = {
    "periodic": "a stable periodic orbit converged; metrics over exactly one period",
    "neutral": "periodic, but one of a family: the trapped air mass is set by the start "
    "(a sealed orbit of a leak-free chamber keeps whatever air the start trapped), so "
    "another start reaches a neighbouring orbit; metrics over exactly one period of the "
    "one reached",
    "unstable": "the shooting converged to an unstable orbit, so the motion is not that "
    "orbit; metrics are the motion's long-run means (with a 95 % CI, `<metric>_ci95`; in "
    "stores without that column, from a measured window)",
    "quasi_periodic": "no stable period, and not chaotic: a stationary motion that does "
    "not repeat (a torus); metrics are long-run means with a 95 % batch-means CI "
    "(`<metric>_ci95`; stores without that column used this label for chaos too, with "
    "metrics from a measured window)",
    "chaotic": "no stable period, and nearby motions separate (the largest Lyapunov "
    "exponent is positive beyond its error): a stationary chaotic motion; metrics are "
    "long-run means with a 95 % batch-means CI (`<metric>_ci95`)",
    "aperiodic": "no stable period, a stationary motion not told apart as chaotic or "
    "quasi-periodic (no Lyapunov estimate: `sim.lyapunov=false`); metrics are long-run "
    "means with a 95 % batch-means CI (`<metric>_ci95`)",
    "not_converged": "sim.max_settle_s ran out while the motion was still settling (not "
    "stationary); metrics from a measured window",
    "failed": "the run failed: no orbit",
}
#: Orbit labels in words (tables, the reading guide).
ORBIT_NAMES = {
    "periodic": "periodic",
    "neutral": "neutral periodic",
    "unstable": "unstable",
    "quasi_periodic": "quasi-periodic",
    "chaotic": "chaotic",
    "aperiodic": "aperiodic",
    "not_converged": "not converged",
    "failed": "failed (no result)",
}
#: The orbit labels the maps mark (a ring around the regime's marker): the motions
#: without a period, whose metrics are long-run means with a CI.
MARKED_ORBITS = ("quasi_periodic", "chaotic", "aperiodic", "unstable", "not_converged")
#: Colour, marker and legend name of each marked orbit (drawn hollow and larger than
#: the regime markers, around them).
ORBIT_STYLE = {
    "quasi_periodic": ("teal", "h", "quasi-periodic motion"),
    "chaotic": ("magenta", "o", "chaotic motion"),
    "aperiodic": ("slateblue", "p", "motion without a period (chaos or a torus)"),
    "unstable": ("darkorange", "s", "motion off an unstable orbit"),
    "not_converged": ("dimgray", "D", "motion still settling"),
}
#: Colour and marker of each regime in every plot.
REGIME_STYLE = {
    "working": ("tab:blue", "o"),
    "sealed": ("crimson", "X"),
    "no_impact": ("black", "s"),
    "multi_impact": ("darkorange", "^"),
    "skipped_blows": ("purple", "v"),
    "failed": ("0.5", "x"),
}


def regime_style(regime: Any) -> tuple[str, str, str]:
    """``(colour, marker, legend name)`` of a regime label (unknown labels: grey)."""
    key = str(regime)
    colour, marker = REGIME_STYLE.get(key, ("0.35", "D"))
    return colour, marker, REGIME_NAMES.get(key, key.replace("_", " "))


def orbit_name(orbit: Any) -> str:
    """An orbit label in words (``"quasi_periodic"`` → ``"quasi-periodic"``, ``"neutral"``
    → ``"neutral periodic"``); unknown labels with spaces."""
    key = str(orbit)
    return ORBIT_NAMES.get(key, key.replace("_", " "))


def orbit_style(orbit: Any) -> tuple[str, str, str]:
    """``(colour, marker, legend name)`` of an orbit label on the maps (unmarked labels:
    grey diamond, named by :func:`orbit_name`)."""
    key = str(orbit)
    if key in ORBIT_STYLE:
        return ORBIT_STYLE[key]
    return "0.35", "D", orbit_name(key)


def regime_guide() -> str:
    """The paragraph that explains the regime and orbit labels."""
    regimes = "; ".join(f"*{REGIME_NAMES[k]}* (`{k}`): {REGIME_MEANINGS[k]}"
                        for k in ("working", "sealed", "no_impact", "multi_impact",
                                  "skipped_blows"))
    orbits = "; ".join(f"*{orbit_name(k)}* (`{k}`): {ORBIT_MEANINGS[k]}"
                       for k in ORBIT_MEANINGS if k != "failed")
    return (f"**Regimes** (what the tool does): {regimes}. Runs in a regime other than the "
            f"working cycle have status `weak-regime`: they ran, and their metrics are "
            f"real, but they describe a tool that is not chipping normally. "
            f"**Orbits** (how the steady state was found): {orbits}. On the regime maps "
            f"the runs without a period are ringed around their regime's marker, "
            + " and ".join(f"{ORBIT_STYLE[k][2]} in {ORBIT_STYLE[k][0]}" for k in MARKED_ORBITS)
            + ": their values are long-run means with an error, not one period's.")


def working_mask(frame: pd.DataFrame) -> pd.Series:
    """True for rows in the working cycle (``regime == "working"``; without a regime
    column, ``status == "ok"``)."""
    if "regime" in frame.columns:
        return frame["regime"].astype(object).eq("working")
    if "status" in frame.columns:
        return frame["status"].astype(object).eq("ok")
    return pd.Series(True, index=frame.index)


def labels_of(frame: pd.DataFrame, column: str) -> pd.Series:
    """The regime/orbit label of every row, ``"failed"`` for failed rows."""
    values = frame[column].astype(object) if column in frame.columns else pd.Series(
        None, index=frame.index, dtype=object)
    if "status" in frame.columns:
        values = values.where(frame["status"].astype(object).ne("failed"), "failed")
    return values.where(values.notna(), "failed" if "status" in frame.columns else "unknown")


def borderline_mask(frame: pd.DataFrame) -> pd.Series:
    """The rows whose orbit label is borderline (``orbit_borderline``; failed rows and
    stores without the column: none)."""
    if "orbit_borderline" not in frame.columns:
        return pd.Series(False, index=frame.index)
    values = frame["orbit_borderline"].astype(object)
    return values.where(values.notna(), False).astype(bool)


def borderline_line(frame: pd.DataFrame) -> str:
    """One sentence: how many rows have a borderline orbit label, and what that means."""
    n = int(borderline_mask(frame).sum())
    share = 100 * n / len(frame) if len(frame) else 0.0
    return (f"**Borderline labels: {n} of {len(frame)} rows ({share:.0f} %)** — the "
            "statistic that decided the orbit label lies within its error of a threshold, "
            "or the search met another attractor on its way (`orbit_evidence` says "
            "which): another tolerance may give such a row another label, while its "
            "metrics agree within their intervals.")


def regime_share_lines(frame: pd.DataFrame) -> list[str]:
    """Tables of the share of each regime and orbit label among the rows (with the
    borderline rows of each orbit label), and the borderline share."""
    if frame.empty or ("regime" not in frame.columns and "orbit" not in frame.columns):
        return []
    n = len(frame)
    lines = []
    for column, meanings, title in (("regime", REGIME_MEANINGS, "regime"),
                                    ("orbit", ORBIT_MEANINGS, "orbit")):
        if column not in frame.columns:
            continue
        counts = labels_of(frame, column).value_counts()
        order = [k for k in meanings if k in counts.index] + [
            k for k in counts.index if k not in meanings]
        labels = labels_of(frame, column)
        border = borderline_mask(frame)
        with_border = column == "orbit" and "orbit_borderline" in frame.columns
        rows = []
        for k in order:
            name = REGIME_NAMES.get(k, k.replace("_", " ")) if column == "regime" else (
                orbit_name(k))
            row = [name, f"`{k}`", int(counts[k]), f"{100 * counts[k] / n:.0f} %"]
            if with_border:
                row.append(int((border & labels.eq(k)).sum()))
            rows.append((*row, meanings.get(k, "")))
        head = ("rows", "share", "borderline") if with_border else ("rows", "share")
        lines += ["", *md_table((title, "label", *head, "meaning"), rows)]
        if with_border:
            lines += ["", borderline_line(frame)]
    return lines
