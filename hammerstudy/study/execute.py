"""Run a design study: sample its rows, run them on the workers, stream them to the store.

A design row is not a configuration composition: each worker receives the composed
base :class:`~hammerstudy.sim.case.Case` once per batch and applies its rows with
:meth:`Case.with_values`. Every finished batch goes into the run store
(``<store_dir>/<study id>/parts``) as it arrives, so a killed study is resumed by
running it again: the rows stored with status ok or weak-regime are skipped.
"""

from __future__ import annotations

import functools
import hashlib
import json
import logging
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from .._version import __version__
from ..sim.case import Case
from ..sim.run import simulate_case
from .design import (
    Factor,
    check_design_size,
    grid_design,
    morris_design,
    row_overrides,
    sobol_block_size,
    sobol_design,
)
from .runner import run_design
from .settings import StudySettings
from .store import SUCCESS_STATUSES, RunStore, record_failure, record_from_result
from .study_file import StudyFile, typed_row

__all__ = [
    "DesignRun",
    "sample_design",
    "check_size",
    "study_id_of",
    "run_design_study",
    "evaluate_row",
    "failure_summary",
    "one_per_sample",
    "FAULTS_ENV",
    "StudyInterrupted",
]

log = logging.getLogger("hammerstudy")

#: Fault injection for testing failure isolation: ``HAMMERSTUDY_FAULTS="raise@2,
#: diverge@7,crash@11"`` makes those sample indices raise, diverge (a crank radius
#: that drives the piston into the striker) or kill their worker process;
#: ``slow@*`` makes every row take 0.1 s longer (to interrupt a study mid-way).
FAULTS_ENV = "HAMMERSTUDY_FAULTS"

#: Study settings that decide which runs a design holds; the others (workers, executor,
#: progress, store, bootstrap) say how it is run or analysed and leave its id alone.
DESIGN_FIELDS = ("kind", "design", "n", "second_order", "levels", "trajectories", "seed")


class StudyInterrupted(KeyboardInterrupt):
    """A design study stopped by Ctrl-C or SIGTERM after its workers were stopped and
    the finished rows stored: ``stored`` of ``total`` runs are in ``root``."""

    def __init__(self, stored: int, total: int, root: Path, signal_name: str,
                 unit: str = "runs") -> None:
        super().__init__(f"{signal_name}: {stored} of {total} {unit} stored in {root}")
        self.stored, self.total, self.root, self.signal_name = stored, total, root, \
            signal_name
        self.unit = unit

    def line(self) -> str:
        return (f"interrupted ({self.signal_name}): {self.stored} of {self.total} "
                f"{self.unit} stored in {self.root}; run the same command to resume")


@dataclass
class DesignRun:
    """A design study that has run: where its rows are, and what the analysis needs."""

    study_id: str
    root: Path
    store: RunStore
    settings: StudySettings
    study_file: StudyFile
    factors: list[Factor]
    rows: list[dict[str, float]]
    problem: dict | None
    samples: np.ndarray | None
    frame: pd.DataFrame = field(default_factory=pd.DataFrame)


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
    """Run one design row in a worker and return its store record (failures included)."""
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


def _normalise(records: list[dict], study_id: str, group_choices: dict, overrides_of) -> list[dict]:
    """Runner failure records (a crashed worker) become store rows too."""
    out = []
    for rec in records:
        if "run_id" in rec:
            out.append({k: v for k, v in rec.items() if k != "kind"})
            continue
        index = int(rec["sample_index"])
        out.append(record_failure(None, study_id=study_id, sample_index=index,
                                  error=rec.get("error") or "worker failed",
                                  kind=rec.get("kind") or "crash",
                                  group_choices=group_choices, overrides=overrides_of(index)))
    return out


def check_size(settings: StudySettings, n_factors: int) -> int:
    """The number of runs the design of ``settings`` will have over ``n_factors``
    factors; a one-line ValueError naming the setting when it is too many."""
    if settings.kind == "grid":
        rows = settings.levels**n_factors
        what = (f"study.levels = {settings.levels} with {n_factors} factors "
                f"({settings.levels}^{n_factors})")
    elif settings.kind == "sobol":
        rows = settings.n * sobol_block_size(n_factors, settings.second_order)
        what = f"study.n = {settings.n} with {n_factors} factors"
    else:
        rows = settings.trajectories * (n_factors + 1)
        what = f"study.trajectories = {settings.trajectories} with {n_factors} factors"
    check_design_size(rows, what)
    return rows


def sample_design(settings: StudySettings, factors: Sequence[Factor]):
    """``(problem, samples, rows)`` of the design ``settings.kind`` (``problem`` and
    ``samples`` are None for a grid)."""
    if settings.kind == "grid":
        return None, None, grid_design(factors, settings.levels)
    if settings.kind == "sobol":
        return sobol_design(factors, settings.n, settings.seed,
                            calc_second_order=settings.second_order)
    if settings.kind == "morris":
        return morris_design(factors, settings.trajectories, settings.levels,
                             seed=settings.seed)
    raise ValueError(f"study.kind = {settings.kind!r} is not a design study")


def study_id_of(settings: StudySettings, study_file: StudyFile, case: Case,
                base_overrides: Sequence[str], extra: str = "") -> str:
    """``<kind>-<design>-<hash>``: the hash of the design settings, the study file (and
    ``extra``, e.g. a calibration's targets), the model configuration every row starts
    from and the package version, so that a changed value in the configuration or a new
    version starts a new study."""
    if settings.name:
        return settings.name
    text = json.dumps(
        {
            "design": {f: getattr(settings, f) for f in DESIGN_FIELDS},
            "config": case.model_config(),
            "base": list(base_overrides),
            "file": study_file.text,
            **({"extra": extra} if extra else {}),
            "version": __version__,
        },
        sort_keys=True,
        default=str,
    )
    digest = hashlib.sha256(text.encode()).hexdigest()[:8]
    return f"{settings.kind}-{study_file.name}-{digest}"


def one_per_sample(frame: pd.DataFrame) -> pd.DataFrame:
    """The row of each sample index the analysis uses: a successful one if any (a retry
    after a failure), else the latest."""
    if frame.empty:
        return frame
    order = frame.assign(_failed=frame["status"] == "failed").sort_values(
        ["sample_index", "_failed", "finished_at"], ascending=[True, True, False]
    )
    return order.drop_duplicates("sample_index").drop(columns="_failed")


def _stored_indices(store: RunStore, study_id: str) -> set[int]:
    """Sample indices already stored with status ok or weak-regime (what resume skips)."""
    if not store.files():
        return set()
    frame = store.read(study_id)
    if frame.empty:
        return set()
    ok = frame["status"].isin(SUCCESS_STATUSES)
    return {int(i) for i in frame.loc[ok, "sample_index"]}


def failure_summary(frame: pd.DataFrame) -> str:
    """``"3 failed: diverged 2, timeout 1"``, or ``""`` when no row failed."""
    if frame.empty or "status" not in frame:
        return ""
    failed = frame[frame["status"] == "failed"]
    if failed.empty:
        return ""
    kinds = failed["error_kind"].fillna("unknown").value_counts()
    return f"{len(failed)} failed: " + ", ".join(f"{k} {v}" for k, v in kinds.items())


def run_design_study(
    case: Case,
    settings: StudySettings,
    study_file: StudyFile,
    factors: list[Factor],
    *,
    base_overrides: Sequence[str],
    group_choices: dict[str, str],
    resume: bool,
    force: bool,
    config_yaml: str | None = None,
) -> DesignRun:
    """Sample the design, run the rows not stored yet and collect the store."""
    problem, samples, rows = sample_design(settings, factors)
    study_id = study_id_of(settings, study_file, case, base_overrides)
    root = Path(settings.store_dir) / study_id
    store = RunStore(root, config_yaml=config_yaml)
    stale = store.remove_stale_temporaries()
    if stale:
        log.info("study %s: removed %d temporary file(s) a killed run left", study_id,
                 len(stale))
    todo = list(range(len(rows)))
    if resume and not force:
        done = _stored_indices(store, study_id)
        todo = [i for i in todo if i not in done]
        if done:
            log.info("study %s: resuming, %d of %d runs already stored", study_id,
                     len(rows) - len(todo), len(rows))
    log.info("study %s: %d runs of %s on %d workers (%s) -> %s", study_id, len(todo),
             study_file.name, settings.n_jobs, settings.executor, root)
    base = tuple(base_overrides)
    evaluate = functools.partial(evaluate_row, base_case=case, base_overrides=base,
                                 study_id=study_id, group_choices=group_choices)

    def overrides_of(index: int) -> list[str]:
        return [*base, *row_overrides(typed_row(case, rows[index]))]

    if todo:
        try:
            run_design(
                [rows[i] for i in todo],
                evaluate,
                sample_indices=todo,
                n_jobs=settings.n_jobs,
                progress=settings.progress,
                desc=study_id,
                backend=settings.executor,
                dask_address=settings.dask_address or None,
                on_result=lambda batch: store.write_part(
                    _normalise(batch, study_id, group_choices, overrides_of)),
            )
        except KeyboardInterrupt as interrupt:
            stored = len(_stored_indices(store, study_id))
            name = getattr(interrupt, "signal_name", "Ctrl-C")
            raise StudyInterrupted(stored, len(rows), root, name) from None
    store.collect()
    frame = one_per_sample(store.read(study_id))
    summary = failure_summary(frame)
    log.info("study %s: %d rows stored; %s", study_id, len(rows), summary or "no failures")
    return DesignRun(study_id, root, store, settings, study_file, factors, rows, problem,
                     samples, frame)
