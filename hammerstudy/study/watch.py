"""Watch a run store while a study writes it: read what is stored so far, cheaply and
without failing on one bad file, and say how far the study is.

A dashboard polls a store every few seconds while the study's workers fill it, so
reading it again must cost little and must never stop at a damaged file:

* :class:`LiveStore` keeps every row file it has read (``results.parquet`` and the
  parts, :mod:`~hammerstudy.study.store`) by its name, size, modification time and
  inode, and on :meth:`LiveStore.snapshot` reads only the files that are new or
  changed; the rows of the others are kept as one table. A file that cannot be read (a
  damaged part, a foreign Parquet file) is left out and named in
  :attr:`StoreSnapshot.problems`, one line each, instead of raising; the rows of the
  other files are shown. A part that a collect merges and removes while it is listed
  is listed again (the rows are then in ``results.parquet``).
* :func:`study_plan` reads the study's configuration from the store's provenance (the
  ``config_yaml`` every part carries) and its study file, to know the kind, the
  factors in design order and the number of rows planned (as its kind declares it:
  :func:`hammerstudy.kinds.planned_rows`, which the app hands in).
* :func:`study_progress` gives the rows stored of planned, the rate and the ETA, and
  whether the study is running, stopped or finished (:data:`STATES`).

Nothing here writes: a watcher may look at a store it cannot write, and never changes
one.
"""

from __future__ import annotations

import datetime as _dt
import math
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd
import pyarrow as pa
import pyarrow.compute as pc
import yaml

from .store import (
    PARTS_DIR,
    RESULTS_FILE,
    RunStore,
    StoreError,
    combine,
    read_metadata,
    read_parquet_file,
    strip_prefix,
    to_frame,
)

__all__ = [
    "LiveStore",
    "StoreSnapshot",
    "StudyPlan",
    "StudyProgress",
    "study_plan",
    "study_progress",
    "STATES",
    "RUNNING",
    "STOPPED",
    "FINISHED",
    "RATE_ROWS",
    "QUIET_S",
    "QUIET_GAPS",
]

RUNNING, STOPPED, FINISHED = "running", "stopped", "finished"
#: What a study is doing: rows still arriving, no row for a while before the plan was
#: complete (interrupted or killed: run the same command to resume), or all stored.
STATES = (RUNNING, STOPPED, FINISHED)
#: The rate is measured over the last this many rows (or all, when fewer).
RATE_ROWS = 200
#: A study is ``running`` while its newest row file is younger than the larger of
#: ``QUIET_S`` and ``QUIET_GAPS`` times the typical gap between its row files: a batch
#: of slow rows can take minutes, and a study that stopped must not look alive for long.
QUIET_S = 120.0
QUIET_GAPS = 10.0


# --------------------------------------------------------------------------- reading


@dataclass
class StoreSnapshot:
    """What a store held when it was read: its rows (deduplicated as
    :meth:`RunStore.read` does), one line per file that could not be read, the
    provenance of ``results.parquet`` (else of the newest part) and when its newest row
    file was written."""

    root: Path
    table: pa.Table
    problems: list[str]
    provenance: dict[str, str]
    files: int
    newest_write: float | None
    #: seconds between the modification times of the row files, oldest first
    gaps: list[float] = field(default_factory=list)
    _frame: pd.DataFrame | None = field(default=None, repr=False)

    @property
    def frame(self) -> pd.DataFrame:
        """The rows as a DataFrame (:func:`~hammerstudy.study.store.to_frame`), made once."""
        if self._frame is None:
            self._frame = to_frame(self.table)
        return self._frame

    @property
    def config(self) -> dict[str, Any]:
        """The study's configuration (the provenance's ``config_yaml``), ``{}`` without one."""
        return parse_config(self.provenance.get("config_yaml"))


def parse_config(text: str | None) -> dict[str, Any]:
    """The configuration YAML a store file carries, as a dict (``{}`` when absent or
    unreadable: a watcher shows what it can)."""
    if not text:
        return {}
    try:
        config = yaml.safe_load(text)
    except yaml.YAMLError:
        return {}
    return config if isinstance(config, dict) else {}


def _relative(root: Path, path: Path) -> str:
    try:
        return str(path.relative_to(root))
    except ValueError:  # pragma: no cover - every file is under root
        return str(path)


class LiveStore:
    """A store directory read again and again, each file once (see the module
    docstring). ``columns`` (:meth:`set_columns`) keeps only some columns of every file
    (the core columns always): what a reader of many parts needs, while
    :meth:`full_rows` reads one run's row with every column. Not thread-safe: give each
    thread its own, or hold a lock."""

    def __init__(self, root: str | os.PathLike,
                 columns: Callable[[str], bool] | None = None) -> None:
        self.root = Path(root)
        self._store = RunStore(self.root)
        self._columns = columns
        # name -> (file key, table or the problem line)
        self._files: dict[str, tuple[tuple, pa.Table | str]] = {}
        self._combined: pa.Table | None = None  # every readable file's rows, not deduplicated
        self._combined_names: tuple[str, ...] = ()
        self._last: StoreSnapshot | None = None

    def set_columns(self, columns: Callable[[str], bool] | None) -> None:
        """Keep only the columns ``columns`` keeps from now on (every file is read
        again on the next :meth:`snapshot` when it changes)."""
        if columns is not self._columns:
            self._columns = columns
            self._files.clear()
            self._combined, self._combined_names, self._last = None, (), None

    def peek_provenance(self) -> dict[str, str]:
        """The provenance of ``results.parquet`` (else of the newest part) from its
        schema alone, without reading rows; ``{}`` when no file has one."""
        listing = self._listing()
        collected = [path for name, path, _, _ in listing if name == RESULTS_FILE]
        parts = [path for name, path, _, _ in listing if name != RESULTS_FILE]
        for path in [*collected, *reversed(parts)]:
            try:
                return strip_prefix(read_metadata(path))
            except (StoreError, FileNotFoundError):
                continue
        return {}

    def full_rows(self, run_id: str) -> pa.Table:
        """Every row stored under ``run_id``, with all its columns, deduplicated (the
        files that hold it are read whole)."""
        tables = []
        for name, (_, table) in list(self._files.items()):
            if isinstance(table, pa.Table) and pc.any(pc.equal(table["run_id"], run_id)).as_py():
                try:
                    whole = read_parquet_file(self.root / name)
                except (StoreError, FileNotFoundError):
                    continue
                tables.append(whole.filter(pc.equal(whole["run_id"], run_id)))
        return combine(tables) if tables else combine([])

    def _listing(self) -> list[tuple[str, Path, tuple, float]]:
        for _attempt in range(20):
            out = []
            try:
                for path in self._store.files():
                    stat = path.stat()
                    key = (stat.st_size, stat.st_mtime_ns, stat.st_ino)
                    out.append((_relative(self.root, path), path, key, stat.st_mtime))
                return out
            except FileNotFoundError:
                continue  # a collect removed a part after it was listed: list again
        return []  # pragma: no cover - parts keep vanishing; show nothing this time

    def snapshot(self) -> StoreSnapshot:
        """Read what is new since the last call and return the whole store's state."""
        listing = self._listing()
        keys = tuple((name, key) for name, _, key, _ in listing)
        if self._last is not None and keys == getattr(self, "_keys", None):
            return self._last
        present = {name for name, *_ in listing}
        for name in list(self._files):
            if name not in present:
                del self._files[name]
        new_tables: list[pa.Table] = []
        changed = False
        for name, path, key, _mtime in listing:
            known = self._files.get(name)
            if known is not None and known[0] == key:
                continue
            changed = changed or known is not None
            try:
                table: pa.Table | str = read_parquet_file(path, self._columns)
            except FileNotFoundError:
                continue  # gone since the listing: its rows are in results.parquet now
            except StoreError as error:  # the line names the file: keep the reason only
                line = str(error).splitlines()[0]
                table = line[len(str(path)):].lstrip(": ") if line.startswith(str(path)) \
                    else line
            self._files[name] = (key, table)
            if isinstance(table, pa.Table):
                new_tables.append(table)
        readable = tuple(n for n, (_, t) in self._files.items() if isinstance(t, pa.Table))
        grown = set(self._combined_names) <= set(readable) and not changed
        if self._combined is not None and grown:
            tables = [self._combined, *new_tables] if new_tables else [self._combined]
        else:  # a file went away or changed (a collect): start again from the files
            tables = [t for _, t in self._files.values() if isinstance(t, pa.Table)]
        self._combined = combine(tables, dedup=False) if tables else None
        self._combined_names = readable
        rows = combine([self._combined]) if self._combined is not None else combine([])
        problems = [f"{name}: {t}" for name, (_, t) in sorted(self._files.items())
                    if isinstance(t, str)]
        mtimes = sorted(m for *_, m in listing)
        snapshot = StoreSnapshot(
            root=self.root, table=rows, problems=problems,
            provenance=self._provenance(), files=len(listing),
            newest_write=mtimes[-1] if mtimes else None,
            gaps=[b - a for a, b in zip(mtimes, mtimes[1:], strict=False)])
        self._keys = keys
        self._last = snapshot
        return snapshot

    def _provenance(self) -> dict[str, str]:
        """``results.parquet``'s provenance, else the newest readable part's."""
        readable = {n: t for n, (_, t) in self._files.items() if isinstance(t, pa.Table)}
        if RESULTS_FILE in readable:
            chosen = readable[RESULTS_FILE]
        else:
            parts = sorted(n for n in readable if n.startswith(PARTS_DIR + os.sep))
            if not parts:
                return {}
            chosen = readable[parts[-1]]
        meta = {k.decode(): v.decode() for k, v in (chosen.schema.metadata or {}).items()}
        return strip_prefix(meta)


# --------------------------------------------------------------------------- the plan


@dataclass
class StudyPlan:
    """What a store's study set out to do, as far as its configuration tells."""

    #: ``study.kind`` (``sobol``, ``grid``, ``optimize``, ...), ``single`` for a run,
    #: ``""`` when the store carries no study configuration (a sweep)
    kind: str
    #: rows the study will store when complete; None when unknown
    planned: int | None
    #: the study file's description
    description: str = ""
    #: the factors in design order (``tool.speed_bpm``: no ``cfg.`` prefix)
    factors: list[str] = field(default_factory=list)
    #: rows per Saltelli block (Sobol') or per trajectory (Morris)
    block: int | None = None
    #: the ``study.*`` settings as stored
    settings: dict[str, Any] = field(default_factory=dict)
    #: the study file, when it could be loaded
    study_file: Any = None
    #: why something is unknown (one line), else ""
    note: str = ""


#: How many rows a kind of study stores and in what blocks, from its settings and study
#: file: ``planner(kind, settings, study_file) -> (rows, rows per block)``, each None
#: where unknown (each kind declares it: :func:`hammerstudy.kinds.planned_rows`).
Planner = Callable[[str, Any, Any], tuple[int | None, int | None]]


def study_plan(config: Mapping[str, Any], planner: Planner | None = None,
               parsers: Mapping[str, Callable[[Any, str], Any]] | None = None) -> StudyPlan:
    """The plan of the study whose configuration is ``config`` (a store's
    ``config_yaml``, :attr:`StoreSnapshot.config`). The study file is looked up by its
    ``study.design`` name among the package's study files (or as the path it was given);
    a study file that cannot be found, or whose factors no longer match, leaves the
    factors and the planned rows unknown and says so in ``note``. ``planner`` (the
    study kinds', which the app hands in) gives the planned rows and their blocks;
    without it they stay unknown. ``parsers`` read the study-file fields of a kind's own
    (a comparison's ``variants``: the kinds', which the app hands in too); without them
    a study file with such a field is not read here."""
    from .settings import StudySettings
    from .study_file import load_study_file

    study = dict(config.get("study") or {})
    kind = str(study.get("kind") or "")
    if not kind:
        return StudyPlan("", None, note="no study configuration stored")
    if kind == "single":
        return StudyPlan(kind, 1, settings=study)
    design = str(study.get("design") or "")
    if not design:
        return StudyPlan(kind, None, settings=study, note="no study file named")
    try:
        study_file = load_study_file(design, parsers=parsers)
    except ValueError as error:
        return StudyPlan(kind, None, settings=study,
                         note=f"study file {design!r} not found here ({_first(error)})")
    factors = list(study_file.factors)
    plan = StudyPlan(kind, None, description=" ".join(study_file.description.split()),
                     factors=factors, settings=study, study_file=study_file)
    try:
        settings = StudySettings(**study)
    except (TypeError, ValueError) as error:
        plan.note = f"study settings not readable here ({_first(error)})"
        return plan
    if planner is not None:
        try:
            plan.planned, plan.block = planner(kind, settings, study_file)
        except ValueError as error:  # a kind this installation does not know
            plan.note = _first(error)
    return plan


def _first(error: BaseException) -> str:
    text = str(error).strip()
    return text.splitlines()[0] if text else type(error).__name__


def check_factors(plan: StudyPlan, columns: Any) -> StudyPlan:
    """``plan`` with its factors dropped (and a note) when the rows lack one of them:
    the study file changed since the study ran."""
    if not plan.factors:
        return plan
    missing = [f for f in plan.factors if f"cfg.{f}" not in set(columns)]
    if missing:
        plan.note = (f"the study file's factor {missing[0]} is not among the rows' "
                     "columns: the file changed since the study ran; no indices")
        plan.factors, plan.block = [], None
    return plan


# --------------------------------------------------------------------------- progress


@dataclass
class StudyProgress:
    """How far a study is: rows stored of planned, counts by status, the rate over the
    last :data:`RATE_ROWS` rows, the ETA while it runs, and its :data:`STATES` state."""

    stored: int
    planned: int | None
    failed: int
    state: str
    started: _dt.datetime | None
    last_row: _dt.datetime | None
    #: rows per second over the last rows (None with fewer than two rows)
    rate_per_s: float | None
    #: seconds to the planned rows at that rate, while running (None otherwise)
    eta_s: float | None


def _utc(value: Any) -> _dt.datetime | None:
    if value is None or value is pd.NaT or (isinstance(value, float) and math.isnan(value)):
        return None
    return pd.Timestamp(value).to_pydatetime(warn=False)


def study_progress(snapshot: StoreSnapshot, planned: int | None, *,
                   now: float) -> StudyProgress:
    """The progress of the study whose store is ``snapshot`` (``now``: the time, epoch
    seconds). The state is ``finished`` once ``planned`` rows are stored (or, with no
    plan, once nothing has been written for the quiet time), ``running`` while the
    newest row file is younger than the quiet time (:data:`QUIET_S`,
    :data:`QUIET_GAPS`), ``stopped`` otherwise."""
    frame = snapshot.frame
    stored = len(frame)
    failed = int((frame["status"] == "failed").sum()) if stored else 0
    times = frame["finished_at"].dropna().sort_values() if stored else pd.Series([], dtype=object)
    started = last = None
    if len(times):
        first = times.iloc[0]
        wall = frame.loc[frame["finished_at"] == first, "wall_time_s"].astype(float)
        lead = float(wall.iloc[0]) if len(wall) and math.isfinite(wall.iloc[0]) else 0.0
        started = _utc(first - pd.Timedelta(seconds=lead))
        last = _utc(times.iloc[-1])
    rate = None
    if len(times) >= 2:
        recent = times.iloc[-RATE_ROWS:]
        span = (recent.iloc[-1] - recent.iloc[0]).total_seconds()
        if span > 0:
            rate = (len(recent) - 1) / span
    gaps = sorted(snapshot.gaps)
    typical = gaps[len(gaps) // 2] if gaps else 0.0
    quiet = max(QUIET_S, QUIET_GAPS * typical)
    fresh = snapshot.newest_write is not None and now - snapshot.newest_write < quiet
    if planned is not None and stored >= planned:
        state = FINISHED
    elif fresh:
        state = RUNNING
    elif planned is None:
        state = FINISHED
    else:
        state = STOPPED
    eta = None
    if state == RUNNING and planned is not None and rate:
        eta = max(0.0, (planned - stored) / rate)
    return StudyProgress(stored, planned, failed, state, started, last, rate, eta)
