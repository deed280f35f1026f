"""The thesis's Chapter-4 tables as runnable cases, and their comparison with ours.

Each row of ``hammerstudy/data/thesis_tables.csv`` for Tables 4.3-4.14 names a case
(``hav`` option, a factor on a nominal value, a glove variant, push force or speed);
:func:`case_overrides` turns it into Hydra overrides whose values are computed from
the nominal configuration (never restated here), and :func:`compare` sets the thesis
value beside ours, with the error and whether the change from the table's nominal
case agrees in direction.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path

from ..data import thesis_tables_csv

__all__ = [
    "ThesisRow",
    "thesis_rows",
    "case_overrides",
    "FACTOR_KEYS",
    "GLOVE_KEYS",
    "KNOWN_DISAGREEMENTS",
    "compare",
    "NOMINAL_CASES",
]

#: Factor cases (Tables 4.6-4.10, 4.14): the config key each factor multiplies.
FACTOR_KEYS = {
    "orifice_diameter_factor": "tool.orifice_diameter_m",
    "body_mass_factor": "tool.mass_body_kg",
    "striker_mass_factor": "tool.mass_striker_kg",
    "bolt_mass_factor": "tool.mass_bolt_kg",
    "bit_mass_factor": "tool.mass_bit_kg",
    "elastic_stiffness_factor": "workpiece.elastic_stiffness_n_per_m",
    "plastic_stiffness_factor": "workpiece.plastic_stiffness_n_per_m",
    "plastic_damping_factor": "workpiece.plastic_damping_ns_per_m",
}

#: Glove variants of Table 4.11 (``glove_kg1x0.50``): the glove key each scales.
GLOVE_KEYS = {
    "kg1": "glove.finger_stiffness_n_per_m",
    "kg2": "glove.palm_stiffness_n_per_m",
    "cg1": "glove.finger_damping_ns_per_m",
    "cg2": "glove.palm_damping_ns_per_m",
}

#: The case each table's changes are measured from.
NOMINAL_CASES = {
    "4.3": "adewusi_6dof_p75",
    "4.4": "adewusi_6dof_p75",
    "4.5": "adewusi_6dof_p75",
    "4.11": "glove_nominal",
    "4.12": "push_n=75",
    "4.13": "speed_bpm=1830",
}

#: Rows where MODEL.md reports that no reading of the equations agrees with the
#: thesis (1300 bpm, bolt and bit masses, push force), and the laboratory rows.
KNOWN_DISAGREEMENTS = ("4.9", "4.10", "4.12", "speed_bpm=1300", "lab_")


@dataclass(frozen=True)
class ThesisRow:
    table: str
    case: str
    quantity: str
    value: float
    unit: str
    note: str


def thesis_rows(tables: tuple[str, ...] | None = None) -> list[ThesisRow]:
    """Rows of the packaged copy of ``shared/data/thesis_tables.csv``."""
    rows = []
    for rec in csv.DictReader(thesis_tables_csv().splitlines()):
        row = ThesisRow(
            rec["table"],
            rec["case"],
            rec["quantity"],
            float(rec["value"]),
            rec["unit"],
            rec.get("note", ""),
        )
        if tables is None or row.table in tables:
            rows.append(row)
    return rows


def case_overrides(table: str, case: str, nominal: Callable[[str], float]) -> list[str] | None:
    """Hydra overrides for a Chapter-4 case; ``None`` for laboratory rows.

    ``nominal(key)`` returns the nominal config value of a dotted key, so a factor
    case is ``key = factor × nominal``.
    """
    if case.startswith("lab_"):
        return None
    if table in ("4.3", "4.4", "4.5"):
        return [f"hav={case}"]
    if "=" in case:
        name, value = case.split("=", 1)
        if name in FACTOR_KEYS:
            key = FACTOR_KEYS[name]
            return [f"{key}={float(value) * nominal(key)!r}"]
        if name == "speed_bpm":
            return [f"tool.speed_bpm={float(value)!r}"]
        if name == "push_n":
            # the bent-arm parameters belong to the push force (Table 2.2)
            return [f"hav=adewusi_6dof_p{int(float(value))}"]
    if case == "bare":
        return ["glove=none"]
    if case == "glove_nominal":
        return ["glove=dong_air_bladder"]
    if case.startswith("glove_"):
        variant, factor = case[len("glove_") :].split("x")
        key = GLOVE_KEYS[variant]
        return ["glove=dong_air_bladder", f"{key}={float(factor) * nominal(key)!r}"]
    raise ValueError(f"unknown thesis case {case!r} in Table {table}")


def _nominal_case(table: str, cases: list[str]) -> str | None:
    if table in NOMINAL_CASES:
        return NOMINAL_CASES[table]
    for case in cases:
        if "=" in case and math.isclose(float(case.split("=", 1)[1]), 1.0):
            return case
    return None


def _metric_name(quantity: str) -> str:
    units = {"p_uc_max": "_pa", "p_uc_min": "_pa", "cutting_force_peak": "_n"}
    return quantity + units.get(quantity, "_m_s2")


def compare(
    rows: list[ThesisRow],
    ours: Mapping[tuple[str, str], Mapping[str, float]],
    flat_tolerance: float = 0.005,
) -> list[dict]:
    """Thesis value beside ours for every row whose case was run.

    ``ours[(table, case)]`` holds the metrics of that case. A row's *direction*
    agrees when its change from the table's nominal case has the thesis's sign, or
    when both changes are within ``flat_tolerance`` (relative) of zero.
    """
    by_table: dict[str, list[str]] = {}
    for row in rows:
        by_table.setdefault(row.table, [])
        if row.case not in by_table[row.table]:
            by_table[row.table].append(row.case)
    thesis = {(r.table, r.case, r.quantity): r.value for r in rows}
    out = []
    for row in rows:
        key = (row.table, row.case)
        if key not in ours:
            continue
        metric = _metric_name(row.quantity)
        value = ours[key].get(metric, math.nan)
        nominal_case = _nominal_case(row.table, by_table[row.table])
        record = {
            "table": row.table,
            "case": row.case,
            "quantity": row.quantity,
            "thesis": row.value,
            "ours": value,
            "error_pct": 100.0 * (value / row.value - 1.0) if row.value else math.nan,
            "thesis_change_pct": math.nan,
            "our_change_pct": math.nan,
            "direction_agrees": None,
        }
        if nominal_case and nominal_case != row.case and (row.table, nominal_case) in ours:
            t0 = thesis.get((row.table, nominal_case, row.quantity))
            o0 = ours[(row.table, nominal_case)].get(metric, math.nan)
            if t0:
                dt = row.value / t0 - 1.0
                do = value / o0 - 1.0
                record["thesis_change_pct"] = 100.0 * dt
                record["our_change_pct"] = 100.0 * do
                flat = abs(dt) <= flat_tolerance and abs(do) <= flat_tolerance
                record["direction_agrees"] = bool(flat or (dt * do > 0.0))
        record["known_disagreement"] = any(
            k in (row.table,) or k in row.case for k in KNOWN_DISAGREEMENTS
        )
        out.append(record)
    return out


TABLE_TITLES = {
    "4.3": "Peak handle acceleration by hand-arm model",
    "4.4": "Peak tool-bit acceleration by hand-arm model",
    "4.5": "Handle r.m.s. acceleration by hand-arm model",
    "4.6": "Orifice diameter",
    "4.7": "Tool-body mass",
    "4.8": "Striker mass",
    "4.9": "Impact-bolt mass",
    "4.10": "Tool-bit mass",
    "4.11": "Anti-vibration glove (segment r.m.s., unweighted)",
    "4.12": "Push force",
    "4.13": "Blow rate",
    "4.14": "Workpiece properties",
}


def write_chapter4_report(rows: list[dict], out_dir, *, note: str = "") -> Path:
    """``chapter4.md``: every Chapter-4 table of the thesis beside ours.

    ``rows`` are :func:`compare` records (with ``regime`` and ``overrides`` added by the
    caller). Each table shows thesis, ours, the error, both changes from the table's
    nominal case and whether their directions agree; rows MODEL.md lists as
    irreproducible are marked, not left out.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    judged = [r for r in rows if r["direction_agrees"] is not None]
    agree = sum(bool(r["direction_agrees"]) for r in judged)
    within5 = sum(abs(r["error_pct"]) <= 5.0 for r in rows)
    lines = [
        "# Wang (2014) Chapter 4 beside hammerstudy",
        "",
        f"{len(rows)} thesis values; {within5} within 5 % of ours; changes from the "
        f"table's nominal case agree in direction for {agree} of {len(judged)}.",
        "Direction: *agrees* when both changes have the same sign or both are within "
        "0.5 %. *(known)*: MODEL.md reports that no reading of the equations reproduces "
        "this row (1300 bpm, Tables 4.9-4.10, push force) or it is a laboratory value.",
    ]
    if note:
        lines += ["", note]
    for table in sorted({r["table"] for r in rows}, key=lambda t: tuple(map(int, t.split(".")))):
        lines += [
            "",
            f"## Table {table}: {TABLE_TITLES.get(table, '')}",
            "",
            "| case | quantity | thesis | ours | error | Δ thesis | Δ ours | direction | regime |",
            "|---|---|---:|---:|---:|---:|---:|---|---|",
        ]
        for r in (r for r in rows if r["table"] == table):
            change = [
                ("" if math.isnan(v) else f"{v:+.1f} %")
                for v in (r["thesis_change_pct"], r["our_change_pct"])
            ]
            direction = {True: "agrees", False: "**differs**", None: ""}[r["direction_agrees"]]
            if r["known_disagreement"]:
                direction += " (known)"
            lines.append(
                f"| {r['case']} | {r['quantity']} | {r['thesis']:.6g} | {r['ours']:.6g} | "
                f"{r['error_pct']:+.1f} % | {change[0]} | {change[1]} | {direction} | "
                f"{r.get('regime', '')} |"
            )
    path = out / "chapter4.md"
    path.write_text("\n".join(lines) + "\n")
    return path
