"""How a design study scales over workers and executors, and what each executor costs a row.

    python benchmarks/bench_scaling.py               # the 1 408 rows of design_sensitivity, N = 128
    python benchmarks/bench_scaling.py --rows 88     # its first 88 rows, a quick look
    python benchmarks/bench_scaling.py --smoke       # seconds: 2 rows, 1 worker per executor

The rows are those of ``python -m hammerstudy study=sobol study.design=design_sensitivity
study.n=128`` (9 factors, Sobol N = 128 without second order: 128 x 11 = 1 408 rows,
seed 20141), each run by the study's own worker function (``evaluate_row``: the row
applied to the composed case, ``simulate_case``, its store record), in this order:

1. **bare loop**: ``simulate_case`` over the rows in this process, one thread per
   numerical library; its wall time T0 is the rows' compute;
2. **loky, 1 and 2 workers**: ``run_design`` on the local process pool (warmed up: the
   pool started and numba's cache loaded before the clock starts);
3. **dask, 1 and 2 workers**: a loopback cluster of separate processes, started as a user
   starts one on nodes (``dask scheduler --host 127.0.0.1 --port P --no-dashboard``, then
   ``dask worker tcp://127.0.0.1:P --nthreads 1 --nworkers 1 --no-dashboard`` per worker),
   warmed up likewise, ``run_design(backend="dask", dask_address=...)``.

Per executor and worker count k with wall time Tk it prints rows/s, the parallel
efficiency against the bare loop T0 / (k Tk) and against its own 1-worker run
T1 / (k Tk), and the overhead per row (k Tk - T0) / rows: the worker-seconds a row costs
beyond its compute (dispatch, pickling, result transfer, idle workers at the end). It
checks that every executor gave the same records bit for bit. Two client-side costs
that bound a cluster follow: the store's write of one part (what the client does per
batch, alone) and the dask scheduler's round trip per task (no-op tasks), with the
rows/s ceiling each sets. On a 2-core machine the cores cap the 2-worker runs, and other
work on the machine lowers every efficiency: read them with the load average printed
at start and end.
"""

from __future__ import annotations

import _common

_common.pin_threads()

import argparse  # noqa: E402
import contextlib  # noqa: E402
import functools  # noqa: E402
import os  # noqa: E402
import signal  # noqa: E402
import socket  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

#: The shipped study and the N that gives 1 408 rows (128 x (9 + 2)).
DESIGN, N, SEED = "design_sensitivity", 128, 20141
VOLATILE = ("wall_time_s", "finished_at")


def study_rows():
    """(case, rows) of the Sobol design of ``design_sensitivity`` at N = 128."""
    import hammerstudy as hs
    from hammerstudy.app.compose import config_dirs
    from hammerstudy.study.design import sobol_design
    from hammerstudy.study.study_file import design_factors, load_study_file

    case = hs.default_case()
    factors = design_factors(load_study_file(DESIGN, config_dirs()), case)
    _, _, rows = sobol_design(factors, N, SEED, calc_second_order=False)
    return case, rows


def bare_loop(case, rows) -> float:
    """Wall time of ``simulate_case`` over ``rows`` in this process (after one warm call)."""
    import hammerstudy as hs
    from hammerstudy.study.study_file import typed_row

    hs.simulate_case(case)  # numba's cache loaded before the clock starts
    start = time.perf_counter()
    for row in rows:
        try:
            hs.simulate_case(case.with_values(typed_row(case, row)))
        except Exception:  # noqa: BLE001 - a failing row costs its time, as in a study
            pass
    return time.perf_counter() - start


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


@contextlib.contextmanager
def loopback_cluster(n_workers: int, workdir: Path):
    """``dask scheduler`` and ``n_workers`` ``dask worker`` processes on 127.0.0.1, each
    in its own process group (killed at the end); yields the scheduler's address."""
    from distributed import Client

    dask = [str(Path(sys.executable).with_name("dask"))]
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    log = open(workdir / f"cluster-{n_workers}.log", "ab")  # noqa: SIM115
    common = dict(cwd=workdir, stdout=log, stderr=log, start_new_session=True)
    procs = [subprocess.Popen([*dask, "scheduler", "--host", "127.0.0.1", "--port",
                               str(port), "--no-dashboard"], **common)]
    try:
        for k in range(n_workers):
            procs.append(subprocess.Popen(
                [*dask, "worker", address, "--nthreads", "1", "--nworkers", "1",
                 "--no-dashboard", "--host", "127.0.0.1", "--name", f"w{k}",
                 "--local-directory", str(workdir / f"w{k}")], **common))
        deadline = time.monotonic() + 120
        while True:
            try:
                with Client(address, timeout=5, set_as_default=False) as client:
                    client.wait_for_workers(n_workers, timeout=120)
                break
            except OSError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.2)
        yield address
    finally:
        for proc in procs:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        log.close()


def _warm(index: int, row: dict, pause_s: float = 2.0) -> dict:
    """Warm-up task: this worker's numba cache loaded, then ``pause_s`` of nothing, so
    that the next warm-up task goes to a worker not warmed yet."""
    import hammerstudy as hs

    hs.simulate_case(hs.default_case())
    time.sleep(pause_s)
    return {"pid": os.getpid()}


def timed(rows, evaluate, workers: int, **how) -> tuple[float, list[dict]]:
    """Wall time and records of ``run_design`` over ``rows``, after a warm-up of every
    worker (the pool or cluster started, numba's cache loaded: ``_warm``; one worker
    needs no pause)."""
    from hammerstudy.study.runner import run_design

    warm = functools.partial(_warm, pause_s=2.0 if workers > 1 else 0.0)
    warmed = run_design([{}] * (2 * workers), warm, progress=False, batch_size=1, **how)
    if len({r["pid"] for r in warmed}) < workers:
        print(f"  (warm-up reached {len({r['pid'] for r in warmed})} of {workers} workers)")
    start = time.perf_counter()
    records = run_design(rows, evaluate, progress=False, **how)
    return time.perf_counter() - start, records


def comparable(records: list[dict]):
    """The records as a frame without their times (``DataFrame.equals``: NaN equals NaN,
    every other value exactly)."""
    import pandas as pd

    return pd.DataFrame([{k: v for k, v in r.items() if k not in VOLATILE} for r in records])


def store_write_cost(records: list[dict], workdir: Path, batch: int, repeats: int = 9) -> float:
    """Seconds the client takes to write one part of ``batch`` records (median of
    ``repeats``)."""
    from hammerstudy.study.store import RunStore

    store = RunStore(workdir / "store")
    part = (records * (batch // max(1, len(records)) + 1))[:batch]
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        store.write_part(part)
        times.append(time.perf_counter() - start)
    return sorted(times)[len(times) // 2]


def scheduler_round_trip(address: str, tasks: int = 400) -> float:
    """Seconds per no-op task through the scheduler (submit, run, result), tasks kept in
    flight as the study's stream keeps them."""
    from distributed import Client, as_completed

    with Client(address, set_as_default=False) as client:
        client.gather(client.map(abs, range(20), pure=False))  # warm
        start = time.perf_counter()
        done = 0
        for _ in as_completed(client.map(abs, range(tasks), pure=False), loop=client.loop):
            done += 1
        return (time.perf_counter() - start) / done


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", type=int, default=0,
                        help="run only the first ROWS rows of the 1 408 (0: all)")
    parser.add_argument("--smoke", action="store_true",
                        help="the first 2 rows on 1 worker of each executor: seconds, to "
                             "check that the script runs (the figures mean little)")
    args = parser.parse_args()
    workers = (1,) if args.smoke else (1, 2)
    if args.smoke:
        args.rows = 2
    for line in _common.machine_lines():
        print(line)
    from hammerstudy.study.session import evaluate_row

    case, rows = study_rows()
    print(f"study: {DESIGN}, Sobol N = {N} -> {len(rows)} rows", end="")
    if args.rows:
        rows = rows[:args.rows]
        print(f"; timing the first {len(rows)}", end="")
    print()
    evaluate = functools.partial(evaluate_row, base_case=case, base_overrides=(),
                                 study_id="bench-scaling", group_choices={})
    n = len(rows)
    t0 = bare_loop(case, rows)
    print(f"bare loop over simulate_case: {t0:.1f} s, {1e3 * t0 / n:.0f} ms a row "
          f"(load {_common.load_average()})", flush=True)
    runs: dict[tuple[str, int], tuple[float, list[dict]]] = {}
    for k in workers:
        runs[("loky", k)] = timed(rows, evaluate, k, n_jobs=k)
        print(f"loky {k}: {runs[('loky', k)][0]:.1f} s (load {_common.load_average()})",
              flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        workdir = Path(tmp)
        for k in workers:
            with loopback_cluster(k, workdir) as address:
                runs[("dask", k)] = timed(rows, evaluate, k, backend="dask",
                                          dask_address=address)
                print(f"dask {k}: {runs[('dask', k)][0]:.1f} s (load "
                      f"{_common.load_average()})", flush=True)
                if k == 1:
                    per_task = scheduler_round_trip(address, 20 if args.smoke else 400)
        reference = comparable(runs[("loky", 1)][1])
        same = all(comparable(records).equals(reference) for _, records in runs.values())
        # a part per batch: 32 rows is the runner's largest batch; a study spread over
        # many workers gets smaller ones (about 8 batches per worker)
        per_part = {b: store_write_cost(runs[("loky", 1)][1], workdir, b,
                                        3 if args.smoke else 9) for b in (1, 8, 32)}

    print()
    table = []
    for (name, k), (wall, _) in runs.items():
        t1 = runs[(name, 1)][0]
        table.append([f"{name}", str(k), f"{wall:.1f}", f"{n / wall:.2f}",
                      f"{t0 / (k * wall):.2f}", f"{t1 / (k * wall):.2f}",
                      f"{1e3 * (k * wall - t0) / n:.0f}"])
    _common.table(["executor", "workers", "wall s", "rows/s", "eff. vs bare",
                   "eff. vs 1 worker", "overhead ms/row"], table)
    print(f"\nrecords identical on every executor and worker count: {'yes' if same else 'NO'}")
    for b, cost in per_part.items():
        print(f"client's store write: {1e3 * cost:.1f} ms a part of {b} row(s): at most "
              f"{b / cost:.0f} rows/s whatever the cluster, in batches of {b}")
    for b in per_part:
        print(f"dask scheduler: {1e3 * per_task:.2f} ms a task round trip: at most "
              f"{b / per_task:.0f} rows/s in batches of {b}")
    print(f"row compute: {t0 / n:.3f} s; one worker's ceiling {n / t0:.2f} rows/s")
    print(f"load average (1, 5, 15 min) at end: {_common.load_average()}")


if __name__ == "__main__":
    main()
