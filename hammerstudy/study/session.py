"""One way to run a study's rows and store them, for every kind of study.

Design studies (:mod:`.execute`), searches (:mod:`.search`) and calibrations
(:mod:`.calibrate`) differ in which rows they ask for, not in how a row is run and kept.
A :class:`StudySession` does that part for all of them:

* it opens the study's store (``<study.store_dir>/<study id>``) after checking that the
  directory, its ``parts/`` and ``results.parquet`` are what they should be and that it
  can write there, and removes the temporary files a killed writer left;
* :meth:`StudySession.run` runs rows on the workers
  (:func:`~hammerstudy.study.runner.run_design`) and writes every finished batch as one
  part, a crashed worker's rows as failure rows with their reason;
* :meth:`StudySession.guard` turns Ctrl-C or SIGTERM into :class:`StudyInterrupted`,
  a failed store write (a full disk, a file-size limit, a directory made read-only
  mid-study) into :class:`StoreWriteFailed`, and a lost cluster (a dask scheduler gone)
  into :class:`ClusterLost`. Each says what is stored and how to resume;
  what is stored stays valid, because a part is written atomically or not at all;
* :meth:`StudySession.collect` merges the parts into ``results.parquet`` and returns
  one row per sample.

So a fix to resume, interrupts or store errors lands once.
"""

from __future__ import annotations

import contextlib
import logging
import os
import tempfile
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from ..sim.case import Case
from ..sim.run import simulate_case
from .cluster_executors import SubmititOptions
from .design import row_overrides
from .runner import ExecutorLost, run_design
from .settings import StudySettings
from .store import (
    PARTS_DIR,
    RESULTS_FILE,
    SUCCESS_STATUSES,
    VARIANT_COLUMN,
    RunStore,
    record_failure,
    record_from_result,
)
from .study_file import typed_row

__all__ = [
    "StudySession",
    "cannot_write",
    "check_writable",
    "StudyInterrupted",
    "StoreWriteFailed",
    "ClusterLost",
    "evaluate_row",
    "one_per_sample",
    "failure_summary",
    "FAULTS_ENV",
]

log = logging.getLogger("hammerstudy")

#: Fault injection for testing failure isolation: ``HAMMERSTUDY_FAULTS="raise@2,
#: diverge@7,crash@11"`` makes those sample indices raise, diverge (a crank radius
#: that drives the piston into the striker) or kill their worker process;
#: ``slow@*`` makes every row take 0.1 s longer (to interrupt a study mid-way).
FAULTS_ENV = "HAMMERSTUDY_FAULTS"


class StudyInterrupted(KeyboardInterrupt):
    """A study stopped by Ctrl-C or SIGTERM after its workers were stopped and the
    finished rows stored: ``stored`` of ``total`` ``unit`` are in ``root``."""

    def __init__(self, stored: int, total: int, root: Path, signal_name: str,
                 unit: str = "runs") -> None:
        super().__init__(f"{signal_name}: {stored} of {total} {unit} stored in {root}")
        self.stored, self.total, self.root = stored, total, root
        self.signal_name, self.unit = signal_name, unit

    def line(self) -> str:
        return (f"interrupted ({self.signal_name}): {self.stored} of {self.total} "
                f"{self.unit} stored in {self.root}; run the same command to resume")


class StoreWriteFailed(ValueError):
    """The study's store could not be written mid-study (``OSError`` from the file
    system). The rows stored before stay valid; the message says how to resume."""

    def __init__(self, error: OSError, stored: int, total: int, root: Path,
                 unit: str = "runs") -> None:
        reason = error.strerror or str(error) or type(error).__name__
        where = error.filename or root
        super().__init__(
            f"cannot write the study store {where} ({reason}): {stored} of {total} "
            f"{unit} stored in {root} are kept; make room or fix the permissions, "
            "then run the same command to resume")
        self.stored, self.total, self.root = stored, total, root


class ClusterLost(ValueError):
    """The cluster the rows ran on went away mid-study (a dask scheduler killed, its
    node lost): one line with what happened, what is stored and how to resume. Ends the
    command like a failed store write (exit code 2); the stored rows stay valid."""

    def __init__(self, lost: ExecutorLost, stored: int | str, total: int, root: Path,
                 unit: str = "runs") -> None:
        super().__init__(f"{lost.what}: {stored} of {total} {unit} stored in {root} are "
                         f"kept; {lost.resume}")
        self.stored, self.total, self.root = stored, total, root


class _StoreOSError(Exception):
    """A store write's OSError on its way out of the runner to :meth:`StudySession.guard`
    (kept apart from an OSError of the runner itself, which is not a store failure)."""

    def __init__(self, error: OSError) -> None:
        super().__init__(str(error))
        self.error = error


# ------------------------------------------------------------------ the worker side


def _injected_fault(index: int) -> str | None:
    for item in os.environ.get(FAULTS_ENV, "").split(","):
        kind, _, at = item.partition("@")
        if at.strip() == "*" or (at.strip().isdigit() and int(at) == index):
            return kind.strip()
    return None


def evaluate_row(
    index: int,
    row: dict,
    *,
    base_case: Case,
    base_overrides: tuple[str, ...],
    study_id: str,
    group_choices: dict,
) -> dict:
    """Run one row (``{dotted key: value}`` applied to ``base_case``) in a worker and
    return its store record; a failure is a record with its reason, not an exception."""
    values = typed_row(base_case, row)
    overrides = [*base_overrides, *row_overrides(values)]
    fault = _injected_fault(index)
    if fault == "crash":
        os._exit(13)
    if fault == "slow":
        time.sleep(0.1)
    if fault == "diverge":
        values = {**values, "tool.crank_radius_m": 0.04}
    case = None
    try:
        if fault == "raise":
            raise RuntimeError(f"fault injected at sample {index} ({FAULTS_ENV})")
        case = base_case.with_values(values)
        result = simulate_case(case)
    except Exception as error:  # noqa: BLE001 - every failure becomes a row
        return record_failure(
            None if case is None else case.model_config(),
            study_id=study_id,
            sample_index=index,
            error=error,
            kind=getattr(error, "kind", "exception"),
            run_id_=None if case is None else case.config_hash,
            group_choices=group_choices,
            overrides=overrides,
        )
    record = record_from_result(result, study_id=study_id, sample_index=index,
                                group_choices=group_choices, overrides=overrides)
    record.pop("kind", None)
    return record


# ------------------------------------------------------------------ the parent side


def one_per_sample(frame: pd.DataFrame) -> pd.DataFrame:
    """The row of each sample index (of each variant and sample index, for a
    comparison's rows) the analysis uses: a successful one if any (a retry after a
    failure), else the latest."""
    if frame.empty:
        return frame
    key = [VARIANT_COLUMN, "sample_index"] if VARIANT_COLUMN in frame.columns \
        else ["sample_index"]
    order = frame.assign(_failed=frame["status"] == "failed").sort_values(
        [*key, "_failed", "finished_at"], ascending=[True] * len(key) + [True, False]
    )
    return order.drop_duplicates(key).drop(columns="_failed")


def failure_summary(frame: pd.DataFrame) -> str:
    """``"3 failed: diverged 2, timeout 1"``, or ``""`` when no row failed."""
    if frame.empty or "status" not in frame:
        return ""
    failed = frame[frame["status"] == "failed"]
    if failed.empty:
        return ""
    kinds = failed["error_kind"].fillna("unknown").value_counts()
    return f"{len(failed)} failed: " + ", ".join(f"{k} {v}" for k, v in kinds.items())


def cannot_write(directory: Path) -> str | None:
    """Why ``directory`` cannot be created or written to (the OS's reason), or None
    when it can (it is created if missing)."""
    try:
        directory.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=directory):
            pass
    except OSError as error:
        return error.strerror or str(error)
    return None


def check_writable(directory: str | Path, key: str) -> None:
    """One line naming ``key`` (``study.store_dir``) when ``directory`` cannot be
    created or written."""
    reason = cannot_write(Path(directory))
    if reason:
        raise ValueError(f"{key} = {str(directory)!r}: cannot write there ({reason})")


def check_store_directory(root: Path) -> None:
    """One line (a ValueError) when the study's store ``root`` cannot hold a study: a
    file where the directory, ``parts/`` or ``results.parquet`` should be, or a
    directory it cannot write to. Checked before any row runs."""
    what = {root: "a directory", root / PARTS_DIR: "a directory",
            root / RESULTS_FILE: "a Parquet file"}
    for path, kind in what.items():
        wrong = path.exists() and (path.is_dir() if kind == "a Parquet file"
                                   else not path.is_dir())
        if wrong:
            raise ValueError(f"study store {path} is not {kind}: move it away, or choose "
                             "another study.store_dir")
    for directory in (root, root / PARTS_DIR):
        reason = cannot_write(directory)
        if reason:
            raise ValueError(f"study store {directory}: cannot write there ({reason}); fix "
                             "its permissions, or choose another study.store_dir")


@dataclass
class StudySession:
    """The store of one study and the way its rows are run into it (module docstring).

    Made by :meth:`open`; ``group_choices`` and ``config_yaml`` go into every row and
    file it writes."""

    study_id: str
    root: Path
    settings: StudySettings
    group_choices: dict[str, str]
    config_yaml: str | None = None
    store: RunStore = field(init=False)

    def __post_init__(self) -> None:
        self.store = RunStore(self.root, config_yaml=self.config_yaml)

    @classmethod
    def open(cls, settings: StudySettings, study_id: str, *,
             group_choices: Mapping[str, str], config_yaml: str | None = None
             ) -> StudySession:
        """The session of ``study_id`` in ``settings.store_dir``, its directory checked
        (:func:`check_store_directory`) and the temporaries of dead writers removed."""
        root = Path(settings.store_dir) / study_id
        check_store_directory(root)
        session = cls(study_id, root, settings, dict(group_choices), config_yaml)
        stale = session.store.remove_stale_temporaries()
        if stale:
            log.info("study %s: removed %d temporary file(s) a killed run left", study_id,
                     len(stale))
        return session

    # -- reading

    def frame(self) -> pd.DataFrame:
        """The stored rows, one per sample index (:func:`one_per_sample`)."""
        if not self.store.files():
            return pd.DataFrame()
        return one_per_sample(self.store.read(self.study_id))

    def stored_indices(self) -> set[int]:
        """Sample indices stored with status ok or weak-regime (what resume skips)."""
        frame = self.frame()
        if frame.empty:
            return set()
        ok = frame["status"].isin(SUCCESS_STATUSES)
        return {int(i) for i in frame.loc[ok, "sample_index"]}

    # -- running

    def run(
        self,
        rows: Sequence[Mapping[str, object]],
        evaluate: Callable[[int, dict], dict],
        *,
        sample_indices: Sequence[int],
        overrides_of: Callable[[int], list[str]],
        desc: str = "",
        progress: bool | None = None,
    ) -> list[dict]:
        """Run ``rows`` (``evaluate(sample_index, row)`` on the workers of
        ``settings``), write each finished batch as one part, and return their store
        records in sample order; a crashed worker's rows are failure rows with the
        overrides ``overrides_of(index)`` that reproduce them."""
        settings = self.settings
        return run_design(
            rows, evaluate, sample_indices=sample_indices, n_jobs=settings.n_jobs,
            progress=settings.progress if progress is None else progress,
            desc=desc or self.study_id, backend=settings.executor,
            dask_address=settings.dask_address or None,
            submitit=self.submitit_options(),
            on_result=lambda batch: self.write(self.records(batch, overrides_of)),
        )

    def run_design_rows(
        self,
        rows: Sequence[Mapping[str, object]],
        evaluate: Callable[[int, dict], dict],
        *,
        overrides_of: Callable[[int], list[str]],
        resume: bool,
        force: bool,
        name: str,
    ) -> pd.DataFrame:
        """Run the rows of a fixed design (``rows[i]`` is sample ``i``) that are not
        stored yet — every row with ``force`` or without ``resume`` — within
        :meth:`guard`, and :meth:`collect`: the stored rows in sample order. ``name``
        (the study file's) is for the log."""
        todo = list(range(len(rows)))
        if resume and not force:
            done = self.stored_indices()
            todo = [i for i in todo if i not in done]
            if done:
                log.info("study %s: resuming, %d of %d runs already stored", self.study_id,
                         len(rows) - len(todo), len(rows))
        log.info("study %s: %d runs of %s on %d workers (%s) -> %s", self.study_id,
                 len(todo), name, self.settings.n_jobs, self.settings.executor, self.root)
        with self.guard(total=len(rows), stored=lambda: len(self.stored_indices())):
            if todo:
                self.run([rows[i] for i in todo], evaluate, sample_indices=todo,
                         overrides_of=overrides_of)
            frame = self.collect()
        log.info("study %s: %d rows stored; %s", self.study_id, len(rows),
                 failure_summary(frame) or "no failures")
        return frame.sort_values("sample_index").reset_index(drop=True) \
            if not frame.empty else frame

    def submitit_options(self) -> SubmititOptions | None:
        """The job array of ``study.executor=submitit`` (None for another executor): its
        folder ``<study.submitit_folder>/<study id>``, checked to be writable and apart
        from the store (jobs write their results there; only this process writes the
        store)."""
        settings = self.settings
        if getattr(settings, "executor", None) != "submitit":
            return None
        folder = Path(settings.submitit_folder).absolute() / self.study_id
        if folder.resolve().is_relative_to(self.root.resolve()):
            raise ValueError(f"study.submitit_folder = {settings.submitit_folder!r} is inside "
                             f"the study store {self.root}: jobs never write the store; "
                             "choose a folder outside study.store_dir")
        reason = cannot_write(folder)
        if reason:
            raise ValueError(f"study.submitit_folder = {settings.submitit_folder!r}: cannot "
                             f"write there ({reason})")
        return SubmititOptions(str(folder), settings.submitit_cluster,
                               settings.slurm_partition, settings.timeout_min,
                               settings.rows_per_job)

    def records(self, batch: Sequence[Mapping], overrides_of: Callable[[int], list[str]]
                ) -> list[dict]:
        """Store records of a runner batch: a crashed worker's records (no run id)
        become failure rows."""
        out = []
        for rec in batch:
            if "run_id" in rec:
                out.append({k: v for k, v in rec.items() if k != "kind"})
                continue
            index = int(rec["sample_index"])
            out.append(record_failure(None, study_id=self.study_id, sample_index=index,
                                      error=rec.get("error") or "worker failed",
                                      kind=rec.get("kind") or "crash",
                                      group_choices=self.group_choices,
                                      overrides=overrides_of(index)))
        return out

    def write(self, records: Sequence[Mapping]) -> None:
        """Store ``records`` as one part (atomically: all of them, or none); a file
        system error is raised as :class:`_StoreOSError` for :meth:`guard`."""
        try:
            self.store.write_part(records)
        except OSError as error:
            raise _StoreOSError(error) from error

    @contextlib.contextmanager
    def guard(self, *, total: int, stored: Callable[[], int], unit: str = "runs"
              ) -> Iterator[None]:
        """Within it, Ctrl-C/SIGTERM become :class:`StudyInterrupted` and a failed store
        write :class:`StoreWriteFailed`, each with ``stored()`` of ``total`` ``unit``."""
        try:
            yield
        except StudyInterrupted:
            raise
        except KeyboardInterrupt as interrupt:
            name = getattr(interrupt, "signal_name", "Ctrl-C")
            raise StudyInterrupted(self._count(stored), total, self.root, name,
                                   unit) from None
        except _StoreOSError as error:
            raise StoreWriteFailed(error.error, self._count(stored), total, self.root,
                                   unit) from None
        except ExecutorLost as lost:
            raise ClusterLost(lost, self._count(stored), total, self.root, unit) from None

    @staticmethod
    def _count(stored: Callable[[], int]) -> int | str:
        try:
            return stored()
        except (OSError, ValueError):  # the store itself is what failed
            return "?"

    def collect(self) -> pd.DataFrame:
        """Merge the parts into ``results.parquet``; the rows, one per sample index."""
        try:
            self.store.collect()
        except OSError as error:
            raise StoreWriteFailed(error, len(self.stored_indices()), len(self.frame()),
                                   self.root) from None
        return self.frame()
