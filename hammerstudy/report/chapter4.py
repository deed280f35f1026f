"""The thesis's Chapter-4 tables as runnable cases, and their comparison with ours.

Each row of ``hammerstudy/data/thesis_tables.csv`` for Tables 4.3-4.14 names a case
(``hav`` option, a factor on a nominal value, a glove variant, push force or speed).
``studies/chapter4.yaml`` (:class:`Chapter4Spec`) says what each case name changes;
:func:`case_overrides` turns a case into Hydra overrides whose values are computed
from the nominal configuration (never restated here), and :func:`compare` sets the thesis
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
    "Chapter4Spec",
    "nominal_thesis_values",
    "compare",
    "write_chapter4_report",
]

@dataclass(frozen=True)
class Chapter4Spec:
    """How the case names of Tables 4.3-4.14 map to configuration changes
    (``studies/chapter4.yaml``)."""

    tables: dict
    factor_keys: dict
    value_keys: dict
    push_options: dict
    glove_option: str
    glove_keys: dict
    known_disagreements: tuple

    @classmethod
    def from_mapping(cls, data: Mapping, source: str = "chapter4 spec") -> Chapter4Spec:
        fields = ("tables", "factor_keys", "value_keys", "push_options", "glove_option",
                  "glove_keys", "known_disagreements")
        missing = [f for f in fields if f not in data]
        if missing:
            raise ValueError(f"{source}: missing field(s) {', '.join(missing)}")
        unknown = sorted(set(data) - set(fields))
        if unknown:
            raise ValueError(f"{source}: unknown field(s) {', '.join(unknown)}")
        values = {f: data[f] for f in fields}
        values["push_options"] = {str(k): v for k, v in data["push_options"].items()}
        values["known_disagreements"] = tuple(data["known_disagreements"])
        return cls(**values)


@dataclass(frozen=True)
class ThesisRow:
    table: str
    case: str
    quantity: str
    value: float
    unit: str
    note: str


def thesis_rows(tables: tuple[str, ...] | None = None) -> list[ThesisRow]:
    """Rows of the thesis tables shipped with the package (``hammerstudy/data``)."""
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


def case_overrides(
    table: str, case: str, nominal: Callable[[str], float], spec: Chapter4Spec
) -> list[str] | None:
    """Hydra overrides for a Chapter-4 case; ``None`` for laboratory rows.

    ``nominal(key)`` returns the nominal config value of a dotted key, so a factor
    case is ``key = factor × nominal``.
    """
    if case.startswith("lab_"):
        return None
    if spec.tables.get(table, {}).get("cases") == "hav":
        return [f"hav={case}"]
    if "=" in case:
        name, value = case.split("=", 1)
        if name in spec.factor_keys:
            key = spec.factor_keys[name]
            return [f"{key}={float(value) * nominal(key)!r}"]
        if name in spec.value_keys:
            return [f"{spec.value_keys[name]}={float(value)!r}"]
        if name == "push_n" and value in spec.push_options:
            return [f"hav={spec.push_options[value]}"]
    if case == "bare":
        return ["glove=none"]
    if case == "glove_nominal":
        return [f"glove={spec.glove_option}"]
    if case.startswith("glove_"):
        variant, factor = case[len("glove_"):].split("x")
        key = spec.glove_keys[variant]
        return [f"glove={spec.glove_option}", f"{key}={float(factor) * nominal(key)!r}"]
    raise ValueError(f"unknown thesis case {case!r} in Table {table}")


def _nominal_case(table: str, spec: Chapter4Spec) -> str | None:
    return spec.tables.get(table, {}).get("nominal")


#: Where the thesis gives the nominal case (1830 bpm, 6-DOF hand at 30/75 N, bare,
#: energy dissipator), table -> case name (docs/model.md#what-the-thesis-reports).
NOMINAL_ROWS = {
    "4.3": "adewusi_6dof_p75",
    "4.4": "adewusi_6dof_p75",
    "4.5": "adewusi_6dof_p75",
    "4.6": "orifice_diameter_factor=1.00",
    "4.12": "push_n=75",
    "4.2-text": "lab",
}


def nominal_thesis_values() -> dict[str, float]:
    """The thesis's values of the nominal case, by our metric name."""
    values = {}
    for row in thesis_rows(tuple(NOMINAL_ROWS)):
        if NOMINAL_ROWS[row.table] == row.case:
            values.setdefault(_metric_name(row.quantity), row.value)
    return values


def _metric_name(quantity: str) -> str:
    units = {"p_uc_max": "_pa", "p_uc_min": "_pa", "cutting_force_peak": "_n",
             "blow_frequency": "_hz"}
    return quantity + units.get(quantity, "_m_s2")


def compare(
    rows: list[ThesisRow],
    ours: Mapping[tuple[str, str], Mapping[str, float]],
    spec: Chapter4Spec,
    flat_tolerance: float = 0.005,
) -> list[dict]:
    """Thesis value beside ours for every row whose case was run.

    ``ours[(table, case)]`` holds the metrics of that case. A row's *direction*
    agrees when its change from the table's nominal case has the thesis's sign, or
    when both changes are within ``flat_tolerance`` (relative) of zero.
    """
    thesis = {(r.table, r.case, r.quantity): r.value for r in rows}
    out = []
    for row in rows:
        key = (row.table, row.case)
        if key not in ours:
            continue
        metric = _metric_name(row.quantity)
        value = ours[key].get(metric, math.nan)
        nominal_case = _nominal_case(row.table, spec)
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
            k == row.table or k in row.case for k in spec.known_disagreements
        )
        out.append(record)
    return out


def write_chapter4_report(
    rows: list[dict], out_dir, spec: Chapter4Spec, *, note: str = ""
) -> Path:
    """``chapter4.md``: every Chapter-4 table of the thesis beside ours.

    ``rows`` are :func:`compare` records (with ``regime`` and ``overrides`` added by the
    caller). Each table shows thesis, ours, the error, both changes from the table's
    nominal case and whether their directions agree; rows that no reading of the
    equations reproduces are marked, not left out.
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
        "0.5 %. *(known)*: no reading of the thesis's equations reproduces this row "
        "(1300 bpm, Tables 4.9-4.10, push force; see docs/model.md, \"Where the model and "
        "the thesis disagree\") or it is a laboratory value. *orbit*: a row whose orbit is "
        "not periodic is a long-run mean of a motion without a stable period "
        "(docs/model.md, \"Measuring a motion\"), not a value over one period; "
        "*borderline*: the statistic that decided the orbit label lies within its error "
        "of a threshold, or the search met another attractor (docs/model.md, \"Labels and "
        "their evidence\"; the evidence is in chapter4.csv).",
    ]
    cases = {(r["table"], r["case"]) for r in rows}
    border = {(r["table"], r["case"]) for r in rows if r.get("orbit_borderline")}
    lines.append(f"Borderline orbit labels: {len(border)} of {len(cases)} cases.")
    if note:
        lines += ["", note]
    for table in sorted({r["table"] for r in rows}, key=lambda t: tuple(map(int, t.split(".")))):
        lines += [
            "",
            f"## Table {table}: {spec.tables.get(table, {}).get('title', '')}",
            "",
            "| case | quantity | thesis | ours | error | Δ thesis | Δ ours | direction | regime "
            "| orbit |",
            "|---|---|---:|---:|---:|---:|---:|---|---|---|",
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
                f"{r.get('regime', '')} | {r.get('orbit', '')}"
                f"{' (borderline)' if r.get('orbit_borderline') else ''} |"
            )
    lines += attractor_lines(rows)
    path = out / "chapter4.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def attractor_lines(rows: list[dict]) -> list[str]:
    """A section for the cases whose starts (``sim.starts``) reached more than one
    attractor: each start's labels and values beside the thesis's, so a reader sees
    which attractor the thesis's number belongs to (empty when none did)."""
    from ..sim.catalogue import metric_info

    cases: dict[str, list[dict]] = {}
    for r in rows:
        if r.get("attractor_count", 1) and r.get("attractor_count", 1) > 1:
            cases.setdefault(f"{r['table']} {r['case']}", []).append(r)
    if not cases:
        return []
    lines = ["", "## Cases with more than one attractor", "",
             "The starts of `sim.starts` reached different steady states at these cases: "
             "each start's values are below, beside the thesis's. The tables above show "
             "the first start's.", ""]
    for name, case_rows in cases.items():
        starts = case_rows[0].get("starts", [])
        lines += [f"### Table {name} ({len(starts)} starts, "
                  f"{int(case_rows[0]['attractor_count'])} attractors)", "",
                  "| quantity | thesis | " + " | ".join(
                      f"{s['start']}: {s['regime']}, {s['orbit']}"
                      + (f" k={s['period_revs']}" if s.get("period_revs") else "")
                      for s in starts) + " |",
                  "|---|---:|" + "---:|" * len(starts)]
        for r in case_rows:
            metric = _metric_name(r["quantity"])
            values = [s.get(metric) for s in starts]
            if all(v is None for v in values):
                continue
            lines.append(f"| {r['quantity']} [{metric_info(metric).unit}] | "
                         f"{r['thesis']:.6g} | " + " | ".join(
                             "" if v is None else f"{v:.6g}" for v in values) + " |")
        lines.append("")
    return lines
