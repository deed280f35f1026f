"""What a design row costs, where its time goes, against a baseline revision in the same run.

    python benchmarks/bench_rows.py                          # 160 points, baseline 262f8e7
    python benchmarks/bench_rows.py --points 64 --baseline HEAD~3
    python benchmarks/bench_rows.py --set sim.max_measure_s=1   # overrides for this checkout
    python benchmarks/bench_rows.py --smoke       # seconds: 2 points, this checkout twice

A seeded uniform sample of ``studies/design_sensitivity.yaml`` (the Chapter-4 space, the
thesis's leak-free chamber; each version with its own study file's ``overrides``, as
its study would run the rows) is run by this checkout and by the baseline revision (a
temporary ``git worktree``; default: main before issue 23's work), each point in a fresh
call of ``simulate_case`` on ``--jobs`` worker processes, the two versions interleaved
point by point so that the machine's load falls on both alike. In each worker the
kernel's integrations are timed by stage (``Integrator._integrate`` wrapped, the same
code in both versions), so that a row's worker time splits into the transient, the
shooting, the measurement, the Lyapunov estimate, the sealed selection and the rest
(Python: composition, packing, the per-revolution reduction, period detection, the
statistics). Per version it prints, by orbit label and by kind (periodic rows, rows
without a period, neutral rows with their sealed selection): rows, worker time per row
and that split, revolutions per stage and right-hand-side calls (which do not depend on
the load); the projected time of a 10 000-run study on 2 workers (10 000 x the mean row
/ 2); the noise share of each of the study's outputs over the sample (the share of an
output's variance that is the long-run means' measurement noise,
``hammerstudy.report.noise``); and then the ratios baseline / this checkout over all
rows and over the rows of the same kind in both. The ratios are the benchmark's result;
the absolute figures hold for the machine and the load printed with them.
"""

from __future__ import annotations

import _common

_common.pin_threads()

import argparse  # noqa: E402
import contextlib  # noqa: E402
import io  # noqa: E402
import json  # noqa: E402
import os  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
#: Main before issue 23's work (the converged rows, the leak-free default's selection).
DEFAULT_BASELINE = "262f8e7"
STAGES = ("transient", "shooting", "measurement", "lyapunov", "sealed")
#: The study's outputs whose noise share is printed.
OUTPUTS = ("handle_acc_hw_rms_m_s2", "cutting_force_peak_n", "handle_acc_rms_m_s2",
           "bit_acc_rms_m_s2", "p_uc_max_pa")
#: Kinds of row: the labels of each.
KINDS = {"periodic": ("periodic",), "without a period": ("chaotic", "quasi_periodic",
                                                          "aperiodic", "unstable",
                                                          "not_converged"),
         "neutral (sealed selection)": ("neutral",)}
STUDY_RUNS = 10_000
#: What the issue asks of a row (worker time, a quiet machine): periodic rows no slower
#: than before the converged rows; rows without a period 3x faster than the baseline.
PERIODIC_TARGET_MS = 41.0
WITHOUT_PERIOD_TARGET = 3.0
ALL_ROWS_TARGET = 2.2

#: Run in a worker of either version: one point, its labels, time, stage counts and
#: the kernel time by stage.
WORKER = r"""
import json, sys, time
import hammerstudy as hs
from hammerstudy.sim import integrate
kernel = {}
real = integrate.Integrator._integrate
def timed(self, y0, record, stage, revolutions, model=None):
    start = time.perf_counter()
    try:
        return real(self, y0, record, stage, revolutions, model)
    finally:
        kernel[stage] = kernel.get(stage, 0.0) + time.perf_counter() - start
integrate.Integrator._integrate = timed
try:  # the study file's own overrides, as this version's study runs its rows
    from hammerstudy.app.compose import config_dirs
    from hammerstudy.study.study_file import load_study_file
    study = list(load_study_file("design_sensitivity", config_dirs()).overrides)
except Exception:
    study = []
case = hs.default_case([*study, *json.loads(sys.argv[1])])
try:  # compile (or load the cache) before anything is timed
    hs.simulate_case(case)
except Exception:  # a first call that compiles on a loaded machine may hit sim.max_wall_s
    pass
print(json.dumps(study), flush=True)
outputs = json.loads(sys.argv[2])
for line in sys.stdin:
    values = json.loads(line)
    kernel.clear()
    start = time.perf_counter()
    try:
        r = hs.simulate_case(case.with_values(values))
        m = r.metrics
        out = {"orbit": r.orbit, "regime": r.regime, "wall_s": time.perf_counter() - start,
               "stats": r.stats, "kernel_s": dict(kernel),
               "metrics": {k: m.get(k, float("nan")) for k in outputs},
               "ci95": {k: m.get(k + "_ci95", float("nan")) for k in outputs}}
    except Exception as error:
        out = {"orbit": "failed", "regime": "", "wall_s": time.perf_counter() - start,
               "stats": {}, "kernel_s": dict(kernel), "error": str(error)[:200]}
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


def _worker(path: Path, overrides: list[str]) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(path), OMP_NUM_THREADS="1",
               OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1")
    return subprocess.Popen([sys.executable, "-c", WORKER, json.dumps(overrides),
                             json.dumps(OUTPUTS)], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, text=True, env=env, cwd=path)


def run_points(paths: dict[str, Path], overrides: dict[str, list[str]], points: list[dict],
               jobs: int) -> dict[str, list]:
    """Every point through every version, ``jobs`` workers per version, interleaved."""
    out: dict[str, list] = {name: [None] * len(points) for name in paths}
    workers = {name: [_worker(path, overrides[name]) for _ in range(jobs)]
               for name, path in paths.items()}
    for name, group in workers.items():  # each worker's first line: its study overrides
        study = {line for line in (worker.stdout.readline() for worker in group)}
        print(f"{name}: the study file's overrides {' '.join(json.loads(study.pop())) or 'none'}")
    try:
        for start in range(0, len(points), jobs):
            chunk = list(enumerate(points[start:start + jobs], start))
            # the versions take turns, each on its own workers, which goes first
            # alternating from chunk to chunk
            order = list(paths) if (start // jobs) % 2 == 0 else list(paths)[::-1]
            for name in order:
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


def _split(group: list[dict]) -> list[float]:
    """Mean worker ms per row: kernel time by stage, then the rest."""
    kernel = [1e3 * np.mean([r["kernel_s"].get(s, 0.0) for r in group]) for s in STAGES]
    wall = 1e3 * np.mean([r["wall_s"] for r in group])
    return [wall, *kernel, wall - sum(kernel)]


def _row(name: str, group: list[dict], total_s: float) -> list[str]:
    wall, *split = _split(group)
    revs = [np.mean([r["stats"].get(f"{s}_revs", 0.0) for r in group]) for s in STAGES]
    rhs = np.mean([sum(v for k, v in r["stats"].items() if k.endswith("_rhs_calls"))
                   for r in group])
    share = 100 * sum(r["wall_s"] for r in group) / total_s
    return [name, str(len(group)), f"{wall:.1f}", f"{share:.1f}",
            " / ".join(f"{v:.1f}" for v in split), " / ".join(f"{v:.0f}" for v in revs),
            f"{rhs / 1e3:.0f}"]


def noise_shares(rows: list[dict]) -> dict[str, float]:
    """The noise share of each output over the rows (hammerstudy.report.noise)."""
    import pandas as pd

    from hammerstudy.report.noise import noise_share

    ok = [r for r in rows if r["orbit"] != "failed"]
    frame = pd.DataFrame({**{m: [r["metrics"][m] for r in ok] for m in OUTPUTS},
                          **{f"{m}_ci95": [r["ci95"][m] for r in ok] for m in OUTPUTS}})
    return {m: noise_share(frame, m).share for m in OUTPUTS}


def summarise(rows: list[dict], jobs: int) -> list[str]:
    total = sum(r["wall_s"] for r in rows)
    table = [_row(orbit, [r for r in rows if r["orbit"] == orbit], total)
             for orbit in sorted({r["orbit"] for r in rows})]
    table += [_row(f"[{kind}]", group, total) for kind, labels in KINDS.items()
              if (group := [r for r in rows if r["orbit"] in labels])]
    table.append(_row("[all rows]", rows, total))
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        _common.table(["orbit", "rows", "ms/row", "share %",
                       f"ms: {' / '.join(STAGES)} / rest",
                       f"revolutions ({' / '.join(STAGES)})", "kRHS/row"], table)
    lines = ["  " + line for line in printed.getvalue().splitlines()]
    lines.append(f"  a 10 000-run study on {jobs} workers: "
                 f"{STUDY_RUNS * total / len(rows) / jobs / 60:.1f} min (projected: "
                 f"10 000 x {1e3 * total / len(rows):.1f} ms / {jobs})")
    shares = noise_shares(rows)
    lines.append("  noise share over the sample: " + ", ".join(
        f"{m} {100 * v:.2f} %" for m, v in shares.items()))
    return lines


def _same_kind(results: dict[str, list], labels: tuple[str, ...]) -> list[int]:
    return [i for i in range(len(next(iter(results.values()))))
            if all(rows[i]["orbit"] in labels for rows in results.values())]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=160)
    parser.add_argument("--seed", type=int, default=11)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--baseline", default=DEFAULT_BASELINE,
                        help=f"git revision to compare with (default {DEFAULT_BASELINE}: "
                             "main before issue 23's work; '.': this checkout against "
                             "itself, the comparison's noise)")
    parser.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE",
                        help="overrides for this checkout's runs only (e.g. "
                             "sim.max_measure_s=1)")
    parser.add_argument("--smoke", action="store_true",
                        help="2 points (seed 0) on 1 worker per version, this checkout as "
                             "its own baseline: seconds, to check that the script runs")
    args = parser.parse_args()
    if args.smoke:  # seed 0's first two points: one periodic, one quasi-periodic row
        args.points, args.seed, args.jobs, args.baseline = 2, 0, 1, "."
    _common.check_revision(args.baseline)
    print("\n".join(_common.machine_lines()))
    points = sample_points(args.points, args.seed)
    with _common.baseline_worktree(args.baseline) as base:
        start = time.perf_counter()
        results = run_points({"baseline": base, "this checkout": ROOT},
                             {"baseline": [], "this checkout": list(args.set)}, points,
                             args.jobs)
        elapsed = time.perf_counter() - start
    print(f"{args.points} points of design_sensitivity (seed {args.seed}), {args.jobs} "
          f"workers per version, {elapsed:.0f} s; baseline {args.baseline}; this checkout"
          f"{' with ' + ' '.join(args.set) if args.set else ''}; load at end "
          f"{_common.load_average()}")
    walls = {}
    for name, rows in results.items():
        print(f"{name}:")
        print("\n".join(summarise(rows, args.jobs)))
        walls[name] = sum(r["wall_s"] for r in rows)
    ratio = walls["baseline"] / walls["this checkout"]
    lines = [f"all rows: {ratio:.2f}x faster (target >= {ALL_ROWS_TARGET}x: "
             f"{_common.verdict(ratio >= ALL_ROWS_TARGET)})"]
    for kind, labels in KINDS.items():
        both = _same_kind(results, labels)
        if not both:
            lines.append(f"{kind}: no row of this kind in both")
            continue
        ms = {name: 1e3 * np.mean([rows[i]["wall_s"] for i in both])
              for name, rows in results.items()}
        rhs = {name: np.mean([sum(v for k, v in rows[i]["stats"].items()
                                  if k.endswith("_rhs_calls")) for i in both])
               for name, rows in results.items()}
        line = (f"{kind}, the {len(both)} rows of that kind in both: "
                f"{ms['baseline']:.1f} -> {ms['this checkout']:.1f} ms per row, "
                f"{ms['baseline'] / ms['this checkout']:.2f}x faster, RHS calls "
                f"{rhs['baseline'] / rhs['this checkout']:.2f}x fewer")
        if labels == KINDS["periodic"]:
            line += (f" (target <= {PERIODIC_TARGET_MS:g} ms on a quiet machine: "
                     f"{_common.verdict(ms['this checkout'] <= PERIODIC_TARGET_MS)} at "
                     "this load)")
        elif labels == KINDS["without a period"]:
            speedup = ms["baseline"] / ms["this checkout"]
            line += (f" (target >= {WITHOUT_PERIOD_TARGET:g}x: "
                     f"{_common.verdict(speedup >= WITHOUT_PERIOD_TARGET)})")
        lines.append(line)
    print("ratios baseline / this checkout:\n  " + "\n  ".join(lines))


if __name__ == "__main__":
    main()
