"""Load stored runs into pandas: a study, a sweep, or a single Parquet file.

The rows and columns are those of the run store (:mod:`hammerstudy.study.store`):
``run_id``, ``study_id``, ``sample_index``, ``status``, ``regime``, ``error``,
``error_kind``, ``wall_time_s``, ``finished_at``, ``overrides``, then the group
choices ``group.<group>``, every config value ``cfg.<group>.<key>`` and every metric
under its plain name.

>>> from hammerstudy import results                                   # doctest: +SKIP
>>> df = results.load("outputs/studies/oat")                # a store directory
>>> df = results.load("multirun/2025-01-01/12-00-00/results.parquet")  # one file
>>> ok = df[df.status == "ok"]
>>> ok.groupby("cfg.tool.speed_bpm")["handle_acc_hw_rms_m_s2"].mean()
>>> results.metric_columns(df)[:3]
['p_uc_max_pa', 'p_uc_min_pa', 'blow_frequency_hz']
>>> results.load_provenance("outputs/studies/oat")["git_revision"]

The files are plain Parquet: ``pandas.read_parquet(".../results.parquet")`` and
duckdb (``SELECT "cfg.tool.speed_bpm", handle_acc_hw_rms_m_s2 FROM
'.../results.parquet'``) read them too; :func:`load` adds the not yet collected
parts, deduplicates retried runs and gives stable dtypes.

A report's own tables (a search's Pareto front) are in the store's ``reports/``
folder, not among the rows: :func:`report_tables` lists them, and
``pandas.read_parquet`` reads them.

>>> results.report_tables("outputs/studies/opt-...")             # doctest: +SKIP
{'pareto': PosixPath('outputs/studies/opt-.../reports/pareto.parquet')}
"""

from __future__ import annotations

import os
from pathlib import Path

import pandas as pd

from .study.store import (
    CORE_COLUMNS,
    PARTS_DIR,
    REPORTS_DIR,
    RESULTS_FILE,
    VARIANT_COLUMN,
    RunStore,
    StoreError,
    combine,
    read_metadata,
    read_parquet_file,
    strip_prefix,
    to_frame,
)

__all__ = [
    "load",
    "load_provenance",
    "report_tables",
    "config_columns",
    "metric_columns",
    "group_columns",
    "StoreError",
]


def _is_store_dir(path: Path) -> bool:
    return (path / RESULTS_FILE).is_file() or (path / PARTS_DIR).is_dir()


def load(
    path_or_dir: str | os.PathLike, study_id: str | None = None, *, dedup: bool = True
) -> pd.DataFrame:
    """Stored runs as a DataFrame, one row per run.

    ``path_or_dir`` is a store directory (``results.parquet`` and/or ``parts/``: a
    study's or a sweep's output directory) or a single run-store Parquet file.
    ``study_id`` keeps one study's rows. With ``dedup`` (default) a run tried more
    than once (same study, sample index and run id) is its latest successful try.

    A file that is not Parquet, or Parquet not written by the run store, raises
    :class:`StoreError` naming the file.

    >>> df = load("outputs/studies/oat", study_id="oat")           # doctest: +SKIP
    >>> df[["sample_index", "status", "cfg.tool.speed_bpm", "handle_acc_hw_rms_m_s2"]]
    """
    path = Path(path_or_dir)
    if path.is_dir():
        if not _is_store_dir(path):
            raise StoreError(f"{path}: no run store here; expected {RESULTS_FILE} or "
                             f"{PARTS_DIR}/*.parquet")
        return RunStore(path).read(study_id, dedup=dedup)
    if not path.exists():
        raise StoreError(f"{path}: no such file or directory; expected a run-store "
                         "directory or Parquet file")
    if path.parent.name == REPORTS_DIR and _is_store_dir(path.parent.parent):
        raise StoreError(f"{path}: a report's table of the store {path.parent.parent}, not "
                         "its run rows; read it with pandas.read_parquet, or load the rows "
                         f"with results.load({str(path.parent.parent)!r})")
    return to_frame(combine([read_parquet_file(path)], study_id, dedup=dedup))


def report_tables(store_dir: str | os.PathLike) -> dict[str, Path]:
    """The tables a report wrote beside a store's rows, ``{name: path}`` (``pareto``:
    ``reports/pareto.parquet`` of a search), sorted by name; ``{}`` when there are
    none. They are not rows: read them with ``pandas.read_parquet``."""
    folder = Path(store_dir) / REPORTS_DIR
    if not folder.is_dir():
        return {}
    return {p.stem: p for p in sorted(folder.iterdir())
            if p.suffix == ".parquet" and not p.name.startswith(".") and p.is_file()}


def load_provenance(path: str | os.PathLike) -> dict[str, str]:
    """Provenance of a store file, or of a store directory's ``results.parquet``
    (else its newest part), keys without the ``hammerstudy.`` prefix: ``version``,
    ``git_revision``, ``git_dirty``, ``python``, ``lib.numpy`` ..., ``created_at``,
    ``config_yaml`` (when recorded), ``provenance_history`` (collected files: JSON
    list of the distinct provenances merged).

    >>> prov = load_provenance("outputs/studies/oat")             # doctest: +SKIP
    >>> prov["version"], prov["git_revision"], prov["lib.numpy"]
    """
    path = Path(path)
    if path.is_dir():
        if not _is_store_dir(path):
            raise StoreError(f"{path}: no run store here; expected {RESULTS_FILE} or "
                             f"{PARTS_DIR}/*.parquet")
        return RunStore(path).provenance()
    if not path.exists():
        raise StoreError(f"{path}: no such file; expected a run-store Parquet file")
    return strip_prefix(read_metadata(path))


def group_columns(df: pd.DataFrame) -> list[str]:
    """The group-choice columns (``group.hav`` ...)."""
    return [c for c in df.columns if c.startswith("group.")]


def config_columns(df: pd.DataFrame, group: str | None = None) -> list[str]:
    """The config columns (``cfg.tool.speed_bpm`` ...), of one group when given."""
    prefix = "cfg." if group is None else f"cfg.{group}."
    return [c for c in df.columns if c.startswith(prefix)]


def metric_columns(df: pd.DataFrame) -> list[str]:
    """The metric columns: every column that is not a core, group, config, ``stat.``
    or ``info.`` column, nor a comparison study's variant name."""
    return [c for c in df.columns
            if c not in CORE_COLUMNS and c != VARIANT_COLUMN and "." not in c and "[" not in c]
