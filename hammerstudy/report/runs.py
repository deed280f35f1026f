"""The run browser: find the run stores under a directory, look runs up by id, and
format stores, runs and differences for a terminal.

A *store* is a directory with ``results.parquet`` or ``parts/*.parquet``
(:mod:`hammerstudy.study.store`). Its kind is ``single`` (``outputs/runs/<date>/<time>``,
study id ``single``), ``sweep`` (``outputs/multirun/<date>/<time>``) or ``study``
(``outputs/studies/<study id>``): from where it sits, else from its study id.

Config values are shown by group (``tool``, ``hav``, ... as in
:data:`hammerstudy.sim.case.GROUPS`) with the units of their declarations
(:func:`hammerstudy.models.validation.quantities` of the parameter class the group
fills, for ``hav`` the class of the row's ``cfg.hav.kind``); metrics with the label
and unit of :data:`hammerstudy.sim.catalogue.METRICS`.

The command line is :mod:`hammerstudy.app.runs`; this module only reads stores and
returns text.
"""

from __future__ import annotations

import datetime as _dt
import json
import math
import numbers
import os
import re
import typing
from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..models.hand_arm import HAND_ARM_KINDS
from ..models.validation import quantities
from ..results import config_columns, metric_columns, report_tables
from ..sim.case import GROUPS, Case
from ..sim.catalogue import METRICS, metric_info
from ..study.store import (
    PARTS_DIR,
    REPORTS_DIR,
    RESULTS_FILE,
    STATUSES,
    SUCCESS_STATUSES,
    RunStore,
    StoreError,
)

__all__ = [
    "Store",
    "Run",
    "RunLookupError",
    "KINDS",
    "MIN_PREFIX",
    "find_store_dirs",
    "open_store",
    "scan",
    "store_kind",
    "find_run",
    "choice_note",
    "run_of_store",
    "config_unit",
    "config_groups",
    "config_sections",
    "config_differences",
    "format_delta",
    "format_value",
    "format_table",
    "format_sections",
    "format_list",
    "format_run",
    "format_store",
    "format_diff",
    "metric_deltas",
    "display_path",
]

#: Store kinds, and the directory under ``outputs/`` each is written to.
KINDS = {"single": "runs", "sweep": "multirun", "study": "studies"}
_KIND_OF_DIR = {v: k for k, v in KINDS.items()}
#: Shortest run-id prefix :func:`find_run` accepts.
MIN_PREFIX = 6
_RUN_ID = re.compile(r"^[0-9a-f]+$")
_SWEEP_ID = re.compile(r"^\d{2}-\d{2}-\d{2}$")  # Hydra's sweep directory name: the time
_NONE = "—"
#: Groups whose choice names the config prefix's option (``solver`` fills ``sim.*``).
_CHOICE_GROUP = {"sim": "solver"}


class RunLookupError(ValueError):
    """A run id that matches no stored run, or more than one (one line)."""


# --------------------------------------------------------------------------- stores


@dataclass
class Store:
    """One store directory read: its rows (deduplicated), provenance and kind."""

    path: Path
    frame: pd.DataFrame
    provenance: dict[str, str]
    kind: str

    @property
    def study_ids(self) -> list[str]:
        return sorted({str(s) for s in self.frame["study_id"].dropna()})

    @property
    def date(self) -> _dt.datetime | None:
        """``created_at`` of the provenance, else the newest ``finished_at``."""
        created = _parse_time(self.provenance.get("created_at"))
        if created is not None:
            return created
        if len(self.frame) and self.frame["finished_at"].notna().any():
            return self.frame["finished_at"].max().to_pydatetime()
        return None

    @property
    def recording(self) -> Path | None:
        """``run.rrd`` beside a single-run store, when there is one."""
        path = self.path / "run.rrd"
        return path if self.kind == "single" and path.is_file() else None


@dataclass
class Run:
    """One stored row; ``also`` holds the other rows of the same run id (the same
    configuration stored in more than one place)."""

    store: Store
    row: pd.Series
    also: list[tuple[Store, pd.Series]] = field(default_factory=list)

    @property
    def run_id(self) -> str:
        return str(self.row["run_id"])

    @property
    def hav_kind(self) -> str | None:
        return _text(self.row.get("cfg.hav.kind"))


def _parse_time(text: str | None) -> _dt.datetime | None:
    if not text:
        return None
    try:
        stamp = _dt.datetime.fromisoformat(text)
    except ValueError:
        return None
    return stamp if stamp.tzinfo else stamp.replace(tzinfo=_dt.UTC)


def _is_store_dir(path: Path) -> bool:
    if (path / RESULTS_FILE).is_file():
        return True
    parts = path / PARTS_DIR
    return parts.is_dir() and any(
        p.suffix == ".parquet" and not p.name.startswith(".") for p in parts.iterdir())


def _inside(real: str, top: str) -> bool:
    return real == top or real.startswith(top.rstrip(os.sep) + os.sep)


def find_store_dirs(root: str | os.PathLike) -> list[Path]:
    """Every store directory at or under ``root`` (hidden directories, ``parts/`` and
    a store's ``reports/`` skipped), sorted by path. A symbolic link to a directory
    inside ``root`` (itself resolved) is followed once; a link out of the tree is never
    walked (``/proc/self`` holds a link to ``/``: the whole filesystem), only listed
    when it is a store directory itself (``outputs/studies/x -> /data/x``)."""
    root = Path(root)
    top = os.path.realpath(root)
    found = []
    seen: set[str] = set()
    for here, dirs, _files in os.walk(root, followlinks=True):
        real = os.path.realpath(here)
        if real in seen:  # a link back up the tree, or a second link to one place
            dirs[:] = []
            continue
        seen.add(real)
        store = _is_store_dir(Path(here))
        keep = []
        for d in sorted(dirs):
            if d.startswith(".") or d == PARTS_DIR or (store and d == REPORTS_DIR):
                continue
            path = os.path.join(here, d)
            target = os.path.realpath(path)
            if os.path.islink(path) and not _inside(target, top):
                if target not in seen and _is_store_dir(Path(path)):
                    seen.add(target)
                    found.append(Path(path))
                continue
            keep.append(d)
        dirs[:] = keep
        if store:
            found.append(Path(here))
    return sorted(found)


def store_kind(path: Path, study_ids: Sequence[str]) -> str:
    """``single``, ``sweep`` or ``study``: a study id ``single`` is a single run;
    otherwise the nearest ``runs`` / ``multirun`` / ``studies`` directory above the
    store decides; otherwise a time-like study id (Hydra's sweep directory) is a
    sweep, anything else a study."""
    if study_ids and all(s == "single" for s in study_ids):
        return "single"
    for part in reversed(path.resolve().parts[:-1]):
        if part in _KIND_OF_DIR:
            return _KIND_OF_DIR[part]
    if study_ids and all(_SWEEP_ID.match(s) for s in study_ids):
        return "sweep"
    return "study"


def open_store(path: str | os.PathLike) -> Store:
    """Read one store directory (:class:`StoreError` for a bad or foreign file)."""
    path = Path(path)
    if not _is_store_dir(path):
        raise StoreError(f"{path}: no run store here; expected {RESULTS_FILE} or "
                         f"{PARTS_DIR}/*.parquet")
    run_store = RunStore(path)
    frame = run_store.read()
    provenance = run_store.provenance()
    ids = sorted({str(s) for s in frame["study_id"].dropna()})
    return Store(path, frame, provenance, store_kind(path, ids))


def scan(root: str | os.PathLike) -> tuple[list[Store], list[StoreError]]:
    """Every store under ``root`` read, oldest first; the stores that could not be
    read come back as their errors."""
    stores, errors = [], []
    for path in find_store_dirs(root):
        try:
            stores.append(open_store(path))
        except StoreError as error:
            errors.append(error)
    floor = _dt.datetime.min.replace(tzinfo=_dt.UTC)
    stores.sort(key=lambda s: (s.date or floor, str(s.path)))
    return stores, errors


# --------------------------------------------------------------------------- lookup


def _success_then_latest(item: tuple[Store, pd.Series]) -> tuple:
    row = item[1]
    finished = row.get("finished_at")
    stamp = finished.value if isinstance(finished, pd.Timestamp) else -(2**62)
    return (row["status"] in SUCCESS_STATUSES, stamp)


def _where(store: Store, row: pd.Series) -> str:
    text = display_path(store.path)
    if store.kind != "single":
        text += f" #{int(row['sample_index'])}"
    return text


def find_run(query: str, stores: Sequence[Store], *, searched: str = "outputs/") -> Run:
    """The run whose id starts with ``query`` (at least :data:`MIN_PREFIX` hex digits).

    When one run id is stored in several rows (the same configuration in two stores),
    the latest successful row is the run and the others are in :attr:`Run.also`.
    Raises :class:`RunLookupError` (one line) for a malformed, unknown or ambiguous id.
    """
    prefix = query.strip().lower()
    if not _RUN_ID.match(prefix) or len(prefix) < MIN_PREFIX:
        raise RunLookupError(
            f"{query!r} is neither a store directory nor a run id (at least {MIN_PREFIX} "
            "hex digits)")
    matches: dict[str, list[tuple[Store, pd.Series]]] = {}
    for store in stores:
        frame = store.frame
        if frame.empty:
            continue
        hits = frame[frame["run_id"].astype(str).str.startswith(prefix)]
        for _, row in hits.iterrows():
            matches.setdefault(str(row["run_id"]), []).append((store, row))
    if not matches:
        raise RunLookupError(f"no run with id {prefix!r} in the {len(stores)} stores under "
                             f"{searched}")
    if len(matches) > 1:
        names = [f"{rid} ({_where(*rows[0])})" for rid, rows in sorted(matches.items())]
        more = f", and {len(names) - 5} more" if len(names) > 5 else ""
        raise RunLookupError(f"run id {prefix!r} is ambiguous: {len(names)} runs match: "
                             + ", ".join(names[:5]) + more)
    rows = sorted(next(iter(matches.values())), key=_success_then_latest, reverse=True)
    (store, row), others = rows[0], rows[1:]
    return Run(store, row, others)


def choice_note(run: Run) -> str | None:
    """One line saying which of the rows stored under the run's id :func:`find_run`
    chose, and where the others are; None when the id is stored once."""
    if not run.also:
        return None
    kind = "latest successful" if run.row["status"] in SUCCESS_STATUSES else "latest"
    others = [_where(s, r) for s, r in run.also]
    text = (f"run {run.run_id} is stored {len(others) + 1} times: showing "
            f"{_where(run.store, run.row)} (the {kind} row), not " + ", ".join(others))
    if any(Path(s.path).resolve() != Path(run.store.path).resolve() for s, _ in run.also):
        text += "; choose a store with --store DIR"
    return text


def run_of_store(store: Store) -> Run:
    """The one run of a single-run store (a store of several runs raises
    :class:`RunLookupError`)."""
    if len(store.frame) != 1:
        raise RunLookupError(f"{display_path(store.path)} holds {len(store.frame)} runs, not "
                             "one: give a run id")
    return Run(store, store.frame.iloc[0])


# --------------------------------------------------------------------------- units


@cache
def _group_quantities() -> dict[str, dict[str, str]]:
    """``{group: {field: unit}}`` from the declarations of the class each group of
    :data:`GROUPS` fills (``hav``: every hand-arm class merged, see :func:`config_unit`)."""
    hints = typing.get_type_hints(Case)
    out: dict[str, dict[str, str]] = {}
    for group, attribute in GROUPS.items():
        classes = typing.get_args(hints[attribute]) or (hints[attribute],)
        units: dict[str, str] = {}
        for cls in classes:
            if cls is type(None):
                continue
            for name, quantity in quantities(cls).items():
                units.setdefault(name, quantity.unit)
        out[group] = units
    return out


@cache
def _hav_units(kind: str) -> dict[str, str]:
    cls = HAND_ARM_KINDS.get(kind)
    return {} if cls is None else {n: q.unit for n, q in quantities(cls).items()}


def config_unit(column: str, hav_kind: str | None = None) -> str:
    """The declared unit of a config column (``cfg.tool.speed_bpm`` -> ``bpm``; list
    items ``cfg.hav.masses_kg[0]`` -> ``kg``); ``""`` when it has none."""
    key = column[4:] if column.startswith("cfg.") else column
    group, _, name = key.partition(".")
    name = name.split("[", 1)[0]
    if group == "hav" and hav_kind and name in _hav_units(hav_kind):
        return _hav_units(hav_kind)[name]
    return _group_quantities().get(group, {}).get(name, "")


def config_groups(columns: Iterable[str]) -> dict[str, list[str]]:
    """Config columns by group: the groups of :data:`GROUPS` first, then the other
    prefixes (``study``), then top-level values under ``other``."""
    grouped: dict[str, list[str]] = {g: [] for g in GROUPS}
    for column in columns:
        key = column[4:]
        group = key.partition(".")[0] if "." in key.split("[", 1)[0] else "other"
        grouped.setdefault(group, []).append(column)
    if "other" in grouped:
        grouped["other"] = grouped.pop("other")
    return {g: cols for g, cols in grouped.items() if cols}


def _bracket(unit: str) -> str:
    return f"[{unit}]" if unit else ""


# --------------------------------------------------------------------------- formatting


def _missing(value: Any) -> bool:
    if value is None or value is pd.NA or value is pd.NaT:
        return True
    return isinstance(value, float | np.floating) and math.isnan(value)


def _text(value: Any) -> str | None:
    return None if _missing(value) else str(value)


def format_value(value: Any) -> str:
    """A stored value for a terminal: ``1830``, ``0.00396``, ``1.06464e+07``, ``true``,
    ``—`` for a missing one, ``""`` for empty text."""
    if _missing(value):
        return _NONE
    if isinstance(value, bool | np.bool_):
        return "true" if value else "false"
    if isinstance(value, numbers.Real):
        number = float(value)
        if math.isinf(number):
            return "inf" if number > 0 else "-inf"
        if number.is_integer() and abs(number) < 1e12:
            return str(int(number))
        return f"{number:.6g}"
    if isinstance(value, pd.Timestamp | _dt.datetime):
        return _format_time(value)
    text = str(value)
    return text if text else '""'


def _format_time(value: Any, seconds: bool = True) -> str:
    if value is None or _missing(value):
        return _NONE
    stamp = pd.Timestamp(value)
    if stamp.tzinfo is None:
        stamp = stamp.tz_localize("UTC")
    return stamp.tz_convert("UTC").strftime("%Y-%m-%d %H:%M:%S UTC" if seconds
                                            else "%Y-%m-%d %H:%M")


def display_path(path: Path) -> str:
    """``path`` relative to the working directory when below it, else absolute."""
    absolute = Path(path).resolve()
    try:
        return str(absolute.relative_to(Path.cwd().resolve())) or "."
    except ValueError:
        return str(absolute)


def format_table(rows: Sequence[Sequence[str]], header: Sequence[str] | None = None, *,
                 right: Iterable[int] = (), indent: str = "") -> list[str]:
    """Rows of text as aligned columns (``right``: column indices aligned right)."""
    right = set(right)
    body = [list(map(str, r)) for r in rows]
    if header is not None:
        body.insert(0, list(header))
    if not body:
        return []
    width = max(len(r) for r in body)
    body = [r + [""] * (width - len(r)) for r in body]
    sizes = [max(len(r[i]) for r in body) for i in range(width)]
    lines = []
    for r in body:
        cells = [c.rjust(sizes[i]) if i in right else c.ljust(sizes[i]) for i, c in enumerate(r)]
        lines.append((indent + "  ".join(cells)).rstrip())
    return lines


def format_sections(sections: Sequence[tuple[str, Sequence[Sequence[str]]]], *,
                    right: Iterable[int] = ()) -> list[str]:
    """Titled groups of rows (``[(heading, rows), ...]``) aligned as one table: each
    heading indented by two spaces, its rows by four."""
    rows = [r for _, group in sections for r in group]
    aligned = iter(format_table(rows, right=right, indent="    "))
    lines = []
    for heading, group in sections:
        lines.append(f"  {heading}")
        lines += [next(aligned) for _ in group]
    return lines


def _counts(values: Iterable[Any]) -> str:
    counter = Counter(v for v in (_text(v) for v in values) if v is not None)
    if not counter:
        return _NONE
    return ", ".join(f"{k} {n}" for k, n in sorted(counter.items(), key=lambda kv: (-kv[1], kv[0])))


def _git(provenance: Mapping[str, str]) -> str:
    revision = provenance.get("git_revision") or "unknown"
    short = revision[:7] if re.fullmatch(r"[0-9a-f]{40}", revision) else revision
    return f"{short} (dirty)" if provenance.get("git_dirty") == "true" else short


def _status_counts(frame: pd.DataFrame) -> list[str]:
    counts = Counter(str(s) for s in frame["status"].dropna())
    return [str(counts.get(s, 0)) for s in STATUSES]


def _column(frame: pd.DataFrame, name: str) -> pd.Series:
    return frame[name] if name in frame.columns else pd.Series([None] * len(frame), dtype=object)


def format_list(stores: Sequence[Store], root: str) -> str:
    """One aligned line per store, oldest first, and a total."""
    if not stores:
        return f"no run stores under {root}"
    rows = []
    for s in stores:
        frame = s.frame
        date = _format_time(s.date, seconds=False) if s.date else _NONE
        rows.append([s.kind, date, str(len(frame)), *_status_counts(frame),
                     _counts(_column(frame, "regime")), _counts(_column(frame, "orbit")),
                     _git(s.provenance), display_path(s.path)])
    header = ["kind", "date (UTC)", "rows", *STATUSES, "regimes", "orbits", "git", "path"]
    lines = format_table(rows, header, right=(2, 3, 4, 5))
    total = sum(len(s.frame) for s in stores)
    lines.append(f"{len(stores)} store{'s' if len(stores) != 1 else ''}, {total} "
                 f"run{'s' if total != 1 else ''} under {root}")
    return "\n".join(lines)


def _group_heading(group: str, row_or_frame: pd.Series | pd.DataFrame) -> str:
    choice_column = f"group.{_CHOICE_GROUP.get(group, group)}"
    if isinstance(row_or_frame, pd.Series):
        choices = [_text(row_or_frame.get(choice_column))]
    elif choice_column in row_or_frame.columns:
        choices = sorted({str(v) for v in row_or_frame[choice_column].dropna()})
    else:
        choices = []
    choices = [c for c in choices if c]
    return f"{group} ({', '.join(choices)})" if choices else group


def _metric_order(columns: Iterable[str]) -> list[str]:
    columns = list(columns)
    known = [m for m in METRICS if m in columns]
    return known + [c for c in columns if c not in METRICS]


def _provenance_lines(provenance: Mapping[str, str]) -> list[str]:
    if not provenance:
        return ["provenance", "  (none recorded)"]
    dirty = provenance.get("git_dirty", "unknown")
    rows = [
        ["version", provenance.get("version", _NONE)],
        ["git revision", provenance.get("git_revision", _NONE)],
        ["uncommitted changes", {"true": "yes", "false": "no"}.get(dirty, dirty)],
        ["created at", _format_time(_parse_time(provenance.get("created_at")))],
        ["python", provenance.get("python", _NONE)],
    ]
    libs = [f"{k[4:]} {v}" for k, v in provenance.items() if k.startswith("lib.")]
    if libs:
        rows.append(["libraries", ", ".join(libs)])
    return ["provenance", *format_table(rows, indent="  ")]


def _run_metrics(row: pd.Series) -> list[str]:
    names = [m for m in _metric_order(metric_columns(row.to_frame().T)) if not _missing(row[m])]
    if not names:
        return []
    rows = []
    for name in names:
        info = metric_info(name)
        rows.append([info.label, format_value(row[name]), _bracket(info.unit), name])
    return format_table(rows, ["metric", "value", "unit", "column"], right=(1,), indent="  ")


def _field(column: str, group: str) -> str:
    """A config column's name inside its group heading (``speed_bpm``)."""
    return column[4:].partition(".")[2] if group != "other" else column[4:]


def config_sections(row: pd.Series, hav_kind: str | None) -> list[tuple[str, list[list[str]]]]:
    """One run's config values by group: ``[(heading, [[field, value, [unit]], ...]),
    ...]``, the heading with the group's choice (``hav (adewusi_6dof_p75)``), values
    as :func:`format_value` writes them; what ``runs show`` and the dashboard show."""
    columns = [c for c in config_columns(row.to_frame().T) if not _missing(row[c])]
    return [(_group_heading(group, row),
             [[_field(c, group), format_value(row[c]), _bracket(config_unit(c, hav_kind))]
              for c in cols])
            for group, cols in config_groups(columns).items()]


def _config_lines(row: pd.Series, hav_kind: str | None) -> list[str]:
    return format_sections(config_sections(row, hav_kind))


def _evidence(row) -> str:
    """The orbit label's evidence, marked when borderline (stores without it: none)."""
    text = row.get("orbit_evidence")
    if _missing(text):
        return _NONE
    border = row.get("orbit_borderline")
    return ("borderline: " if not _missing(border) and bool(border) else "") + str(text)


def format_run(run: Run) -> str:
    """Everything stored for one run: where, outcome, config by group with units,
    metrics with labels and units, solver statistics, provenance."""
    row, store = run.row, run.store
    head = [
        ["run", run.run_id],
        ["store", f"{display_path(store.path)} ({store.kind})"],
        ["study", f"{row['study_id']}, sample {int(row['sample_index'])}"],
        ["status", str(row["status"])],
        ["regime", format_value(row.get("regime"))],
        ["orbit", format_value(row.get("orbit"))],
        ["evidence", _evidence(row)],
        ["finished", _format_time(row.get("finished_at"))],
        ["wall time", f"{format_value(row.get('wall_time_s'))} s"
         if not _missing(row.get("wall_time_s")) else _NONE],
    ]
    overrides = _overrides(row.get("overrides"))
    if overrides is not None:
        head.append(["overrides", overrides or "(none)"])
    if row["status"] == "failed":
        head.append(["error kind", format_value(row.get("error_kind"))])
        head.append(["error", format_value(row.get("error"))])
    if store.recording is not None:
        head.append(["recording", f"{display_path(store.recording)} (open with: rerun "
                                  f"{display_path(store.recording)})"])
    lines = format_table(head)
    for other_store, other_row in run.also:
        lines.append(f"also stored in {_where(other_store, other_row)} "
                     f"({other_row['status']}, {_format_time(other_row.get('finished_at'))})")
    lines += ["", "config"] + (_config_lines(row, run.hav_kind) or ["  (none stored)"])
    metric_lines = _run_metrics(row)
    lines += ["", "metrics"] + (metric_lines or ["  (none: the run failed)"])
    stats = [c for c in row.index if c.startswith("stat.") and not _missing(row[c])]
    if stats:
        lines += ["", "solver statistics"]
        lines += format_table([[c[5:], format_value(row[c])] for c in stats], right=(1,),
                              indent="  ")
    lines += [""] + _provenance_lines(store.provenance)
    return "\n".join(lines)


def _overrides(text: Any) -> str | None:
    if _missing(text):
        return None
    try:
        items = json.loads(str(text))
    except ValueError:
        return str(text)
    return " ".join(str(i) for i in items) if isinstance(items, list) else str(text)


def _spread(values: pd.Series) -> tuple[str, str]:
    """(value or range, how many distinct) of one config column over a study."""
    present = values.dropna()
    if present.empty:
        return _NONE, ""
    distinct = present.unique()
    if len(distinct) == 1:
        return format_value(distinct[0]), ""
    numeric = pd.api.types.is_numeric_dtype(present) and not pd.api.types.is_bool_dtype(present)
    if numeric:
        return f"{format_value(present.min())} .. {format_value(present.max())}", \
            f"{len(distinct)} values"
    names = sorted(format_value(v) for v in distinct)
    text = ", ".join(names[:4]) + (f", +{len(names) - 4} more" if len(names) > 4 else "")
    return text, f"{len(distinct)} values"


def format_store(store: Store) -> str:
    """A summary of a store of several runs: counts, each config value (or its range
    where it varies) by group with units, each metric's min / median / max over the
    successful rows with label and unit, provenance."""
    frame = store.frame
    ids = store.study_ids
    ok = frame[frame["status"].isin(SUCCESS_STATUSES)] if len(frame) else frame
    counts = Counter(str(s) for s in frame["status"].dropna())
    head = [
        ["store", f"{display_path(store.path)} ({store.kind})"],
        ["study", ", ".join(ids) or _NONE],
        ["rows", f"{len(frame)}: " + ", ".join(f"{s} {counts.get(s, 0)}" for s in STATUSES)],
        ["regimes", _counts(_column(frame, "regime"))],
        ["orbits", _counts(_column(frame, "orbit"))],
    ]
    if counts.get("failed"):
        head.append(["errors", _counts(_column(frame, "error_kind"))])
    if len(frame) and frame["finished_at"].notna().any():
        head.append(["finished", f"{_format_time(frame['finished_at'].min())} .. "
                                 f"{_format_time(frame['finished_at'].max())}"])
    tables = report_tables(store.path)
    if tables:
        head.append(["tables", ", ".join(f"{REPORTS_DIR}/{p.name}" for p in tables.values())
                     + " (a report's, not rows)"])
    lines = format_table(head)

    columns = [c for c in config_columns(frame) if frame[c].notna().any()]
    varying = [c for c in columns if frame[c].dropna().nunique() > 1]
    kinds = {str(k) for k in _column(frame, "cfg.hav.kind").dropna()}
    hav_kind = next(iter(kinds)) if len(kinds) == 1 else None
    lines += ["", f"config that varies ({len(varying)})"]
    rows = []
    for c in varying:
        value, many = _spread(frame[c])
        rows.append([c[4:], value, _bracket(config_unit(c, hav_kind)), many])
    lines += format_table(rows, ["key", "range", "unit", "distinct"], indent="  ") \
        or ["  (none)"]
    constant = [c for c in columns if c not in varying]
    lines += ["", f"config the same in every row ({len(constant)})"]
    sections = [(_group_heading(group, frame),
                 [[_field(c, group), _spread(frame[c])[0],
                   _bracket(config_unit(c, hav_kind))] for c in cols])
                for group, cols in config_groups(constant).items()]
    lines += format_sections(sections) or ["  (none)"]

    metrics = [m for m in _metric_order(metric_columns(frame)) if ok[m].notna().any()]
    lines += ["", f"metrics (over the {len(ok)} ok and weak-regime rows)"]
    if metrics:
        rows = []
        for m in metrics:
            values = ok[m].astype(float)
            values = values[np.isfinite(values)]
            info = metric_info(m)
            rows.append([info.label, format_value(values.min()), format_value(values.median()),
                         format_value(values.max()), _bracket(info.unit), m])
        lines += format_table(rows, ["metric", "min", "median", "max", "unit", "column"],
                              right=(1, 2, 3), indent="  ")
    else:
        lines.append("  (none)")
    lines += [""] + _provenance_lines(store.provenance)
    return "\n".join(lines)


# --------------------------------------------------------------------------- diff


def _same(a: Any, b: Any) -> bool:
    if _missing(a) and _missing(b):
        return True
    if _missing(a) or _missing(b):
        return False
    return bool(a == b)


def metric_deltas(a: pd.Series, b: pd.Series) -> list[tuple[str, float, float, float]]:
    """``(metric, a, b, delta %)`` for every metric of either run, sorted by
    ``|delta|`` (largest first); delta is ``(b - a) / |a|`` in %, NaN where it is
    undefined (``a`` zero and ``b`` not, or a value missing), those last."""
    names = _metric_order(dict.fromkeys(
        metric_columns(a.to_frame().T) + metric_columns(b.to_frame().T)))
    out = []
    for name in names:
        va, vb = a.get(name), b.get(name)
        if _missing(va) and _missing(vb):
            continue
        fa = math.nan if _missing(va) else float(va)
        fb = math.nan if _missing(vb) else float(vb)
        if fa == fb:
            delta = 0.0
        elif fa != 0.0 and math.isfinite(fa) and math.isfinite(fb):
            delta = (fb - fa) / abs(fa) * 100.0
        else:
            delta = math.nan
        out.append((name, fa, fb, delta))
    return sorted(out, key=lambda t: (math.isnan(t[3]), -abs(t[3]) if not math.isnan(t[3])
                                      else 0.0))


def _format_delta(delta: float) -> str:
    if math.isnan(delta):
        return "n/a"
    if delta == 0:
        return "0 %"
    return f"{delta:+.3g} %" if abs(delta) >= 0.01 else f"{delta:+.2e} %"


def config_differences(a: Run, b: Run) -> list[list[str]]:
    """The config values and group choices that differ between two runs:
    ``[[key, A, B, [unit]], ...]`` (a choice as ``hav (choice)``), in column order;
    what ``runs diff`` and the dashboard show."""
    ra, rb = a.row, b.row
    keys = list(dict.fromkeys(
        [c for c in ra.index if c.startswith(("group.", "cfg."))]
        + [c for c in rb.index if c.startswith(("group.", "cfg."))]))
    rows = []
    for k in keys:
        if _same(ra.get(k), rb.get(k)):
            continue
        name = k[4:] if k.startswith("cfg.") else f"{k[6:]} (choice)"
        unit = config_unit(k, a.hav_kind if a.hav_kind == b.hav_kind else None) \
            if k.startswith("cfg.") else ""
        rows.append([name, format_value(ra.get(k)), format_value(rb.get(k)), _bracket(unit)])
    return rows


def format_delta(delta: float) -> str:
    """A metric's change in % as ``runs diff`` writes it (``+3.2 %``, ``n/a``)."""
    return _format_delta(delta)


def format_diff(a: Run, b: Run) -> str:
    """Two runs side by side: what they are, the config values that differ (with
    units) and every metric's change from A to B in %, largest first."""
    ra, rb = a.row, b.row
    head = [
        ["", "A", "B"],
        ["run", a.run_id, b.run_id],
        ["store", _where(a.store, ra), _where(b.store, rb)],
        ["status", str(ra["status"]), str(rb["status"])],
        ["regime", format_value(ra.get("regime")), format_value(rb.get("regime"))],
        ["orbit", format_value(ra.get("orbit")), format_value(rb.get("orbit"))],
        ["evidence", _evidence(ra), _evidence(rb)],
    ]
    lines = format_table(head)
    if a.run_id == b.run_id:
        lines.append("(the same run id: the same configuration and package version)")

    rows = config_differences(a, b)
    lines += ["", f"config: {len(rows)} " + ("value differs" if len(rows) == 1
                                            else "values differ")]
    if rows:
        lines += format_table(rows, ["key", "A", "B", "unit"], right=(1, 2), indent="  ")

    deltas = metric_deltas(ra, rb)
    lines += ["", "metrics: B against A"]
    if deltas:
        rows = []
        for name, va, vb, delta in deltas:
            info = metric_info(name)
            rows.append([info.label, format_value(va), format_value(vb), _format_delta(delta),
                         _bracket(info.unit), name])
        lines += format_table(rows, ["metric", "A", "B", "change", "unit", "column"],
                              right=(1, 2, 3), indent="  ")
    else:
        lines.append("  (none: both runs failed)")
    return "\n".join(lines)
