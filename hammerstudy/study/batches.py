"""A batch of design rows on a worker: what every executor of
:func:`~hammerstudy.study.runner.run_design` shares (loky, threads and in-process in
:mod:`hammerstudy.study.runner`; dask and submitit in
:mod:`hammerstudy.study.cluster_executors`).

Every executor runs the same worker function, :func:`evaluate_batch`, with the same
thread limits (:data:`THREAD_VARS`), and turns what went wrong into the same records
(:func:`failure_record`) or errors (:class:`WorkerMismatch`, :class:`ExecutorLost`).
"""

from __future__ import annotations

import traceback
from collections.abc import Callable, Mapping, Sequence
from typing import Any

__all__ = ["Evaluate", "evaluate_batch", "failure_record", "WorkerMismatch", "ExecutorLost",
           "THREAD_VARS", "STATUS_OK", "STATUS_FAILED"]

STATUS_OK = "ok"
STATUS_FAILED = "failed"

Evaluate = Callable[[int, dict[str, Any]], Mapping[str, Any]]


def failure_record(sample_index: int, exc: BaseException | str, kind: str | None = None) -> dict:
    """The record of a row whose evaluation failed."""
    if isinstance(exc, BaseException):
        message = str(exc) or repr(exc)
        tb = traceback.extract_tb(exc.__traceback__)
        if tb:
            last = tb[-1]
            message = f"{message} (at {last.filename.rsplit('/', 1)[-1]}:{last.lineno})"
        kind = kind or type(exc).__name__
    else:
        message = str(exc)
    return {
        "sample_index": int(sample_index),
        "status": STATUS_FAILED,
        "error": message,
        "kind": kind or "Error",
    }


def _evaluate_one(evaluate: Evaluate, index: int, row: dict[str, Any]) -> dict[str, Any]:
    try:
        out = evaluate(index, dict(row))
        if not isinstance(out, Mapping):
            raise TypeError(f"evaluate returned {type(out).__name__}, expected a dict")
    except Exception as exc:  # noqa: BLE001 - every failure becomes a record
        return failure_record(index, exc)
    record: dict[str, Any] = {
        "sample_index": int(index),
        "status": STATUS_OK,
        "error": None,
        "kind": None,
    }
    record.update(out)  # evaluate may report its own status/error/kind
    record["sample_index"] = int(index)
    return record


def evaluate_batch(
    evaluate: Evaluate, batch: Sequence[tuple[int, dict[str, Any]]]
) -> list[dict[str, Any]]:
    """Worker task: evaluate a batch of ``(sample_index, row)`` pairs."""
    return [_evaluate_one(evaluate, i, row) for i, row in batch]


class WorkerMismatch(ValueError):
    """A worker (dask) or job (submitit) that runs another hammerstudy than this process,
    or none: one line naming it and what differs, raised before any of its rows is
    stored."""


class ExecutorLost(RuntimeError):
    """The cluster the rows ran on is gone (the dask scheduler stopped answering).
    ``what`` says what happened, ``resume`` how to go on; rows stored before it stay."""

    def __init__(self, what: str, resume: str) -> None:
        super().__init__(f"{what}; {resume}")
        self.what, self.resume = what, resume


#: Thread-pool variables pinned to 1 in workers (the list joblib's loky backend uses).
THREAD_VARS = (
    "OMP_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "MKL_NUM_THREADS",
    "BLIS_NUM_THREADS",
    "VECLIB_MAXIMUM_THREADS",
    "NUMBA_NUM_THREADS",
    "NUMEXPR_NUM_THREADS",
)
