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
  :func:`~hammerstudy.study.cluster_executors.package_identity` (version, git
  revision, digest of the package's source) is compared with this process's, and a
  batch run by a worker that differs (one that joined later) is refused, not stored
  (:class:`WorkerMismatch`).
* **Lost workers, lost scheduler** — a batch whose dask worker or submitit job died is
  run again (at most :data:`~hammerstudy.study.cluster_executors.ALLOWED_FAILURES`
  times, then its rows are ``WorkerCrash`` failures); a submitit job pre-empted or
  timed out is requeued by submitit itself (the batch is
  :class:`~hammerstudy.study.cluster_executors.SubmititBatch`, a ``Checkpointable``).
  A lost dask scheduler ends the design with :class:`ExecutorLost` (what is stored
  stays stored).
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

The dask and submitit executors are in :mod:`hammerstudy.study.cluster_executors`; what
every executor shares (the batch function, failure records, the thread limits) in
:mod:`hammerstudy.study.batches`.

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
import warnings
from collections.abc import Callable, Iterator, Mapping, Sequence
from typing import Any, TextIO

from .batches import (
    STATUS_FAILED,
    STATUS_OK,
    THREAD_VARS,
    Evaluate,
    ExecutorLost,
    WorkerMismatch,
    evaluate_batch,
    failure_record,
)
from .cluster_executors import SubmititOptions, dask_client, dask_stream, submitit_stream

__all__ = ["run_design", "failure_record", "WorkerMismatch", "ExecutorLost", "BACKENDS",
           "STATUS_OK", "STATUS_FAILED", "Evaluate"]

BACKENDS = ("loky", "dask", "submitit", "threading", "sequential")
#: The thread-pool variables pinned to 1 in every worker (the name the tests know).
_THREAD_VARS = THREAD_VARS


# --------------------------------------------------------------------------------------
# worker side
# --------------------------------------------------------------------------------------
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
        a scheduler are checked first (:class:`WorkerMismatch`,
        :func:`~hammerstudy.study.cluster_executors.package_identity`); a scheduler
        that goes away raises :class:`ExecutorLost`. ``"submitit"`` runs the batches as
        one submitit job array (SLURM, or submitit's local executor): see
        :class:`~hammerstudy.study.cluster_executors.SubmititOptions`; ``n_jobs`` is the
        number of jobs running at once.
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
                accept(evaluate_batch(evaluate, batch))
        elif backend == "dask":
            n_local = min(effective_n_jobs(n_jobs), math.ceil(n / batch_size))
            with dask_client(dask_address, max(1, n_local)) as (client, n_workers):
                if auto_batch and dask_address is not None:
                    batch_size = _auto_batch_size(n, n_workers)
                stream = dask_stream(
                    client, evaluate, _batches(rows, indices, batch_size), n_workers
                )
                with contextlib.closing(stream):
                    for batch in stream:
                        accept(batch)
        elif backend == "submitit":
            stream = submitit_stream(evaluate, list(_batches(rows, indices, batch_size)),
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


def _threading_stream(
    evaluate: Evaluate, batches: Iterator[list], n_jobs: int
) -> Iterator[list[dict[str, Any]]]:
    """``backend="threading"``: joblib threads in this process (cheap, GIL-releasing
    evaluate functions), streamed as they complete."""
    from joblib import Parallel, delayed

    parallel = Parallel(
        n_jobs=n_jobs, backend="threading", return_as="generator_unordered", batch_size=1
    )
    yield from parallel(delayed(evaluate_batch)(evaluate, b) for b in batches)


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

    env = {var: "1" for var in THREAD_VARS}
    # equal arguments on every call from this process's main thread, so the pool is
    # reused; from another thread (whose end would fire a PDEATHSIG) only the poll
    watch = (os.getpid(), threading.current_thread() is threading.main_thread())
    executor = get_memmapping_executor(n_workers, timeout=300, env=env,
                                       initializer=_guard_worker, initargs=watch)
    pending: set = set()
    try:
        for batch in batches:
            pending.add(executor.submit(evaluate_batch, evaluate, batch))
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


def _is_worker_crash(exc: BaseException) -> bool:
    try:
        from joblib.externals.loky.process_executor import TerminatedWorkerError
    except ImportError:  # pragma: no cover - loky is vendored by joblib
        return False
    from concurrent.futures.process import BrokenProcessPool

    return isinstance(exc, TerminatedWorkerError | BrokenProcessPool)
