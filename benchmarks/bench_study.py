"""Wall time of a large Sobol study and the parallel efficiency of the design runner.

    python benchmarks/bench_study.py            # 11 264 runs (N = 1024, 9 factors)
    python benchmarks/bench_study.py --n 128    # 1 408 runs, a quick look

Measured in one process, on the study file ``studies/design_sensitivity.yaml`` with
the default configuration (2 s simulated per run, last 0.5 s measured):

1. a calibration subset (``--subset`` Saltelli rows) on 1 worker and on 2 workers:
   runs per second and the parallel efficiency ``T1 / (2 T2)``;
2. the whole study on ``--jobs`` workers (default 2), through the same code path as
   ``python -m hammerstudy study=sobol`` (sampling, workers, streamed Parquet parts,
   collect, analysis, report), against the issue's target of 15 minutes.
"""

from __future__ import annotations

import argparse
import os
import shutil
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from hammerstudy.app.compose import compose  # noqa: E402
from hammerstudy.app.studies import run_study  # noqa: E402
from hammerstudy.study.store import RunStore  # noqa: E402

OUT = Path("outputs/bench_study")


def timed_study(n: int, jobs: int, name: str, extra: list[str]) -> tuple[float, int, int]:
    overrides = [
        "study=sobol",
        "study.design=design_sensitivity",
        f"study.n={n}",
        f"study.n_jobs={jobs}",
        f"study.name={name}",
        f"study.store_dir={OUT}",
        *extra,
    ]
    shutil.rmtree(OUT / name, ignore_errors=True)
    cfg = compose(overrides)
    start = time.perf_counter()
    root = run_study(cfg, overrides, {"study": "sobol"})
    wall = time.perf_counter() - start
    frame = RunStore(root).read(name)
    return wall, len(frame), int((frame["status"] == "failed").sum())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=1024, help="Saltelli base samples (power of 2)")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--subset", type=int, default=32, help="base samples for calibration")
    parser.add_argument(
        "extra", nargs="*", help="further overrides, e.g. sim.initial_state=continuation"
    )
    args = parser.parse_args()
    print(f"cpus: {os.cpu_count()}")
    # warm-up: compile/load the numba cache in the parent and start the workers
    timed_study(4, 2, "warmup", args.extra)
    t1, rows1, _ = timed_study(args.subset, 1, "calibrate-1", args.extra)
    t2, rows2, _ = timed_study(args.subset, 2, "calibrate-2", args.extra)
    print(
        f"calibration, {rows1} runs: 1 worker {t1:.1f} s ({rows1 / t1:.1f} runs/s), "
        f"2 workers {t2:.1f} s ({rows2 / t2:.1f} runs/s); "
        f"parallel efficiency T1/(2 T2) = {t1 / (2 * t2):.2f}"
    )
    wall, rows, failed = timed_study(args.n, args.jobs, f"sobol-n{args.n}", args.extra)
    print(
        f"full study: {rows} runs ({failed} failed) on {args.jobs} workers in {wall:.0f} s "
        f"= {wall / 60:.1f} min ({rows / wall:.1f} runs/s); target <= 15 min for 10 000 runs: "
        f"{'met' if wall * 10000 / rows <= 900 else 'NOT met'} "
        f"(scaled to 10 000 runs: {wall * 10000 / rows / 60:.1f} min)"
    )
    print(f"report: {OUT / f'sobol-n{args.n}' / 'report.md'}")


if __name__ == "__main__":
    main()
