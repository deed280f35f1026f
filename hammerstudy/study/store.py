"""The run store: one Parquet row per run, written in atomic parts, collected into one file.

Layout of a store directory ``root``::

    root/results.parquet          collected rows (written by :meth:`RunStore.collect`)
    root/parts/part-*.parquet     rows not collected yet, one file per batch
    root/parts/.part-*.tmp        a part being written; every reader ignores it
    root/.collect.lock            serialises concurrent collect steps
    root/reports/*.parquet        secondary tables a report writes (``pareto.parquet``):
                                  not rows, and never read as rows

The rows are ``results.parquet`` and ``parts/*.parquet``, and nothing else: a report's
own tables go into ``reports/``, outside the row files, so that a reader listing the
row files (below) does not count a report's rows as runs.

Every file is written to a temporary name in its final directory, fsynced and moved
into place with :func:`os.replace`, so a reader sees either the whole part or none
of it, also when the writer is killed. Parts from concurrent jobs never clash (the
name holds the time, the process id and a random suffix). :meth:`RunStore.collect`
merges ``results.parquet`` and every part into a new ``results.parquet`` and then
removes the merged parts; a reader running at the same time retries when a part
it listed has gone, so it never misses a row.

Columns of a row (one row per run):

=====================  ===========  =====================================================
column                 type         meaning
=====================  ===========  =====================================================
``run_id``             string       hash of the model configuration (``info["config_hash"]``,
                                    :func:`run_id`, ``Case.config_hash``)
``study_id``           string       the study (or sweep) the run belongs to
``sample_index``       int64        row of the design / job number of the sweep
``status``             string       ``ok`` (regime ``working``), ``weak-regime`` (it
                                    ran, but ``sealed``, ``no_impact``,
                                    ``multi_impact`` or ``skipped_blows``), ``failed``
                                    (no metrics)
``regime``             string       :data:`~hammerstudy.sim.run.REGIMES`; null
                                    when failed
``orbit``              string       :data:`~hammerstudy.sim.run.ORBITS` (``periodic``,
                                    ``unstable``, ``quasi_periodic``,
                                    ``not_converged``); null when failed
``orbit_borderline``   bool         the orbit label lies within its deciding
                                    statistic's error of a threshold (another
                                    tolerance may give the other label); null when
                                    failed
``orbit_evidence``     string       that statistic, its value and error, and the
                                    threshold, in one line; null when failed
``error``              string       ``"ExceptionType: message"`` when failed, else null
``error_kind``         string       ``exception`` / ``diverged`` / ``timeout`` /
                                    ``crash`` / ... when failed, else null
``wall_time_s``        float64      wall time of the run [s]
``finished_at``        timestamp    UTC time the row was made
``overrides``          string       JSON list of the override strings of the run
                                    (``hammerstudy.simulate(json.loads(...))`` reruns
                                    it), null when not given
``variant``            string       a comparison study's variant (``study=compare``):
                                    its rows share their ``sample_index`` across the
                                    variants; absent in other stores
``group.<g>``          string       group choices: ``group.hav`` = ``adewusi_6dof_p75``
``cfg.<path>``         see below    every value of the model configuration (the tool,
                                    hav, glove, workpiece, sim and exposure groups), by
                                    its dotted path: ``cfg.tool.speed_bpm``;
                                    list items as ``cfg.hav.masses_kg[0]``
``<metric>``           float64      every metric under its own plain name
                                    (``handle_acc_hw_rms_m_s2``); no dot in the name
``stat.<name>``        float64      integrator statistics (``stat.accepted_steps``)
``info.<name>``        inferred     free extra values a caller adds
=====================  ===========  =====================================================

Config values: numbers (int or float) are float64, booleans bool (pandas
``boolean`` when read through this module), text string. A column whose values
disagree in type across parts is read as string. Columns missing in a part
(metrics of other hand models, metrics of failed runs) are null / NaN there.

Provenance (:func:`provenance_metadata`) is in the Parquet schema metadata of every
file, keys prefixed ``hammerstudy.``: ``hammerstudy.store_format`` marks a file as
ours, then ``version``, ``git_revision``, ``git_dirty``, ``python``, ``platform``, ``lib.<dist>``,
``created_at`` and ``config_yaml`` (the full study config, when given). A collected
file carries the provenance of the process that collected it (with the study
config of its inputs when the collecting store was given none) plus
``hammerstudy.provenance_history``: a JSON list of every distinct provenance
(without time stamp and config) among the merged files, so runs made by different
code revisions (a resume after a change) stay visible.

Reading back: plain ``pandas.read_parquet("root/results.parquet")``; duckdb
``SELECT * FROM read_parquet('outputs/**/results.parquet', union_by_name = true)``
(every store under ``outputs/``, its collected rows; a finished study, sweep or run
has collected all of them), and while a study runs ``SELECT * FROM
read_parquet(['root/results.parquet', 'root/parts/*.parquet'], union_by_name = true)``
(DuckDB refuses a pattern that matches no file); quote column names with dots:
``"cfg.tool.speed_bpm"``. ``root/**/*.parquet`` is not the rows: it takes
``reports/`` too. Or :func:`hammerstudy.results.load`, which also deduplicates.

Deduplication: rows with the same ``(study_id, variant, sample_index, run_id)`` are one
run tried more than once (a resume, a rerun of a failure); :meth:`RunStore.read` keeps
the latest successful row (``ok`` or ``weak-regime``), else the latest row. (The
variant is part of the key, so that two variants of a comparison that give one sample
the same configuration keep a row each.)

>>> store = RunStore("outputs/studies/oat")                          # doctest: +SKIP
>>> store.write_part([record_from_result(res, study_id="oat", sample_index=0,
...                                      group_choices={"hav": "iso10068_4dof"})])
>>> done = store.completed_run_ids("oat")      # resume: skip these
>>> store.collect()                            # -> outputs/studies/oat/results.parquet
>>> store.read("oat")                          # pandas DataFrame, one row per run

This module does not import Hydra or OmegaConf: configs arrive as plain dicts.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import json
import math
import numbers
import os
import platform
import subprocess
import time
import uuid
from collections.abc import Callable, Iterable, Mapping, Sequence
from functools import lru_cache
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from .._version import __version__
from ..sim.case import config_hash
from ..sim.run import OK_REGIMES as SIM_OK_REGIMES

__all__ = [
    "StoreError",
    "RunStore",
    "record_from_result",
    "record_failure",
    "run_id",
    "flatten_config",
    "provenance_metadata",
    "strip_prefix",
    "read_parquet_file",
    "combine",
    "to_frame",
    "read_metadata",
    "CORE_COLUMNS",
    "VARIANT_COLUMN",
    "OK_REGIMES",
    "SUCCESS_STATUSES",
    "STATUSES",
    "RESULTS_FILE",
    "PARTS_DIR",
    "REPORTS_DIR",
]

#: Regimes whose run counts as ``ok``; every other regime gives ``weak-regime``.
OK_REGIMES = SIM_OK_REGIMES
#: The statuses of a row.
STATUSES = ("ok", "weak-regime", "failed")
#: Statuses of a run that completed (a rerun would give the same row): resume skips them.
SUCCESS_STATUSES = ("ok", "weak-regime")
#: Known failure kinds (``error_kind``); others are accepted.
ERROR_KINDS = ("exception", "diverged", "timeout", "crash")

RESULTS_FILE = "results.parquet"
PARTS_DIR = "parts"
#: Where a report puts its secondary tables (``pareto.parquet``): not rows.
REPORTS_DIR = "reports"
FORMAT_VERSION = "1"
META_PREFIX = "hammerstudy."
_FORMAT_KEY = META_PREFIX + "store_format"

#: The fixed leading columns and their Arrow types.
CORE_SCHEMA = pa.schema(
    [
        ("run_id", pa.string()),
        ("study_id", pa.string()),
        ("sample_index", pa.int64()),
        ("status", pa.string()),
        ("regime", pa.string()),
        ("orbit", pa.string()),
        ("orbit_borderline", pa.bool_()),
        ("orbit_evidence", pa.string()),
        ("error", pa.string()),
        ("error_kind", pa.string()),
        ("wall_time_s", pa.float64()),
        ("finished_at", pa.timestamp("us", tz="UTC")),
        ("overrides", pa.string()),
    ]
)
CORE_COLUMNS = tuple(CORE_SCHEMA.names)
#: The column of a comparison study's variant name (text; absent in other stores).
VARIANT_COLUMN = "variant"
_DEDUP_KEY = ("study_id", VARIANT_COLUMN, "sample_index", "run_id")
_LIBRARIES = ("numpy", "scipy", "numba", "pandas", "pyarrow", "SALib", "hydra-core", "omegaconf")


class StoreError(ValueError):
    """A store file that cannot be read as a hammerstudy run-store file (one line,
    naming the file), or an invalid record."""


# --------------------------------------------------------------------------- records


def run_id(config: Mapping) -> str:
    """The run id of a model configuration: :func:`hammerstudy.sim.case.config_hash`
    (SHA-256 of the configuration and the package version, first 16 hex digits)."""
    return config_hash(config)


def flatten_config(config: Mapping, prefix: str = "cfg") -> dict:
    """Nested config -> ``{"cfg.tool.speed_bpm": 1830.0, ...}``.

    Dict keys join with ``.``, list items as ``name[i]``; an empty list or dict gives
    no column. Values are left as they are (typing happens when a part is written).
    """
    out: dict = {}

    def walk(value, path: str) -> None:
        if isinstance(value, Mapping):
            for key, item in value.items():
                walk(item, f"{path}.{key}")
        elif isinstance(value, (list, tuple)):
            for i, item in enumerate(value):
                walk(item, f"{path}[{i}]")
        else:
            out[path] = value

    walk(config, prefix)
    return out


def _now() -> _dt.datetime:
    return _dt.datetime.now(_dt.UTC)


def _overrides_text(overrides: Sequence[str] | None) -> str | None:
    return None if overrides is None else json.dumps(list(overrides))


def _base_record(study_id, sample_index, group_choices, overrides) -> dict:
    if not isinstance(study_id, str) or not study_id:
        raise StoreError(f"study_id must be a non-empty string, not {study_id!r}")
    if isinstance(sample_index, bool) or not isinstance(sample_index, numbers.Integral):
        raise StoreError(f"sample_index must be an integer, not {sample_index!r}")
    record = {"study_id": study_id, "sample_index": int(sample_index),
              "finished_at": _now(), "overrides": _overrides_text(overrides)}
    for group, choice in (group_choices or {}).items():
        record[f"group.{group}"] = None if choice is None else str(choice)
    return record


def record_from_result(
    result,
    *,
    study_id: str,
    sample_index: int,
    group_choices: Mapping[str, str] | None = None,
    overrides: Sequence[str] | None = None,
    extra: Mapping[str, object] | None = None,
) -> dict:
    """One row from a :class:`~hammerstudy.sim.run.SimulationResult` of
    :func:`hammerstudy.simulate` (needs ``info["config"]``; ``info["config_hash"]``
    is the run id, computed from the config when absent).

    ``status`` is ``ok`` for the regimes in :data:`OK_REGIMES`, ``weak-regime`` for
    the others. ``extra`` values go to ``info.<key>`` columns.
    """
    config = result.info.get("config")
    if config is None:
        raise StoreError("result.info has no 'config': use hammerstudy.simulate, which sets it")
    record = _base_record(study_id, sample_index, group_choices, overrides)
    record.update(
        run_id=result.info.get("config_hash") or run_id(config),
        status="ok" if result.regime in OK_REGIMES else "weak-regime",
        regime=result.regime,
        orbit=getattr(result, "orbit", None),
        orbit_borderline=getattr(result, "orbit_borderline", None),
        orbit_evidence=getattr(result, "orbit_evidence", None),
        error=None,
        error_kind=None,
        wall_time_s=float(result.wall_time_s),
    )
    record.update(flatten_config(config))
    for name, value in result.metrics.items():
        if "." in name or "[" in name or name in CORE_SCHEMA.names:
            raise StoreError(f"metric name {name!r} clashes with the store's column names")
        record[name] = float(value)
    for name, value in getattr(result, "stats", {}).items():
        record[f"stat.{name}"] = float(value)
    for name, value in (extra or {}).items():
        record[f"info.{name}"] = value
    return record


def record_failure(
    config: Mapping | None,
    *,
    study_id: str,
    sample_index: int,
    error: BaseException | str,
    kind: str = "exception",
    wall_time_s: float = math.nan,
    run_id_: str | None = None,
    group_choices: Mapping[str, str] | None = None,
    overrides: Sequence[str] | None = None,
    extra: Mapping[str, object] | None = None,
) -> dict:
    """One ``failed`` row: config columns, the error text and kind, no metrics.

    ``config`` is the resolved config when there is one (the run id is its hash,
    the same as a successful run's, so a resume retries it); when composition
    itself failed pass ``config=None`` with ``overrides`` (the run id is then the
    hash of the overrides) or an explicit ``run_id_``. ``kind`` is one of
    :data:`ERROR_KINDS` or any other short label.
    """
    if config is None and run_id_ is None and overrides is None:
        raise StoreError("record_failure needs a config, overrides or run_id_")
    if run_id_ is None:
        run_id_ = run_id(config if config is not None else {"overrides": list(overrides)})
    if isinstance(error, BaseException):
        text = f"{type(error).__name__}: {error}"
    else:
        text = str(error)
    record = _base_record(study_id, sample_index, group_choices, overrides)
    record.update(
        run_id=run_id_,
        status="failed",
        regime=None,
        orbit=None,
        error=text,
        error_kind=str(kind),
        wall_time_s=float(wall_time_s),
    )
    if config is not None:
        record.update(flatten_config(config))
    for name, value in (extra or {}).items():
        record[f"info.{name}"] = value
    return record


# --------------------------------------------------------------------------- provenance


def _run_git(args: list[str], cwd: Path) -> str | None:
    try:
        out = subprocess.run(["git", *args], cwd=cwd, capture_output=True, text=True,
                             timeout=10, check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout if out.returncode == 0 else None


@lru_cache(maxsize=1)
def _git_state() -> tuple[str, str]:
    """(revision, dirty) of the repository holding the package, or "unknown"."""
    package_dir = Path(__file__).resolve().parents[1]
    top = _run_git(["rev-parse", "--show-toplevel"], package_dir)
    # a package installed into a venv inside some repository is not that repository's
    if top is None or _run_git(["check-ignore", "-q", str(package_dir)], package_dir) is not None:
        return "unknown", "unknown"
    revision = (_run_git(["rev-parse", "HEAD"], package_dir) or "").strip() or "unknown"
    status = _run_git(["status", "--porcelain"], package_dir)
    dirty = "unknown" if status is None else ("true" if status.strip() else "false")
    return revision, dirty


def _library_version(dist: str) -> str:
    from importlib import metadata

    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return "not installed"


@lru_cache(maxsize=1)
def _static_provenance() -> tuple[tuple[str, str], ...]:
    revision, dirty = _git_state()
    items = {
        "version": __version__,
        "git_revision": revision,
        "git_dirty": dirty,
        "python": platform.python_version(),
        "platform": platform.platform(),
    }
    for dist in _LIBRARIES:
        items[f"lib.{dist}"] = _library_version(dist)
    return tuple(items.items())


def provenance_metadata(config_yaml: str | None = None) -> dict[str, str]:
    """Provenance as Parquet metadata: ``{"hammerstudy.version": "0.1.0", ...}``.

    Keys (after the ``hammerstudy.`` prefix): ``store_format``, ``version``,
    ``git_revision`` (``"unknown"`` outside a git checkout), ``git_dirty``
    (``"true"`` / ``"false"`` / ``"unknown"``), ``python``, ``platform``,
    ``lib.<distribution>`` for numpy, scipy, numba, pandas, pyarrow, SALib,
    hydra-core and omegaconf, ``created_at`` (UTC, ISO 8601) and ``config_yaml``
    when given. Git is asked once per process.
    """
    meta = {_FORMAT_KEY: FORMAT_VERSION}
    meta.update({META_PREFIX + k: v for k, v in _static_provenance()})
    meta[META_PREFIX + "created_at"] = _now().isoformat()
    if config_yaml is not None:
        meta[META_PREFIX + "config_yaml"] = config_yaml
    return meta


def strip_prefix(meta: Mapping[str, str]) -> dict[str, str]:
    return {k[len(META_PREFIX):]: v for k, v in meta.items() if k.startswith(META_PREFIX)}


# --------------------------------------------------------------------------- Arrow typing


def _is_bool(v) -> bool:
    return isinstance(v, (bool, np.bool_))


def _is_number(v) -> bool:
    return isinstance(v, numbers.Real) and not _is_bool(v)


def _column_array(name: str, values: list) -> pa.Array:
    """Values of one column, typed by the column-naming scheme."""
    if name in CORE_SCHEMA.names:
        return pa.array(values, type=CORE_SCHEMA.field(name).type)
    if name.startswith("group.") or name == VARIANT_COLUMN:
        return pa.array([None if v is None else str(v) for v in values], type=pa.string())
    if not (name.startswith("cfg.") or name.startswith("info.")):  # metric or stat.*
        try:
            return pa.array([math.nan if v is None else float(v) for v in values],
                            type=pa.float64())
        except (TypeError, ValueError) as exc:
            raise StoreError(f"column {name!r} must hold numbers (a metric): {exc}") from None
    present = [v for v in values if v is not None]
    if not present:
        return pa.nulls(len(values))
    if all(_is_bool(v) for v in present):
        return pa.array([None if v is None else bool(v) for v in values], type=pa.bool_())
    if all(_is_number(v) for v in present):
        return pa.array([math.nan if v is None else float(v) for v in values], type=pa.float64())
    return pa.array([None if v is None else str(v) for v in values], type=pa.string())


def _records_table(records: Sequence[Mapping]) -> pa.Table:
    names: dict[str, None] = dict.fromkeys(CORE_SCHEMA.names)
    for record in records:
        names.update(dict.fromkeys(record))
    missing = [c for c in ("run_id", "study_id", "sample_index", "status") if
               any(record.get(c) is None for record in records)]
    if missing:
        raise StoreError(f"records without {', '.join(missing)}: make them with "
                         "record_from_result / record_failure")
    bad = {r["status"] for r in records} - set(STATUSES)
    if bad:
        raise StoreError(f"unknown status {sorted(bad)}: must be one of {list(STATUSES)}")
    arrays = [_column_array(n, [record.get(n) for record in records]) for n in names]
    return pa.Table.from_arrays(arrays, names=list(names))


def _column_rank(name: str) -> int:
    if name in CORE_SCHEMA.names:
        return 0
    for rank, prefix in enumerate(("group.", "cfg."), start=1):
        if name.startswith(prefix):
            return rank
    if name.startswith("stat."):
        return 4
    if name.startswith("info."):
        return 5
    return 3  # metric


def _ordered(names: Iterable[str]) -> list[str]:
    names = list(names)
    core = [n for n in CORE_SCHEMA.names if n in names]
    rest = sorted((n for n in names if n not in CORE_SCHEMA.names),
                  key=lambda n: _column_rank(n))  # stable: keeps first-seen order within a rank
    return core + rest


def _unify(tables: Sequence[pa.Table]) -> pa.Table:
    """Concatenate tables with different columns: union of columns, nulls where a
    table lacks one, int promoted to float, and a type conflict read as string."""
    types: dict[str, set] = {}
    for table in tables:
        for field in table.schema:
            types.setdefault(field.name, set())
            if not pa.types.is_null(field.type):
                types[field.name].add(field.type)
    target: dict[str, pa.DataType] = {}
    for name, found in types.items():
        if name in CORE_SCHEMA.names:
            target[name] = CORE_SCHEMA.field(name).type
        elif not found:
            target[name] = pa.null()
        elif len(found) == 1:
            target[name] = next(iter(found))
        elif all(pa.types.is_integer(t) or pa.types.is_floating(t) for t in found):
            target[name] = pa.float64()
        else:
            target[name] = pa.string()
    order = _ordered(target)
    unified = []
    for table in tables:
        # by position: a lookup by name scans the table's names, which made unifying the
        # hundreds of parts of a running study quadratic in its columns
        position = {n: i for i, n in enumerate(table.column_names)}
        columns = []
        for name in order:
            kind = target[name]
            if name in position:
                column = table.column(position[name])
                if column.type != kind:
                    column = pc.cast(column, kind) if not pa.types.is_null(column.type) else \
                        pa.nulls(len(table), type=kind)
            else:
                column = pa.nulls(len(table), type=kind)
            columns.append(column)
        unified.append(pa.Table.from_arrays(columns, names=order))
    if not unified:
        return CORE_SCHEMA.empty_table()
    return pa.concat_tables(unified)


def _dedup(table: pa.Table) -> pa.Table:
    """Keep one row per ``(study_id, variant, sample_index, run_id)``: the latest
    successful one, else the latest; rows ordered by study, sample index and time."""
    if table.num_rows == 0:
        return table
    variant = (table[VARIANT_COLUMN].to_pylist() if VARIANT_COLUMN in table.column_names
               else [None] * table.num_rows)
    keys = pd.DataFrame({
        "study_id": table["study_id"].to_pylist(),
        VARIANT_COLUMN: ["" if v is None else str(v) for v in variant],
        "sample_index": table["sample_index"].to_numpy(zero_copy_only=False),
        "run_id": table["run_id"].to_pylist(),
        "success": pc.is_in(table["status"], pa.array(SUCCESS_STATUSES)).to_numpy(
            zero_copy_only=False),
        "finished_at": pc.fill_null(pc.cast(table["finished_at"], pa.int64()), -(2**62))
        .to_numpy(zero_copy_only=False),
        "seq": np.arange(table.num_rows),
    })
    keys = keys.sort_values([*_DEDUP_KEY, "success", "finished_at", "seq"], kind="stable")
    keep = keys.drop_duplicates(list(_DEDUP_KEY), keep="last")
    keep = keep.sort_values(["study_id", "sample_index", "finished_at", "seq"], kind="stable")
    return table.take(pa.array(keep["seq"].to_numpy()))


def combine(
    tables: Sequence[pa.Table], study_id: str | None = None, *, dedup: bool = True
) -> pa.Table:
    """Run-store tables as one: union of columns, one study's rows when ``study_id``
    is given, deduplicated (see the module docstring) when ``dedup``."""
    table = _unify(tables) if tables else CORE_SCHEMA.empty_table()
    if study_id is not None:
        table = table.filter(pc.equal(table["study_id"], study_id))
    return _dedup(table) if dedup else table


def to_frame(table: pa.Table) -> pd.DataFrame:
    """A run-store table as a DataFrame: float64 numbers, pandas' string dtype for
    text, nullable ``boolean`` for flags, tz-aware ``finished_at``."""
    mapping = {pa.bool_(): pd.BooleanDtype()}
    frame = table.to_pandas(types_mapper=mapping.get)
    return frame.reset_index(drop=True)


# --------------------------------------------------------------------------- files


def _unreadable(path: Path, exc: BaseException) -> StoreError:
    text = str(exc).strip()
    first = text.splitlines()[0] if text else type(exc).__name__
    return StoreError(f"{path}: not a readable Parquet file ({first}); expected a "
                      "hammerstudy run-store file")


def _check_metadata(path: Path, schema: pa.Schema) -> dict[str, str]:
    meta = {k.decode(): v.decode() for k, v in (schema.metadata or {}).items()}
    fmt = meta.get(_FORMAT_KEY)
    if fmt is None or "run_id" not in schema.names:
        raise StoreError(f"{path}: Parquet file without hammerstudy run-store metadata; "
                         "expected a part or results.parquet written by hammerstudy")
    if fmt != FORMAT_VERSION:
        raise StoreError(f"{path}: run-store format {fmt!r}, this hammerstudy reads "
                         f"format {FORMAT_VERSION!r}")
    return meta


def read_parquet_file(path: str | os.PathLike,
                      columns: Callable[[str], bool] | None = None) -> pa.Table:
    """One run-store file as an Arrow table (schema metadata kept); with ``columns``, only
    the columns it keeps (the core columns always: a reader that needs a few columns of
    many parts reads a fraction of each). A file that is not Parquet, or Parquet without
    the hammerstudy marker, raises :class:`StoreError` (one line, naming the file)."""
    path = Path(path)
    try:
        with pq.ParquetFile(path) as handle:  # the footer parsed once, for both
            names = None if columns is None else [
                n for n in handle.schema_arrow.names if n in CORE_SCHEMA.names or columns(n)]
            table = handle.read(columns=names)
    except FileNotFoundError:
        raise
    except (pa.ArrowException, OSError) as exc:
        raise _unreadable(path, exc) from None
    _check_metadata(path, table.schema)
    _check_core_columns(path, table.schema)
    return table


#: Core columns every row of a store file has, and the Arrow type kinds they may have
#: (a column of nulls only is allowed: a part of failed runs has no regime).
_REQUIRED = {"run_id": "string", "study_id": "string", "sample_index": "integer",
             "status": "string"}


def _check_core_columns(path: Path, schema: pa.Schema) -> None:
    """A file carrying our marker must also have our core columns with their types, or
    merging it would spoil the whole store."""
    checks = {"string": pa.types.is_string, "integer": pa.types.is_integer,
              "float": pa.types.is_floating}
    for name in _REQUIRED:
        if name not in schema.names:
            raise StoreError(f"{path}: run-store file without the core column {name!r}; "
                             "expected a part or results.parquet written by hammerstudy")
    for field in schema:
        core = CORE_SCHEMA.field(field.name).type if field.name in CORE_SCHEMA.names else None
        if core is None or pa.types.is_null(field.type):
            continue
        expected = ("string" if pa.types.is_string(core) else
                    "integer" if pa.types.is_integer(core) else
                    "float" if pa.types.is_floating(core) else None)
        if expected and not checks[expected](field.type):
            raise StoreError(f"{path}: core column {field.name!r} is {field.type}, not "
                             f"{expected}; expected a part or results.parquet written by "
                             "hammerstudy")


def read_metadata(path: str | os.PathLike) -> dict[str, str]:
    """The schema metadata of one run-store file (full ``hammerstudy.`` keys), checked
    like :func:`read_parquet_file` but without reading the rows."""
    path = Path(path)
    try:
        schema = pq.read_schema(path)
    except FileNotFoundError:
        raise
    except (pa.ArrowException, OSError) as exc:
        raise _unreadable(path, exc) from None
    return _check_metadata(path, schema)


def _write_atomic(table: pa.Table, path: Path, metadata: Mapping[str, str]) -> Path:
    """Write ``table`` to ``path`` through a hidden temporary file and os.replace."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}-{uuid.uuid4().hex[:8]}.tmp")
    table = table.replace_schema_metadata(dict(metadata))
    try:
        with open(tmp, "wb") as handle:
            pq.write_table(table, handle, compression="zstd")
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    return path


@contextlib.contextmanager
def _lock(path: Path):
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX: collect must not run concurrently
        yield
        return
    with open(path, "a+") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def _writer_is_gone(path: Path, now: float) -> bool:
    """Whether the process that was writing the temporary file ``path`` has ended."""
    fields = path.name.split("-")  # .part-<stamp>-<pid>-<uuid>-<uuid>.tmp
    if path.name.startswith(".part-") and len(fields) >= 4 and fields[2].isdigit():
        pid = int(fields[2])
        if pid == os.getpid():
            return False
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return True
        except PermissionError:
            return False
        return False
    try:
        return now - path.stat().st_mtime > 3600.0
    except FileNotFoundError:
        return False


def _is_store_file(path: Path) -> bool:
    return path.suffix == ".parquet" and not path.name.startswith(".") and path.is_file()


# --------------------------------------------------------------------------- the store


class RunStore:
    """A directory of run rows: ``parts/*.parquet`` plus ``results.parquet``.

    ``config_yaml`` (the study's full config) goes into the provenance of every
    file this object writes.
    """

    def __init__(self, root: str | os.PathLike, *, config_yaml: str | None = None) -> None:
        self.root = Path(root)
        self.config_yaml = config_yaml

    def __repr__(self) -> str:
        return f"RunStore({str(self.root)!r})"

    @property
    def results_path(self) -> Path:
        return self.root / RESULTS_FILE

    @property
    def parts_dir(self) -> Path:
        return self.root / PARTS_DIR

    def part_paths(self) -> list[Path]:
        """The finished parts, oldest first (temporary files excluded)."""
        if not self.parts_dir.is_dir():
            return []
        return sorted(p for p in self.parts_dir.iterdir() if _is_store_file(p))

    def files(self) -> list[Path]:
        """``results.parquet`` (when there) and the parts, in the order they are read."""
        head = [self.results_path] if self.results_path.is_file() else []
        return head + self.part_paths()

    # -- writing

    def write_part(self, records: Sequence[Mapping]) -> Path | None:
        """Write ``records`` (from :func:`record_from_result` / :func:`record_failure`)
        as one new part, atomically; returns its path (None for no records)."""
        if not records:
            return None
        table = _records_table(records)
        stamp = _now().strftime("%Y%m%dT%H%M%S%f")
        name = f"part-{stamp}-{os.getpid()}-{uuid.uuid4().hex[:8]}.parquet"
        return _write_atomic(table, self.parts_dir / name, provenance_metadata(self.config_yaml))

    def remove_stale_temporaries(self) -> list[Path]:
        """Remove the temporary files (``.part-*.tmp``, ``.results-*.tmp``) a killed
        writer left: a part's name holds its writer's process id, removed when that
        process is gone; a results file's, when older than an hour. Returns them."""
        removed = []
        now = time.time()
        candidates = list(self.parts_dir.glob(".part-*.tmp")) if self.parts_dir.is_dir() else []
        candidates += list(self.root.glob(".results-*.tmp")) if self.root.is_dir() else []
        for path in candidates:
            if not _writer_is_gone(path, now):
                continue
            with contextlib.suppress(FileNotFoundError):
                path.unlink()
                removed.append(path)
        return removed

    def collect(self) -> Path:
        """Merge ``results.parquet`` and every part into a new ``results.parquet``
        (deduplicated, atomically replaced), then remove the merged parts. Parts
        written meanwhile stay for the next collect. With nothing stored it writes an
        empty file with the core columns. Returns the path of ``results.parquet``."""
        with _lock(self.root / ".collect.lock"):
            paths = self.files()
            tables = [read_parquet_file(p) for p in paths]
            table = _dedup(_unify(tables)) if tables else CORE_SCHEMA.empty_table()
            metadata = provenance_metadata(self.config_yaml)
            history: list[dict] = []
            for t in tables:
                meta = {k.decode(): v.decode() for k, v in (t.schema.metadata or {}).items()}
                previous = meta.get(META_PREFIX + "provenance_history")
                entries = json.loads(previous) if previous else [strip_prefix(meta)]
                for entry in entries:
                    entry = {k: v for k, v in entry.items() if k not in
                             ("created_at", "config_yaml", "provenance_history")}
                    if entry not in history:
                        history.append(entry)
                if self.config_yaml is None and META_PREFIX + "config_yaml" in meta:
                    metadata[META_PREFIX + "config_yaml"] = meta[META_PREFIX + "config_yaml"]
            metadata[META_PREFIX + "provenance_history"] = json.dumps(history)
            _write_atomic(table, self.results_path, metadata)
            for p in paths:
                if p != self.results_path:
                    with contextlib.suppress(FileNotFoundError):
                        p.unlink()
        return self.results_path

    # -- reading

    def read_table(self, study_id: str | None = None, *, dedup: bool = True) -> pa.Table:
        """All stored rows as one Arrow table (see :meth:`read`)."""
        for _attempt in range(20):
            try:
                tables = [read_parquet_file(p) for p in self.files()]
                break
            except FileNotFoundError:
                # a collect merged and removed a part after we listed it: list again
                time.sleep(0.05)
        else:  # pragma: no cover
            raise StoreError(f"{self.root}: parts keep vanishing while reading")
        return combine(tables, study_id, dedup=dedup)

    def read(self, study_id: str | None = None, *, dedup: bool = True) -> pd.DataFrame:
        """All rows (of one study) as a DataFrame: ``results.parquet`` and every part,
        union of columns, one row per ``(study_id, sample_index, run_id)`` keeping
        the latest successful attempt (``dedup=False`` keeps every attempt)."""
        return to_frame(self.read_table(study_id, dedup=dedup))

    def completed_run_ids(
        self, study_id: str | None = None, statuses: Iterable[str] = SUCCESS_STATUSES
    ) -> set[str]:
        """Run ids stored with one of ``statuses`` (default ``ok`` and
        ``weak-regime``: the run completed and would give the same row again; pass
        ``("ok",)`` to rerun weak regimes too). For resuming a study."""
        table = self.read_table(study_id, dedup=False)
        mask = pc.is_in(table["status"], pa.array(list(statuses), type=pa.string()))
        return set(table.filter(mask)["run_id"].to_pylist())

    def provenance(self) -> dict[str, str]:
        """Provenance (keys without the ``hammerstudy.`` prefix) of ``results.parquet``,
        else of the newest part; ``{}`` for an empty store."""
        paths = self.files()
        if not paths:
            return {}
        path = self.results_path if self.results_path.is_file() else paths[-1]
        return strip_prefix(read_metadata(path))

