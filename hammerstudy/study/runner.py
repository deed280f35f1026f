"""Run the rows of a design in parallel, streaming results as they finish.

:func:`run_design` maps a plain, picklable ``evaluate(sample_index, row) -> dict``
over the rows with joblib's loky worker processes (default, local cores), a
``dask.distributed`` cluster (``backend="dask"``: a scheduler address, or a loopback
``LocalCluster``; needs the ``dask`` extra), threads, or in-process. It knows nothing
about Hydra or the model: the caller passes a module-level function (or a
``functools.partial`` of one) that builds and runs one case from a row.

Guarantees
----------
* **Failure isolation** — an exception inside ``evaluate`` is caught in the worker
  and returned as a failure record (``status="failed"``, ``error``, ``kind``); the
  design carries on. A worker process that dies (segfault, OOM) fails the rows it
  still owed with ``kind="WorkerCrash"`` instead of losing the finished ones.
* **Streaming** — rows are evaluated in small batches; ``on_result`` receives each
  finished batch (a list of records) in the parent as soon as it is back, so a store
  can append it and an interrupted design keeps its finished rows.
* **Determinism** — records are returned sorted by ``sample_index`` and contain only
  what ``evaluate`` returned (no timings), and every row runs in a worker process with
  single-threaded BLAS (``n_jobs=1`` included), so the same rows give bit-identical
  records whatever ``n_jobs``, batch size or completion order. (Multi-threaded
  OpenBLAS in the parent changes the last bits of the model's RMS metrics, which is
  why ``n_jobs=1`` is not run in-process; ``backend="sequential"`` does that, for
  debugging.)
* **One compile per worker** — loky workers persist for the whole design (and are
  reused by later designs), so numba compiles, or loads its cache, once per worker.
* **No oversubscription** — workers run with BLAS/OpenMP/numba thread pools limited
  to one thread: ``OMP_NUM_THREADS``, ``OPENBLAS_NUM_THREADS``, ``MKL_NUM_THREADS``,
  ... are set in the workers' environment (joblib's reusable loky executor started
  with that ``env``) before they import numpy. The dask ``LocalCluster``'s nannies spawn
  their workers with the same environment; workers of a remote scheduler must be
  started with it (``dask worker`` sets ``OMP_NUM_THREADS``, ``MKL_NUM_THREADS`` and
  ``OPENBLAS_NUM_THREADS`` to 1 by default).
* **Same results on every executor** — loky, dask and submitit run the same batches
  through the same worker function with the same thread limits, so their records are
  identical.
* **Only this process writes** — on every executor a batch's records come back to the
  process that called :func:`run_design` (``on_result``); a worker or a job is never
  told where the store is. Workers of a remote dask scheduler and submitit jobs may run
  another installation of the package: before a row runs, every worker's
  :func:`package_identity` (version, git revision, digest of the package's source) is
  compared with this process's, and a batch run by a worker that differs (one that
  joined later) is refused, not stored (:class:`WorkerMismatch`).
* **Lost workers, lost scheduler** — a batch whose dask worker or submitit job died is
  run again (at most :data:`ALLOWED_FAILURES` times, then its rows are ``WorkerCrash``
  failures); a submitit job pre-empted or timed out is requeued by submitit itself
  (the batch is :class:`SubmititBatch`, a ``Checkpointable``). A lost dask scheduler
  ends the design with :class:`ExecutorLost` (what is stored stays stored).
* **No process outlives its study** — a loky worker watches the process that started
  it (:func:`_guard_worker`, the executor's initializer): on Linux the kernel kills it
  when that process dies (``prctl(PR_SET_PDEATHSIG, SIGKILL)``, set when the pool is
  started from the main thread, as the signal follows the spawning *thread*), and on
  every platform a daemon thread polls ``os.getppid()`` every :data:`WATCH_S` s and
  exits when the parent has changed. So a ``kill -9`` of the study (an OOM kill, a
  lost node) takes the workers with it, and with them loky's and multiprocessing's
  resource trackers, which end when the last holder of their pipe (parent and
  workers) is gone. The dask ``LocalCluster``'s worker processes watch their nanny
  (in this process) through a pipe of their own (``distributed``'s
  ``AsyncProcess``).

A progress bar with rate and ETA goes to stderr: tqdm when it is importable (it is not
a dependency), otherwise a small throttled status line.
"""

from __future__ import annotations

import contextlib
import math
import os
import signal
import sys
import threading
import time
import traceback
import warnings
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, TextIO

__all__ = ["run_design", "failure_record", "package_identity", "WorkerMismatch",
           "ExecutorLost", "SubmititOptions", "BACKENDS", "STATUS_OK", "STATUS_FAILED"]

BACKENDS = ("loky", "dask", "submitit", "threading", "sequential")
STATUS_OK = "ok"
STATUS_FAILED = "failed"

Evaluate = Callable[[int, dict[str, Any]], Mapping[str, Any]]


# --------------------------------------------------------------------------------------
# worker side
# --------------------------------------------------------------------------------------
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


def _evaluate_batch(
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


_IDENTITY: dict[str, str] | None = None
#: The files of the package that make its behaviour (pyproject's package-data and code).
_SHIPPED = (".py", ".yaml", ".csv")


def package_identity() -> dict[str, str]:
    """What this process runs: ``version`` (``hammerstudy._version.__version__``, read
    now), ``git_revision`` (``"unknown"`` outside a checkout), ``source`` (a digest of
    the package's code and data files) and ``where`` (host:pid).

    Computed once per process. Two processes run the same model when their versions
    agree and, both in a git checkout, their commits, or else (an installed copy, which
    has no git revision) their source digests (:func:`_identity_problem`).
    """
    global _IDENTITY
    if _IDENTITY is None:
        import hashlib
        import socket
        from pathlib import Path

        from .. import _version
        from . import store

        package = Path(__file__).resolve().parents[1]
        digest = hashlib.sha256()
        for path in sorted(package.rglob("*")):
            if "__pycache__" in path.parts or path.suffix not in _SHIPPED or not path.is_file():
                continue  # caches, an editor's temporary files
            digest.update(str(path.relative_to(package)).encode() + b"\0")
            digest.update(path.read_bytes())
        _IDENTITY = {"version": str(_version.__version__),
                     "git_revision": store._git_state()[0],
                     "source": digest.hexdigest()[:16],
                     "where": f"{socket.gethostname()}:{os.getpid()}"}
    return _IDENTITY


def _identity_problem(theirs: Mapping[str, str], ours: Mapping[str, str]) -> str | None:
    """What differs between a worker's :func:`package_identity` and ours (None: same)."""
    def named(identity: Mapping[str, str]) -> str:
        return f"hammerstudy {identity.get('version')} (git {identity.get('git_revision')})"

    if theirs.get("version") != ours["version"]:
        return f"runs {named(theirs)}, this client {named(ours)}"
    revisions = (theirs.get("git_revision", "unknown"), ours["git_revision"])
    if "unknown" not in revisions:
        # two checkouts: their commits say it (uncommitted edits are each store's
        # git_dirty; comparing files would also refuse a checkout edited mid-study)
        if revisions[0] != revisions[1]:
            return f"runs {named(theirs)}, this client {named(ours)}"
        return None
    if theirs.get("source") != ours["source"]:  # an installed copy: its files say it
        return (f"runs other source code of hammerstudy {ours['version']} (source digest "
                f"{theirs.get('source')} against {ours['source']}; git "
                f"{revisions[0]} against {revisions[1]})")
    return None


def _mismatch_line(who: str, problem: str) -> str:
    return (f"{who} {problem}: every worker must run the same hammerstudy as the client "
            "(install this checkout on every node, e.g. pip install -e . on the shared "
            "file system, then restart the workers); no row was run on it")


def _checked_batch(expected: Mapping[str, str], evaluate: Evaluate,
                   batch: Sequence[tuple[int, dict[str, Any]]]) -> Any:
    """Worker task of the dask and submitit executors: the batch's records, or, when
    this worker's :func:`package_identity` differs from ``expected`` (the client's),
    ``{"mismatch": identity}`` without running a row."""
    mine = package_identity()
    if _identity_problem(mine, expected) is not None:
        try:  # the worker's address, to name it
            from distributed import get_worker

            mine = {**mine, "where": get_worker().address}
        except (ImportError, ValueError):
            pass
        return {"mismatch": mine}
    return _evaluate_batch(evaluate, batch)


def _accept_checked(result: Any, expected: Mapping[str, str], who: str) -> list[dict]:
    """The records of a :func:`_checked_batch` result; :class:`WorkerMismatch` for a
    worker that runs another hammerstudy."""
    if isinstance(result, dict) and "mismatch" in result:
        theirs = result["mismatch"]
        raise WorkerMismatch(_mismatch_line(f"{who} {theirs.get('where')}",
                                            _identity_problem(theirs, expected) or "differs"))
    return result


#: How often a batch is run again after its worker (dask) or job (submitit) died, before
#: its rows are recorded as ``WorkerCrash`` (dask's ``allowed-failures`` default).
ALLOWED_FAILURES = 3


#: How often a loky worker checks that the process that started it is alive [s].
WATCH_S = 0.5

#: ``prctl`` option: the signal the kernel sends when the parent (thread) dies.
_PR_SET_PDEATHSIG = 1


def _guard_worker(parent_pid: int, pdeathsig: bool) -> None:
    """loky worker initializer: this worker ends when ``parent_pid`` (the study) dies,
    and leaves Ctrl-C to it.

    ``pdeathsig`` (Linux): ask the kernel for SIGKILL when the thread that spawned this
    process ends (set only when that is the parent's main thread, whose end is the
    process's). Then, on every platform, a daemon thread polls ``os.getppid()`` every
    :data:`WATCH_S` s and calls ``os._exit`` when it is no longer ``parent_pid`` (the
    worker was re-parented: the parent died, also before the ``prctl``). SIGINT is
    ignored: a terminal's Ctrl-C reaches the whole process group, and the parent stops
    the workers itself (a worker's own KeyboardInterrupt would print its traceback and
    break the pool). Touches nothing a row computes, and never raises (a raising
    initializer breaks the pool).
    """
    if pdeathsig and sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
        except (OSError, AttributeError):  # no libc prctl: the poll below remains
            pass
    if os.getppid() != parent_pid:  # the parent died before the watch was set up
        os._exit(1)
    try:
        threading.Thread(target=_poll_parent, args=(parent_pid,),
                         name="hammerstudy-parent-watch", daemon=True).start()
    except RuntimeError:  # no thread to spare: the PDEATHSIG remains (on Linux)
        pass
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _poll_parent(parent_pid: int) -> None:
    while True:
        time.sleep(WATCH_S)
        if os.getppid() != parent_pid:
            os._exit(1)


# --------------------------------------------------------------------------------------
# progress
# --------------------------------------------------------------------------------------
def _fmt_duration(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "--:--"
    seconds = int(round(seconds))
    h, rem = divmod(seconds, 3600)
    m, s = divmod(rem, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m:02d}:{s:02d}"


class Progress:
    """tqdm if available, else a throttled ``done/total rate ETA`` line on stderr."""

    def __init__(self, total: int, enabled: bool, desc: str, stream: TextIO | None = None) -> None:
        self.total = total
        self.enabled = enabled and total > 0
        self.desc = desc
        self.stream = stream if stream is not None else sys.stderr
        self.done = 0
        self.failed = 0
        self.t0 = time.perf_counter()
        self._last = -math.inf
        self._bar = None
        if not self.enabled:
            return
        try:
            from tqdm.auto import tqdm
        except ImportError:
            tqdm = None
        if tqdm is not None and stream is None:
            self._bar = tqdm(total=total, desc=desc, unit="run", file=self.stream, smoothing=0.1)
        self._tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self._interval = 0.5 if self._tty else 10.0

    def update(self, n: int, failed: int = 0) -> None:
        self.done += n
        self.failed += failed
        if not self.enabled:
            return
        if self._bar is not None:
            self._bar.update(n)
            if failed:
                self._bar.set_postfix(failed=self.failed, refresh=False)
            return
        now = time.perf_counter()
        if now - self._last >= self._interval or self.done >= self.total:
            self._last = now
            self._write(now)

    def line(self, now: float | None = None) -> str:
        elapsed = (now if now is not None else time.perf_counter()) - self.t0
        rate = self.done / elapsed if elapsed > 0 else math.nan
        eta = (self.total - self.done) / rate if rate and rate > 0 else math.inf
        pct = 100.0 * self.done / self.total if self.total else 100.0
        fail = f", {self.failed} failed" if self.failed else ""
        return (
            f"{self.desc}: {self.done}/{self.total} ({pct:3.0f}%) "
            f"{rate:.1f} run/s, elapsed {_fmt_duration(elapsed)}, ETA {_fmt_duration(eta)}{fail}"
        )

    def _write(self, now: float) -> None:
        end = "" if self._tty else "\n"
        prefix = "\r" if self._tty else ""
        self.stream.write(f"{prefix}{self.line(now)}{end}")
        self.stream.flush()

    def close(self) -> None:
        if not self.enabled:
            return
        if self._bar is not None:
            self._bar.close()
            return
        if self._tty:
            self._write(time.perf_counter())
            self.stream.write("\n")
            self.stream.flush()


# --------------------------------------------------------------------------------------
# parent side
# --------------------------------------------------------------------------------------
def _auto_batch_size(n_rows: int, n_jobs: int) -> int:
    # ~8 batches per worker keeps the load balanced and the stream fine-grained, while
    # batching amortises the ~ms dispatch cost of a ~0.1 s run; cap at 32 rows.
    return max(1, min(32, math.ceil(n_rows / (8 * max(1, n_jobs)))))


def _batches(
    rows: Sequence[Mapping[str, Any]], indices: Sequence[int], size: int
) -> Iterator[list[tuple[int, dict[str, Any]]]]:
    for start in range(0, len(rows), size):
        stop = min(start + size, len(rows))
        yield [(indices[k], dict(rows[k])) for k in range(start, stop)]


def run_design(
    rows: Sequence[Mapping[str, Any]],
    evaluate: Evaluate,
    *,
    n_jobs: int = 2,
    on_result: Callable[[list[dict[str, Any]]], None] | None = None,
    batch_size: int | None = None,
    sample_indices: Sequence[int] | None = None,
    progress: bool = True,
    backend: str = "loky",
    desc: str = "design",
    dask_address: str | None = None,
    submitit: SubmititOptions | None = None,
) -> list[dict[str, Any]]:
    """Evaluate every row and return one record per row, sorted by ``sample_index``.

    Parameters
    ----------
    rows
        The design rows; a row's ``sample_index`` is its position in ``rows`` unless
        ``sample_indices`` gives them (e.g. to rerun the failed rows of a design).
    evaluate
        ``evaluate(sample_index, row) -> dict`` of outputs; must be picklable unless
        ``backend="sequential"`` (a module-level function or a ``functools.partial``
        of one).
        Its dict is merged into the record after ``sample_index``, ``status="ok"``,
        ``error=None``, ``kind=None``; it may set those itself to report a soft failure.
    n_jobs
        Worker processes (``-1`` = all cores). ``1`` is one worker process, not this
        one (see ``backend``).
    on_result
        Called in the parent with each finished batch of records, in completion order.
    batch_size
        Rows per worker task (default: about 8 tasks per worker, at most 32 rows).
    progress
        Show a progress bar with rate and ETA on stderr.
    backend
        ``"loky"`` (worker processes via joblib's reusable executor; ``n_jobs=1``
        still uses one worker process so that every row sees the same single-threaded
        BLAS), ``"threading"`` (joblib threads, for cheap GIL-releasing functions), or
        ``"sequential"`` (this process, for debugging). The last two use this
        process's BLAS threads, so the last bits of BLAS-dependent outputs may differ
        from the loky runs. ``"dask"`` runs the batches on a ``dask.distributed``
        cluster: the scheduler at ``dask_address`` (its workers must be able to import
        ``evaluate``'s module; ``n_jobs`` is then ignored and the batches sized for the
        cluster's worker threads), or without an address a ``LocalCluster`` of
        ``n_jobs`` single-threaded worker processes listening on 127.0.0.1 only, closed
        when the design ends. A batch whose worker died is retried on other workers
        (``distributed.scheduler.allowed-failures``, default 3), then becomes failure
        records with ``kind="WorkerCrash"``; the other batches carry on. The workers of
        a scheduler are checked first (:func:`package_identity`, :class:`WorkerMismatch`);
        a scheduler that goes away raises :class:`ExecutorLost`. ``"submitit"`` runs
        the batches as one submitit job array (SLURM, or submitit's local executor):
        see :class:`SubmititOptions`; ``n_jobs`` is the number of jobs running at once.
    dask_address
        The dask scheduler to connect to (``"tcp://host:8786"``), ``backend="dask"`` only.
    submitit
        Where and how the jobs of ``backend="submitit"`` run (required with it).
    """
    rows = list(rows)
    n = len(rows)
    if sample_indices is None:
        indices = list(range(n))
    else:
        indices = [int(i) for i in sample_indices]
        if len(indices) != n or len(set(indices)) != n:
            raise ValueError(
                f"sample_indices must give {n} distinct indices, one per row, "
                f"got {len(indices)} ({len(set(indices))} distinct)"
            )
    if n == 0:
        return []
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    dask_address = dask_address or None
    if dask_address is not None and backend != "dask":
        raise ValueError(
            f"dask_address is only used by backend='dask' (got backend={backend!r}): "
            "choose the dask executor or drop the address"
        )
    if (submitit is not None) != (backend == "submitit"):
        raise ValueError("backend='submitit' needs its SubmititOptions, and only it takes "
                         f"them (got backend={backend!r})")
    if backend == "sequential":
        n_jobs = 1
    if isinstance(n_jobs, bool) or not isinstance(n_jobs, int) or n_jobs == 0 or n_jobs < -1:
        raise ValueError(f"n_jobs must be a positive integer or -1, got {n_jobs!r}")
    from joblib import effective_n_jobs

    auto_batch = batch_size is None
    if batch_size is None and submitit is not None:
        # one job per array slot: each job pays its start (a Python, the imports, the
        # compiled kernel's cache), so fewer, longer jobs; a lost job loses one batch
        batch_size = submitit.rows_per_job or math.ceil(n / effective_n_jobs(n_jobs))
    elif batch_size is None:
        batch_size = _auto_batch_size(n, effective_n_jobs(n_jobs))
    elif isinstance(batch_size, bool) or not isinstance(batch_size, int) or batch_size < 1:
        raise ValueError(f"batch_size must be a positive integer, got {batch_size!r}")

    records: dict[int, dict[str, Any]] = {}
    bar = Progress(n, progress, desc)

    def accept(batch: list[dict[str, Any]]) -> None:
        for rec in batch:
            records[rec["sample_index"]] = rec
        bar.update(len(batch), sum(r.get("status") == STATUS_FAILED for r in batch))
        if on_result is not None:
            on_result(batch)

    try:
        if backend == "sequential":
            for batch in _batches(rows, indices, batch_size):
                accept(_evaluate_batch(evaluate, batch))
        elif backend == "dask":
            n_local = min(effective_n_jobs(n_jobs), math.ceil(n / batch_size))
            with _dask_client(dask_address, max(1, n_local)) as (client, n_workers):
                if auto_batch and dask_address is not None:
                    batch_size = _auto_batch_size(n, n_workers)
                stream = _dask_stream(
                    client, evaluate, _batches(rows, indices, batch_size), n_workers
                )
                with contextlib.closing(stream):
                    for batch in stream:
                        accept(batch)
        elif backend == "submitit":
            stream = _submitit_stream(evaluate, list(_batches(rows, indices, batch_size)),
                                      submitit, effective_n_jobs(n_jobs), desc)
            with contextlib.closing(stream):
                for batch in stream:
                    accept(batch)
        elif backend == "loky":
            _loky_with_crash_isolation(evaluate, rows, indices, records, accept, n_jobs, batch_size)
        else:
            stream = _threading_stream(evaluate, _batches(rows, indices, batch_size), n_jobs)
            for batch in stream:
                accept(batch)
    finally:
        bar.close()

    return [records[i] for i in sorted(indices)]


def _loky_with_crash_isolation(evaluate, rows, indices, records, accept, n_jobs, batch_size):
    """Stream on the loky pool; when a worker dies (which breaks the whole pool), rerun
    the rows that may have been in flight one at a time on a fresh one-worker pool, so
    that only the row that kills its worker is recorded as ``WorkerCrash``, then go on
    in parallel with the rest."""
    from joblib import effective_n_jobs

    by_index = dict(zip(indices, rows, strict=True))
    remaining = list(indices)
    while remaining:
        n_jobs_now = min(effective_n_jobs(n_jobs), math.ceil(len(remaining) / batch_size))
        n_workers = max(1, n_jobs_now)
        try:
            stream = _loky_stream(
                evaluate,
                _batches([by_index[i] for i in remaining], remaining, batch_size),
                n_workers,
            )
            for batch in stream:
                accept(batch)
            return
        except Exception as exc:
            if not _is_worker_crash(exc):
                raise
            crash = exc
        remaining = [i for i in remaining if i not in records]
        suspects = remaining[: 2 * n_workers * batch_size]
        warnings.warn(
            f"a worker process died ({type(crash).__name__}); rerunning the {len(suspects)} "
            "row(s) that were in flight one at a time to find the one that crashes",
            RuntimeWarning,
            stacklevel=3,
        )
        for i in suspects:
            try:
                for batch in _loky_stream(evaluate, iter([[(i, by_index[i])]]), 1):
                    accept(batch)
            except Exception as exc:
                if not _is_worker_crash(exc):
                    raise
                note = f"worker process died while running this row: {exc}".splitlines()[0]
                accept([failure_record(i, note, kind="WorkerCrash")])
        remaining = [i for i in remaining if i not in records]


#: Thread-pool variables pinned to 1 in workers (the list joblib's loky backend uses).
_THREAD_VARS = (
    "OMP_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "MKL_NUM_THREADS",
    "BLIS_NUM_THREADS",
    "VECLIB_MAXIMUM_THREADS",
    "NUMBA_NUM_THREADS",
    "NUMEXPR_NUM_THREADS",
)


def _threading_stream(
    evaluate: Evaluate, batches: Iterator[list], n_jobs: int
) -> Iterator[list[dict[str, Any]]]:
    """``backend="threading"``: joblib threads in this process (cheap, GIL-releasing
    evaluate functions), streamed as they complete."""
    from joblib import Parallel, delayed

    parallel = Parallel(
        n_jobs=n_jobs, backend="threading", return_as="generator_unordered", batch_size=1
    )
    yield from parallel(delayed(_evaluate_batch)(evaluate, b) for b in batches)


def _loky_stream(
    evaluate: Evaluate, batches: Iterator[list], n_workers: int
) -> Iterator[list[dict[str, Any]]]:
    """Stream batches through joblib's reusable loky executor, as they complete.

    Used for every ``n_jobs`` with the loky backend (rather than ``Parallel``, which
    runs ``n_jobs=1`` in this process, whose BLAS may be multi-threaded and round
    differently: last-bit differences in the model's RMS metrics). All workers get
    the same single-thread environment, so switching ``n_jobs`` between designs only
    resizes the pool instead of respawning it. At most ``2 n_workers`` batches are
    in flight, so rows are pickled lazily and results stream back.
    """
    from concurrent.futures import FIRST_COMPLETED, wait

    # joblib's factory shares loky's reusable-executor singleton with
    # Parallel(backend="loky"); loky's plain get_reusable_executor must not be mixed in.
    from joblib.executor import get_memmapping_executor

    env = {var: "1" for var in _THREAD_VARS}
    # equal arguments on every call from this process's main thread, so the pool is
    # reused; from another thread (whose end would fire a PDEATHSIG) only the poll
    watch = (os.getpid(), threading.current_thread() is threading.main_thread())
    executor = get_memmapping_executor(n_workers, timeout=300, env=env,
                                       initializer=_guard_worker, initargs=watch)
    pending: set = set()
    try:
        for batch in batches:
            pending.add(executor.submit(_evaluate_batch, evaluate, batch))
            if len(pending) >= 2 * n_workers:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for fut in done:
                    yield fut.result()
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for fut in done:
                yield fut.result()
    except KeyboardInterrupt:
        # Ctrl-C or SIGTERM: no worker may outlive the study (a reusable executor would
        # keep them, idle, for its timeout)
        executor.shutdown(wait=True, kill_workers=True)
        raise
    finally:  # interrupted (Ctrl-C, crash, on_result error): drop what has not started
        for fut in pending:
            fut.cancel()


_DASK_MISSING = "the dask executor needs the 'dask' extra: pip install -e '.[dask]'"


#: How long to wait for a dask scheduler at ``study.dask_address`` [s].
CONNECT_S = 10.0


def _import_distributed():
    try:
        import distributed
    except ImportError as error:
        raise ImportError(f"{_DASK_MISSING} ({error})") from None
    return distributed


@contextlib.contextmanager
def _dask_client(address: str | None, n_workers: int) -> Iterator[tuple[Any, int]]:
    """A ``dask.distributed`` client and the number of batches to keep in flight per
    round: the scheduler at ``address``, or a loopback ``LocalCluster`` of ``n_workers``
    single-threaded worker processes (closed on exit)."""
    distributed = _import_distributed()
    import dask

    if address is not None:
        try:
            client = distributed.Client(address, set_as_default=False, timeout=CONNECT_S)
        except (OSError, TimeoutError) as error:  # no scheduler there: a bad address
            raise ValueError(f"study.dask_address = {address!r}: cannot connect to a dask "
                             f"scheduler within {CONNECT_S:g} s ({type(error).__name__})") \
                from None
        try:
            _check_dask_workers(client)
            threads = sum(client.nthreads().values())
            yield client, max(1, threads)
        finally:
            _close_quietly(client)
        return

    # The nannies put ``pre-spawn-environ`` into os.environ before spawning a worker
    # (so numpy sees it at import), which leaks it into this process: restore it after.
    thread_env = {var: "1" for var in _THREAD_VARS}
    pre_spawn = {**dask.config.get("distributed.nanny.pre-spawn-environ", {}), **thread_env}
    saved = {var: os.environ.get(var) for var in pre_spawn}
    cluster = client = None
    try:
        with dask.config.set({"distributed.nanny.pre-spawn-environ": pre_spawn}):
            cluster = distributed.LocalCluster(
                n_workers=n_workers,
                threads_per_worker=1,
                processes=True,
                host="127.0.0.1",
                dashboard_address=None,
                env=thread_env,
            )
        client = distributed.Client(cluster, set_as_default=False)
        yield client, n_workers
    finally:
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
        for var, value in saved.items():
            if value is None:
                os.environ.pop(var, None)
            else:
                os.environ[var] = value


def _check_dask_workers(client: Any) -> None:
    """:class:`WorkerMismatch` naming the first worker of the scheduler whose
    :func:`package_identity` differs from this process's, or which cannot import
    hammerstudy at all. A worker that joins later is checked by each batch it runs."""
    def probe(dask_worker=None):  # local, so pickled by value: needs no hammerstudy
        try:
            from hammerstudy.study.runner import package_identity
        except Exception as error:  # noqa: BLE001 - the answer is the problem
            return {"error": f"{type(error).__name__}: {error}"}
        return dict(package_identity())

    ours = package_identity()
    answers = client.run(probe, on_error="return")
    for worker, theirs in sorted(answers.items()):
        if isinstance(theirs, BaseException):
            theirs = {"error": f"{type(theirs).__name__}: {theirs}"}
        if "error" in theirs:
            problem = (f"cannot import hammerstudy ({theirs['error']}); this client runs "
                       f"hammerstudy {ours['version']} (git {ours['git_revision']})")
        else:
            problem = _identity_problem(theirs, ours)
        if problem:
            raise WorkerMismatch(_mismatch_line(f"dask worker {worker}", problem))


def _close_quietly(client: Any) -> None:
    """Close a client whose scheduler may be gone, without distributed's log lines
    about the lost connection (the caller says what happened, in one line)."""
    import logging

    loggers = [logging.getLogger(name) for name in ("distributed.client",
                                                    "distributed.batched",
                                                    "distributed.core")]
    levels = [logger.level for logger in loggers]
    for logger in loggers:
        logger.setLevel(logging.CRITICAL)
    try:
        client.close(timeout=CONNECT_S)
    except Exception:  # noqa: BLE001 - closing a client of a dead scheduler
        pass
    finally:
        for logger, level in zip(loggers, levels, strict=True):
            logger.setLevel(level)


def _scheduler_lost(client: Any) -> ExecutorLost:
    address = getattr(getattr(client, "scheduler", None), "address", None) or "?"
    return ExecutorLost(
        f"lost the dask scheduler at {address} (the connection closed mid-study)",
        "start a dask scheduler and its workers, then run the same command with "
        "study.dask_address=<the new scheduler's address> to resume")


#: How often the dask stream counts the cluster's worker threads (workers that join a
#: running study get batches too; a lost one's share is not queued) [s].
COUNT_THREADS_S = 2.0


def _dask_stream(
    client: Any, evaluate: Evaluate, batches: Iterator[list], n_workers: int
) -> Iterator[list[dict[str, Any]]]:
    """Stream batches through a dask cluster as they complete, at most two per worker
    thread in flight (``n_workers`` at the start, then the cluster's count, every
    :data:`COUNT_THREADS_S` s: SLURM workers join a study that has started). When a
    worker dies, dask reschedules the batches it held (running or
    queued on it) and gives a batch up as ``KilledWorker`` after
    ``distributed.scheduler.allowed-failures`` (3) deaths; such a batch comes back as
    ``WorkerCrash`` failure records. A batch is one future, whose result comes back
    once, so a rerun batch is never delivered twice. When the scheduler goes away,
    every future is cancelled (``scheduler-connection-lost``): :class:`ExecutorLost`.
    Every batch runs through :func:`_checked_batch` (:class:`WorkerMismatch`). Other
    errors propagate."""
    from concurrent.futures import CancelledError

    from distributed import KilledWorker, as_completed

    expected = package_identity()
    owed: dict[Any, tuple[Any, list[int]]] = {}  # key -> (future, sample indices)
    queue = as_completed(loop=client.loop)
    batches = iter(batches)

    def submit() -> bool:
        batch = next(batches, None)
        if batch is None:
            return False
        future = client.submit(_checked_batch, expected, evaluate, batch, pure=False)
        owed[future.key] = (future, [i for i, _ in batch])
        queue.add(future)
        return True

    threads, counted = max(1, n_workers), time.monotonic()
    try:
        for _ in range(2 * threads):
            if not submit():
                break
        for future in queue:
            _, indices = owed.pop(future.key)
            if future.status == "cancelled" or client.status != "running":
                raise _scheduler_lost(client)
            if future.status == "error":
                exc = future.exception()
                if isinstance(exc, ImportError):  # a worker without (this) hammerstudy
                    raise WorkerMismatch(_mismatch_line(
                        "a dask worker", f"cannot run the study's code ({exc})")) from None
                if not isinstance(exc, KilledWorker):
                    raise exc
                warnings.warn(
                    f"a dask worker died running row(s) {indices} ({type(exc).__name__}); "
                    "recorded as failed (kind='WorkerCrash'); rerun them",
                    RuntimeWarning,
                    stacklevel=4,
                )
                note = f"dask worker died before this row finished: {exc}".splitlines()[0]
                result = [failure_record(i, note, kind="WorkerCrash") for i in indices]
            else:
                try:
                    result = future.result()
                except (CancelledError, OSError) as error:  # gone while fetching it
                    raise _scheduler_lost(client) from error
                result = _accept_checked(result, expected, "dask worker")
            future.release()
            if time.monotonic() - counted > COUNT_THREADS_S:  # workers come and go
                counted = time.monotonic()
                with contextlib.suppress(Exception):  # a lost scheduler: the next future says
                    threads = max(1, sum(client.nthreads().values()))
            while len(owed) < 2 * threads and submit():
                pass
            yield result
    finally:  # interrupted (Ctrl-C, on_result error, lost scheduler): drop the rest
        if owed and client.status == "running":
            client.cancel([future for future, _ in owed.values()])


# --------------------------------------------------------------------------------------
# submitit: a job array (SLURM, or submitit's local executor)
# --------------------------------------------------------------------------------------
_SUBMITIT_MISSING = "the submitit executor needs the 'slurm' extra: pip install -e '.[slurm]'"


@dataclass(frozen=True)
class SubmititOptions:
    """Where the jobs of ``backend="submitit"`` run.

    ``folder``: submitit's job folder (pickled batches, results, logs); on SLURM on a
    file system both this process and the nodes see, and never the store. ``cluster``:
    ``"slurm"``, ``"local"`` (submitit's local executor: jobs are processes of this
    machine), or ``"auto"`` (SLURM where ``sbatch`` is found, else local).
    ``partition``: the SLURM partition (empty: the cluster's default); ``timeout_min``:
    each job's time limit; ``rows_per_job``: rows per job (0: the rows divided evenly
    over ``n_jobs`` jobs, all running at once)."""

    folder: str
    cluster: str = "auto"
    partition: str = ""
    timeout_min: int = 60
    rows_per_job: int = 0


def _import_submitit():
    try:
        import submitit
    except ImportError as error:
        raise ImportError(f"{_SUBMITIT_MISSING} ({error})") from None
    return submitit


class SubmititBatch:
    """A submitit job's callable: :func:`_checked_batch` on one batch. Made a
    ``submitit.helpers.Checkpointable`` when submitit is imported (:func:`_batch_job`),
    so that a job pre-empted or near its time limit (SIGUSR2) is requeued by submitit
    with the same batch: the rows it had not returned run again, once."""

    def __call__(self, expected, evaluate, batch):
        return _checked_batch(expected, evaluate, batch)


def _batch_job() -> Any:
    submitit = _import_submitit()
    return type("CheckpointableBatch", (SubmititBatch, submitit.helpers.Checkpointable), {})


#: How often the client looks at its submitit jobs [s] (a local job's state is a
#: process poll; a SLURM job's comes from submitit's cached ``sacct`` watcher).
SUBMITIT_POLL_S = 0.2


def _submitit_executor(options: SubmititOptions, n_workers: int, name: str) -> Any:
    submitit = _import_submitit()
    cluster = None if options.cluster == "auto" else options.cluster
    executor = submitit.AutoExecutor(folder=os.path.join(options.folder, "%j"),
                                     cluster=cluster)
    setup = [f"export {var}=1" for var in _THREAD_VARS]  # before numpy is imported
    params: dict[str, Any] = dict(name=name, timeout_min=int(options.timeout_min),
                                  nodes=1, tasks_per_node=1, cpus_per_task=1,
                                  slurm_array_parallelism=max(1, n_workers),
                                  slurm_setup=setup, local_setup=setup)
    if options.partition:
        params["slurm_partition"] = options.partition
    executor.update_parameters(**params)
    return executor


def _submitit_stream(
    evaluate: Evaluate, batches: list[list], options: SubmititOptions, n_workers: int,
    name: str,
) -> Iterator[list[dict[str, Any]]]:
    """Run every batch as one job of a submitit job array and stream the results back
    as the jobs finish (the job writes its result into ``options.folder``; this
    process reads it: only it writes the store).

    A job that ends without a result (killed, its node lost, cancelled) is submitted
    again with the same batch, at most :data:`ALLOWED_FAILURES` times, then its rows
    are ``WorkerCrash`` failure records; a job that cannot import hammerstudy, or runs
    another version, is :class:`WorkerMismatch`. On an interrupt or an error the jobs
    still running are cancelled (no job outlives its study's client). The jobs are named
    ``name`` (the study id: ``scancel --name <study id>``)."""
    _import_submitit()
    from submitit.core.utils import FailedJobError, UncompletedJobError

    expected = package_identity()
    executor = _submitit_executor(options, n_workers, name or "hammerstudy")
    job_of = _batch_job()

    def submitted(job):
        if executor.cluster == "local":
            # a local job's result is on this machine's disk at once; on SLURM submitit
            # waits up to 15 s for a shared file system to show it
            job._results_timeout_s = 1
        return job

    with executor.batch():  # one SLURM job array
        array = [executor.submit(job_of(), expected, evaluate, b) for b in batches]
    jobs = {k: submitted(job) for k, job in enumerate(array)}
    failures = dict.fromkeys(jobs, 0)
    try:
        while jobs:
            finished = [k for k, job in jobs.items() if job.done()]
            if not finished:
                time.sleep(SUBMITIT_POLL_S)
                continue
            for k in finished:
                job = jobs.pop(k)
                try:
                    result = job.result()
                except UncompletedJobError as error:
                    text = str(error)
                    if isinstance(error, FailedJobError) and ("ModuleNotFoundError" in text
                                                             or "ImportError" in text):
                        # the job raised while loading its pickle: no hammerstudy there
                        line = next((t for t in reversed(text.splitlines())
                                     if "Error" in t), text.splitlines()[0])
                        raise WorkerMismatch(_mismatch_line(
                            f"submitit job {job.job_id}",
                            f"cannot run the study's code ({line.strip()})")) from None
                    failures[k] += 1
                    indices = [i for i, _ in batches[k]]
                    first = (text.strip().splitlines() or ["no result"])[0]
                    if failures[k] <= ALLOWED_FAILURES:
                        warnings.warn(f"submitit job {job.job_id} ended without a result "
                                      f"({first}); submitting its {len(indices)} row(s) "
                                      f"again ({failures[k]} of {ALLOWED_FAILURES})",
                                      RuntimeWarning, stacklevel=4)
                        jobs[k] = submitted(executor.submit(job_of(), expected, evaluate,
                                                            batches[k]))
                        continue
                    note = f"submitit job ended without a result {failures[k]} times: {first}"
                    yield [failure_record(i, note, kind="WorkerCrash") for i in indices]
                    continue
                yield _accept_checked(result, expected, f"submitit job {job.job_id} on")
    finally:  # interrupted, or an error: no job may go on without its client
        for job in jobs.values():
            with contextlib.suppress(Exception):
                job.cancel(check=False)


def _is_worker_crash(exc: BaseException) -> bool:
    try:
        from joblib.externals.loky.process_executor import TerminatedWorkerError
    except ImportError:  # pragma: no cover - loky is vendored by joblib
        return False
    from concurrent.futures.process import BrokenProcessPool

    return isinstance(exc, TerminatedWorkerError | BrokenProcessPool)
