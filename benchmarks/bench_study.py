"""Wall time of a large Sobol study and the parallel efficiency of the design runner.

    python benchmarks/bench_study.py            # 11 264 runs (N = 1024, 9 factors)
    python benchmarks/bench_study.py --n 128    # 1 408 runs, a quick look
    python benchmarks/bench_study.py --smoke    # seconds: an 8-run study on 1 worker

Measured in one process, on the study file ``studies/design_sensitivity.yaml`` with
the default configuration (2 s simulated per run, last 0.5 s measured):

1. a calibration subset (``--subset`` Saltelli rows) on 1 worker and on 2 workers:
   runs per second and the parallel efficiency ``T1 / (2 T2)``;
2. the whole study on ``--jobs`` workers (default 2), through the same code path as
   ``python -m hammerstudy study=sobol`` (sampling, workers, streamed Parquet parts,
   collect, analysis, report; ``study.impute=mean``, so that a few failed rows do not
   make the analysis refuse before it is timed), against the project's target of 2.5 minutes for a
   10 000-run study on the 2 cores (the full study's time is also scaled to 10 000
   runs: that figure is a linear extrapolation).
"""

from __future__ import annotations

import _common

_common.pin_threads()

import argparse  # noqa: E402
import shutil  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

from hammerstudy.app.compose import compose  # noqa: E402
from hammerstudy.app.studies import run_study  # noqa: E402
from hammerstudy.study.store import RunStore  # noqa: E402

OUT = Path("outputs/bench_study")
TARGET_S = 150.0  # a 10 000-run Sobol study on the 2 cores


def timed_study(n: int, jobs: int, name: str, extra: list[str], out: Path = OUT,
                design: str = "design_sensitivity") -> tuple[float, int, int]:
    overrides = [
        "study=sobol",
        f"study.design={design}",
        f"study.n={n}",
        f"study.n_jobs={jobs}",
        f"study.name={name}",
        f"study.store_dir={out}",
        "study.impute=mean",  # a few failed rows must not stop the analysis being timed
        *extra,
    ]
    shutil.rmtree(out / name, ignore_errors=True)
    cfg = compose(overrides)
    start = time.perf_counter()
    root = run_study(cfg, overrides, {"study": "sobol"})
    wall = time.perf_counter() - start
    frame = RunStore(root).read(name)
    return wall, len(frame), int((frame["status"] == "failed").sum())


def smoke(extra: list[str]) -> None:
    """One 8-run study (N = 2 of the 2 factors of speed_orifice_grid) on 1 worker in a
    temporary store, without its report (its plots take longer than the runs), printed
    as a table: that the script's path through the study runs, in seconds."""
    from hammerstudy.kinds.sobol import Sobol

    with tempfile.TemporaryDirectory(prefix="bench-study-") as tmp:
        write_report, Sobol.report = Sobol.report, _no_report
        try:
            wall, rows, failed = timed_study(2, 1, "smoke", ["study.progress=false", *extra],
                                             Path(tmp), design="speed_orifice_grid")
        finally:
            Sobol.report = write_report
    _common.table(["study", "runs", "failed", "workers", "wall s", "runs/s"],
                  [["sobol N=2 of speed_orifice_grid (--smoke, no report)", str(rows),
                    str(failed), "1", f"{wall:.1f}", f"{rows / wall:.1f}"]])


def _no_report(self, run) -> Path:
    """``--smoke``: in place of the study's report (``Sobol.report``), a one-line page
    (the app appends the study's inputs to whatever page the kind returns)."""
    page = Path(run.root) / "report.md"
    page.write_text("# Smoke run of bench_study.py: no report\n")
    return page


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=1024, help="Saltelli base samples (power of 2)")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--subset", type=int, default=32, help="base samples for calibration")
    parser.add_argument("--smoke", action="store_true",
                        help="one 8-run study on 1 worker in a temporary store: seconds, "
                             "to check that the script runs (the figures mean little)")
    parser.add_argument(
        "extra", nargs="*", help="further overrides, e.g. 'sim.starts=[continuation]'"
    )
    args = parser.parse_args()
    for line in _common.machine_lines():
        print(line)
    if args.smoke:
        smoke(args.extra)
        print(f"load average (1, 5, 15 min) at end: {_common.load_average()}")
        return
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
    scaled = wall * 10000 / rows
    print(
        f"full study: {rows} runs ({failed} failed) on {args.jobs} workers in {wall:.0f} s "
        f"= {wall / 60:.1f} min ({rows / wall:.1f} runs/s, measured); scaled linearly to "
        f"10 000 runs: {scaled / 60:.1f} min; target <= {TARGET_S / 60:g} min for 10 000 runs: "
        f"{_common.verdict(scaled <= TARGET_S)}"
    )
    print(f"report: {OUT / f'sobol-n{args.n}' / 'report.md'}")
    print(f"load average (1, 5, 15 min) at end: {_common.load_average()}")


if __name__ == "__main__":
    main()
