"""The executors of :func:`~hammerstudy.study.runner.run_design` beyond this machine's
cores: a ``dask.distributed`` cluster (``backend="dask"``) and submitit job arrays
(``backend="submitit"``, SLURM or local processes), and the check that every worker
runs the same hammerstudy as the client (:func:`package_identity`).

Both run the batch function every executor shares (:mod:`hammerstudy.study.batches`:
failure records, the batch function, the thread limits) with the same thread limits as
loky, and send every batch's records back to the client, which alone writes the store
(``docs/cluster.md``); :mod:`hammerstudy.study.runner` chooses the executor, and its
docstring states the guarantees.
"""

from __future__ import annotations

import contextlib
import os
import time
import warnings
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .batches import (
    THREAD_VARS,
    Evaluate,
    ExecutorLost,
    WorkerMismatch,
    evaluate_batch,
    failure_record,
)

__all__ = ["package_identity", "SubmititOptions", "SubmititBatch", "ALLOWED_FAILURES",
           "CONNECT_S"]


_IDENTITY: dict[str, str] | None = None
#: The files of the package that make its behaviour (pyproject's package-data and code).
_SHIPPED = (".py", ".yaml", ".csv")


def _shipped_files() -> dict[str, Path]:
    """The package's code and data files by their path inside the installed package
    (``conf/...`` and ``studies/...`` too, which a checkout keeps at its top and a wheel
    inside the package: the same names either way)."""
    from importlib import resources

    package = Path(__file__).resolve().parents[1]
    roots = {"": package}
    for sub in ("conf", "studies"):
        where = Path(str(resources.files(f"hammerstudy.{sub}"))).resolve()
        if not where.is_relative_to(package):
            roots[f"{sub}/"] = where
    files = {}
    for prefix, root in roots.items():
        for path in root.rglob("*"):
            if "__pycache__" in path.parts or path.suffix not in _SHIPPED or not path.is_file():
                continue  # caches, an editor's temporary files
            files[prefix + path.relative_to(root).as_posix()] = path
    return files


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

        from .. import _version
        from . import store

        digest = hashlib.sha256()
        for name, path in sorted(_shipped_files().items()):
            digest.update(name.encode() + b"\0")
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
    return evaluate_batch(evaluate, batch)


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
def dask_client(address: str | None, n_workers: int) -> Iterator[tuple[Any, int]]:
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
    thread_env = {var: "1" for var in THREAD_VARS}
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
            from hammerstudy.study.cluster_executors import package_identity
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


def dask_stream(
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
    setup = [f"export {var}=1" for var in THREAD_VARS]  # before numpy is imported
    params: dict[str, Any] = dict(name=name, timeout_min=int(options.timeout_min),
                                  nodes=1, tasks_per_node=1, cpus_per_task=1,
                                  slurm_array_parallelism=max(1, n_workers),
                                  slurm_setup=setup, local_setup=setup)
    if options.partition:
        params["slurm_partition"] = options.partition
    executor.update_parameters(**params)
    return executor


def submitit_stream(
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
