"""What a design row costs, by kind of motion, against a baseline revision in the same run.

    python benchmarks/bench_rows.py                          # 96 points, baseline 77d81f7
    python benchmarks/bench_rows.py --points 32 --baseline HEAD~3
    python benchmarks/bench_rows.py --smoke       # seconds: 2 points, this checkout twice

A seeded uniform sample of ``studies/design_sensitivity.yaml`` (the Chapter-4 space) is
run by this checkout and by the baseline revision (a temporary ``git worktree``), each
point in a fresh call of ``simulate_case`` on ``--jobs`` worker processes, the two
versions interleaved point by point so that machine load falls on both alike. Per
version it prints, by orbit label: rows, worker wall time per row, revolutions per
stage (transient, shooting, measurement, Lyapunov) and right-hand-side calls; the
share of the time each kind takes; the projected wall time of a 10 000-run Sobol study
on 2 workers (rows x mean time / 2); and for the rows measured as long-run means, the
cost per point of confidence: seconds of worker time that a ±1 % half-width of a_hw
would take (time x (half-width / 1 %)^2, the 1/sqrt(n) law). The ratios new / baseline
are the benchmark's result; the absolute figures hold for the machine printed with them.
"""

from __future__ import annotations

import _common

_common.pin_threads()

import argparse  # noqa: E402
import contextlib  # noqa: E402
import io  # noqa: E402
import json  # noqa: E402
import os  # noqa: E402
import platform  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
STAGES = ("transient", "shooting", "measurement", "lyapunov")

#: Run in a worker of either version: one point, its labels, time and stage counts.
WORKER = r"""
import json, sys, time
import hammerstudy as hs
case = hs.default_case()
hs.simulate_case(case)  # compile (or load the cache) before anything is timed
for line in sys.stdin:
    values = json.loads(line)
    start = time.perf_counter()
    try:
        r = hs.simulate_case(case.with_values(values))
        m = r.metrics
        out = {"orbit": r.orbit, "regime": r.regime, "wall_s": time.perf_counter() - start,
               "stats": r.stats, "a_hw": m["handle_acc_hw_rms_m_s2"],
               "a_hw_ci95": m.get("handle_acc_hw_rms_m_s2_ci95", float("nan"))}
    except Exception as error:
        out = {"orbit": "failed", "regime": "", "wall_s": time.perf_counter() - start,
               "stats": {}, "error": str(error)[:200]}
    print(json.dumps(out), flush=True)
"""


def sample_points(n: int, seed: int) -> list[dict[str, float]]:
    """``n`` seeded uniform points of the design_sensitivity factors."""
    import hammerstudy as hs
    from hammerstudy.app.compose import config_dirs
    from hammerstudy.study.study_file import design_factors, load_study_file

    case = hs.default_case()
    factors = design_factors(load_study_file("design_sensitivity", config_dirs()), case)
    rng = np.random.default_rng(seed)
    return [{f.name: float(f.low + (f.high - f.low) * rng.random()) for f in factors}
            for _ in range(n)]


def _worker(path: Path) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(path), OMP_NUM_THREADS="1",
               OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1")
    return subprocess.Popen([sys.executable, "-c", WORKER], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, text=True, env=env, cwd=path)


def run_points(paths: dict[str, Path], points: list[dict], jobs: int) -> dict[str, list]:
    """Every point through every version, ``jobs`` workers per version, interleaved."""
    out: dict[str, list] = {name: [None] * len(points) for name in paths}
    workers = {name: [_worker(path) for _ in range(jobs)] for name, path in paths.items()}
    try:
        for start in range(0, len(points), jobs):
            chunk = list(enumerate(points[start:start + jobs], start))
            for name in paths:  # the versions take turns, each on its own workers
                for (_, values), worker in zip(chunk, workers[name], strict=False):
                    worker.stdin.write(json.dumps(values) + "\n")
                    worker.stdin.flush()
                for (i, _), worker in zip(chunk, workers[name], strict=False):
                    out[name][i] = json.loads(worker.stdout.readline())
            done = min(start + jobs, len(points))
            print(f"\r{done}/{len(points)} points", end="", file=sys.stderr, flush=True)
    finally:
        print(file=sys.stderr)
        for group in workers.values():
            for worker in group:
                worker.stdin.close()
                worker.wait(timeout=60)
    return out


def summarise(rows: list[dict], jobs: int) -> list[str]:
    total = sum(r["wall_s"] for r in rows)
    table = []
    for orbit in sorted({r["orbit"] for r in rows}):
        group = [r for r in rows if r["orbit"] == orbit]
        wall = sum(r["wall_s"] for r in group)
        revs = [np.mean([r["stats"].get(f"{s}_revs", 0.0) for r in group]) for s in STAGES]
        rhs = np.mean([sum(v for k, v in r["stats"].items() if k.endswith("_rhs_calls"))
                       for r in group])
        table.append([orbit, str(len(group)), f"{1e3 * wall / len(group):.1f}",
                      f"{100 * wall / total:.1f}", " / ".join(f"{v:.0f}" for v in revs),
                      f"{rhs:.0f}"])
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        _common.table(["orbit", "rows", "wall ms/row", "share %",
                       f"revolutions per row ({', '.join(STAGES)})", "RHS calls/row"], table)
    lines = ["  " + line for line in printed.getvalue().splitlines()]
    lines.append(f"  all {len(rows)} rows: {1e3 * total / len(rows):.1f} ms per row of worker "
                 f"time; a 10 000-run study on {jobs} workers: "
                 f"{10_000 * total / len(rows) / jobs / 60:.1f} min")
    means = [r for r in rows if r.get("a_hw_ci95", 0) and np.isfinite(r["a_hw_ci95"])
             and r["a_hw_ci95"] > 0]
    if means:
        per_point = [r["wall_s"] * (100 * r["a_hw_ci95"] / r["a_hw"]) ** 2 for r in means]
        lines.append(f"  long-run means: {len(means)} rows, a_hw ±"
                     f"{np.median([100 * r['a_hw_ci95'] / r['a_hw'] for r in means]):.1f} % "
                     f"(median) in {np.median([r['wall_s'] for r in means]):.2f} s; "
                     f"±1 % would take {np.median(per_point):.0f} s of worker time per row")
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=96)
    parser.add_argument("--seed", type=int, default=11)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--baseline", default="77d81f7",
                        help="git revision to compare with (default: before the long-run "
                             "means; '.': this checkout against itself, the comparison's "
                             "noise)")
    parser.add_argument("--smoke", action="store_true",
                        help="2 points (seed 0) on 1 worker per version, this checkout as "
                             "its own baseline: seconds, to check that the script runs")
    args = parser.parse_args()
    if args.smoke:  # seed 0's first two points: one periodic, one quasi-periodic row
        args.points, args.seed, args.jobs, args.baseline = 2, 0, 1, "."
    _common.check_revision(args.baseline)
    points = sample_points(args.points, args.seed)
    with _common.baseline_worktree(args.baseline) as base:
        start = time.perf_counter()
        results = run_points({"baseline": base, "this checkout": ROOT}, points, args.jobs)
        elapsed = time.perf_counter() - start
    print(f"{args.points} points of design_sensitivity (seed {args.seed}), {args.jobs} workers "
          f"per version, {elapsed:.0f} s; {platform.processor() or platform.machine()}, "
          f"{os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}, "
          f"{time.strftime('%Y-%m-%d')}")
    walls = {}
    for name, rows in results.items():
        print(f"{name}:")
        print("\n".join(summarise(rows, args.jobs)))
        walls[name] = sum(r["wall_s"] for r in rows)
    # the same points in both versions: a row the baseline left quasi-periodic and this
    # checkout converges would otherwise raise this checkout's periodic mean
    both = [i for i in range(len(points))
            if all(results[name][i]["orbit"] == "periodic" for name in results)]
    periodic = {name: np.mean([rows[i]["wall_s"] for i in both] or [np.nan])
                for name, rows in results.items()}
    rhs = {name: np.mean([sum(v for k, v in rows[i]["stats"].items()
                              if k.endswith("_rhs_calls")) for i in both] or [np.nan])
           for name, rows in results.items()}
    ratio = walls["this checkout"] / walls["baseline"]
    print(f"ratio this checkout / baseline: all rows {ratio:.2f}x (target <= 1.5x); the "
          f"{len(both)} rows periodic in both: " + (
              f"{periodic['this checkout'] / periodic['baseline']:.2f}x per row (target <= "
              f"1x), RHS calls {rhs['this checkout'] / rhs['baseline']:.2f}x" if both
              else "none"))


if __name__ == "__main__":
    main()
