"""Cost of the default steady-state method (shooting) over the design_sensitivity design.

    python benchmarks/bench_steady.py                    # 64 points, then a 1 408-run Sobol study
    python benchmarks/bench_steady.py --points 16 --sobol-n 0   # quick look, no Sobol study

1. A seeded random sample (``--points``, ``--seed``) of the factors of
   ``studies/design_sensitivity.yaml`` (``hammerstudy.study.robustness.
   random_rows``), applied to ``hs.default_case()`` with ``case.with_values(typed_row(
   case, row))`` and run on ``--jobs`` loky workers with ``hammerstudy.study.runner.
   run_design``, once with the default ``sim.steady=orbit`` and once with
   ``sim.steady=window`` (the old fixed window, ``sim.duration_s`` = 2 s) as the
   baseline; the points are run in rounds that alternate the two methods, so that a
   change of the machine's load hits both. Reported from ``result.stats``: simulated
   time, revolutions and RHS calls by stage (transient, shooting, measurement), by
   orbit label and by regime, and the wall time per run.
2. ``python -m hammerstudy study=sobol study.design=design_sensitivity study.n=N`` in a
   subprocess (N (9 + 2) runs; ``--sobol-n 0`` skips it), timed around the subprocess
   and scaled to 10 000 runs: an extrapolation, not a measurement of 10 000 runs.

The project's targets are printed beside the figures ("met" / "not met"), never
asserted.
"""

from __future__ import annotations

import _common

_common.pin_threads()

import argparse  # noqa: E402
import functools  # noqa: E402
import re  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from datetime import datetime  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

import hammerstudy as hs  # noqa: E402
from hammerstudy.study.robustness import random_rows  # noqa: E402
from hammerstudy.study.runner import run_design  # noqa: E402
from hammerstudy.study.study_file import design_factors, load_study_file  # noqa: E402

DESIGN = "design_sensitivity"
TARGET_SIMULATED_S = 0.6  # mean simulated time per run
TARGET_STUDY_S = 150.0  # a 10 000-run Sobol study on the 2 cores
STUDY_RUNS = 10_000
STAGES = ("transient", "shooting", "measurement")
METHODS = {"orbit": {}, "window": {"sim.steady": "window"}}


def evaluate(index: int, row: dict, *, case, settings: dict) -> dict:
    """One point in a worker: labels, ``result.stats`` and the wall time of the run."""
    from hammerstudy.sim.run import simulate_case
    from hammerstudy.study.study_file import typed_row

    start = time.perf_counter()
    result = simulate_case(case.with_values({**typed_row(case, row), **settings}))
    wall = time.perf_counter() - start
    return {"regime": result.regime, "orbit": result.orbit, "period": result.period_revs,
            "wall_s": wall, **{f"stat.{k}": float(v) for k, v in result.stats.items()}}


def run_points(case, rows: list[dict], jobs: int, rounds: int) -> tuple[dict, dict]:
    """Both methods over ``rows`` in alternating rounds: ``({method: frame}, {method:
    elapsed s})``."""
    warm = functools.partial(evaluate, case=case, settings={})
    run_design(rows[: 2 * jobs], warm, n_jobs=jobs, batch_size=1, progress=False)
    records = {m: [] for m in METHODS}
    elapsed = dict.fromkeys(METHODS, 0.0)
    chunks = np.array_split(np.arange(len(rows)), rounds)
    for chunk in chunks:
        for method, settings in METHODS.items():
            fn = functools.partial(evaluate, case=case, settings=settings)
            start = time.perf_counter()
            out = run_design([rows[i] for i in chunk], fn, n_jobs=jobs, progress=False,
                             sample_indices=[int(i) for i in chunk])
            elapsed[method] += time.perf_counter() - start
            records[method] += out
    frames = {m: pd.DataFrame(r).sort_values("sample_index").reset_index(drop=True)
              for m, r in records.items()}
    return frames, elapsed


def column(frame: pd.DataFrame, name: str) -> pd.Series:
    """A stats column, 0 where a run has no such stage."""
    return frame[name].fillna(0.0) if name in frame else pd.Series(0.0, index=frame.index)


def label(row) -> str:
    return f"periodic k={int(row['period'])}" if row["orbit"] == "periodic" else row["orbit"]


def breakdown(frame: pd.DataFrame, by: str, title: str) -> None:
    """Means of the stats per group of ``by`` (and over all runs)."""
    ok = frame[frame["status"] == "ok"].copy()
    if ok.empty:
        print(f"{title}: no successful run")
        return
    for stage in STAGES:
        for kind in ("revs", "rhs_calls"):
            ok[f"stat.{stage}_{kind}"] = column(ok, f"stat.{stage}_{kind}")
    ok["rhs"] = sum(ok[f"stat.{s}_rhs_calls"] for s in STAGES)
    groups = [(str(k), g) for k, g in ok.groupby(by, sort=True)] + [("all", ok)]
    rows = []
    for name, g in groups:
        rows.append([name, f"{len(g)}", f"{g['stat.simulated_s'].mean():.3f}",
                     *(f"{g[f'stat.{s}_revs'].mean():.1f}" for s in STAGES),
                     *(f"{g[f'stat.{s}_rhs_calls'].mean() / 1e3:.1f}" for s in STAGES),
                     f"{g['rhs'].mean() / 1e3:.1f}", f"{g['wall_s'].mean() * 1e3:.1f}"])
    print(title)
    _common.table([by, "runs", "simulated s", "trans. revs", "shoot. revs", "meas. revs",
                   "trans. kRHS", "shoot. kRHS", "meas. kRHS", "kRHS", "wall ms"], rows)


def sobol_study(n: int, jobs: int) -> dict:
    """``python -m hammerstudy study=sobol ...`` in a temporary directory, timed."""
    with tempfile.TemporaryDirectory(prefix="bench-steady-") as tmp:
        name = f"bench-steady-n{n}"
        command = [sys.executable, "-m", "hammerstudy", "study=sobol", f"study.design={DESIGN}",
                   f"study.n={n}", f"study.n_jobs={jobs}", f"study.name={name}",
                   f"study.store_dir={tmp}/store", "study.progress=false", "study.impute=mean",
                   f"hydra.run.dir={tmp}/hydra"]
        start = time.perf_counter()
        done = subprocess.run(command, cwd=tmp, capture_output=True, text=True)
        wall = time.perf_counter() - start
        if done.returncode != 0:
            raise RuntimeError(f"{' '.join(command)} failed:\n{done.stderr[-2000:]}")
        frame = pd.read_parquet(Path(tmp) / "store" / name / "results.parquet")
    # the design phase, from the log's timestamps: from "N runs of" to "rows stored"
    stamps = {}
    for line in (done.stdout + done.stderr).splitlines():
        m = re.match(r"\[(\d{4}-\d\d-\d\d \d\d:\d\d:\d\d,\d{3})\].*study \S+: (.*)", line)
        if m:
            key = "start" if " runs of " in m[2] else "end" if "rows stored" in m[2] else None
            if key:
                stamps[key] = datetime.strptime(m[1], "%Y-%m-%d %H:%M:%S,%f")
    design = (stamps["end"] - stamps["start"]).total_seconds() if len(stamps) == 2 else None
    return {"command": " ".join(["python", *command[1:]]), "wall": wall, "design": design,
            "frame": frame}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=64, help="random design points (64)")
    parser.add_argument("--seed", type=int, default=8, help="seed of the sample (8)")
    parser.add_argument("--jobs", type=int, default=2, help="worker processes (2)")
    parser.add_argument("--rounds", type=int, default=4,
                        help="rounds alternating the two methods (4)")
    parser.add_argument("--sobol-n", type=int, default=128,
                        help="Saltelli base samples of the timed study (128: 1 408 runs; 0 skips)")
    args = parser.parse_args()
    print(f"hammerstudy steady-state benchmark: {args.points} random points of {DESIGN} "
          f"(seed {args.seed}), {args.jobs} workers")
    for line in _common.machine_lines():
        print("  " + line)

    study_file = load_study_file(DESIGN)
    case = hs.default_case(list(study_file.overrides))
    factors = design_factors(study_file, case)
    rows = random_rows(factors, args.points, args.seed)
    s = case.settings
    print(f"  orbit: sim.transient_s={s.transient_s:g}, max_period_revs={s.max_period_revs}, "
          f"orbit_tolerance={s.orbit_tolerance:g}, max_settle_s={s.max_settle_s:g}, "
          f"measure_s={s.measure_s:g} (fallback window); window: duration_s={s.duration_s:g}, "
          f"measure_s={s.measure_s:g}; starts {list(s.starts)}\n")
    frames, elapsed = run_points(case, rows, args.jobs, min(args.rounds, args.points))
    orbit, window = frames["orbit"], frames["window"]
    orbit["label"] = [label(r) for _, r in orbit.iterrows()]
    for method, frame in frames.items():
        failed = frame[frame["status"] != "ok"]
        if len(failed):
            kinds = failed["kind"].value_counts().to_dict()
            print(f"{method}: {len(failed)} of {len(frame)} runs failed {kinds}: "
                  f"{failed['error'].iloc[0]}")
    breakdown(orbit, "label", "sim.steady=orbit (default), by orbit label: means per run "
              "(kRHS = thousands of RHS calls; wall ms in the worker)")
    print()
    breakdown(orbit, "regime", "sim.steady=orbit, by regime")
    print()
    breakdown(window, "regime", f"sim.steady=window (baseline, {s.duration_s:g} s), by regime")

    ok = (orbit["status"] == "ok") & (window["status"] == "ok")
    o, w = orbit[ok], window[ok]
    rhs = {name: sum(column(f, f"stat.{st}_rhs_calls") for st in STAGES).mean()
           for name, f in (("orbit", o), ("window", w))}
    mean_sim = o["stat.simulated_s"].mean()
    print(f"\nOrbit against window over the {int(ok.sum())} points where both succeeded "
          "(window / orbit; > 1: the orbit method is cheaper)")
    _common.table(["figure", "orbit", "window", "ratio"], [
        ["simulated time per run [s]", f"{mean_sim:.3f}",
         f"{w['stat.simulated_s'].mean():.3f}", f"{w['stat.simulated_s'].mean() / mean_sim:.2f}"],
        ["RHS calls per run [k]", f"{rhs['orbit'] / 1e3:.1f}", f"{rhs['window'] / 1e3:.1f}",
         f"{rhs['window'] / rhs['orbit']:.2f}"],
        ["wall per run in the worker [ms]", f"{o['wall_s'].mean() * 1e3:.1f}",
         f"{w['wall_s'].mean() * 1e3:.1f}", f"{w['wall_s'].mean() / o['wall_s'].mean():.2f}"],
        [f"elapsed / runs on {args.jobs} workers [ms]",
         f"{elapsed['orbit'] / len(orbit) * 1e3:.1f}",
         f"{elapsed['window'] / len(window) * 1e3:.1f}",
         f"{elapsed['window'] / elapsed['orbit']:.2f}"],
    ])
    same = (o["regime"].to_numpy() == w["regime"].to_numpy()).sum()
    print(f"  regime labels equal for {same} of {int(ok.sum())} points; orbit regime (rows) "
          "against window regime (columns):")
    cross = pd.crosstab(o["regime"].rename("orbit"), w["regime"].rename("window"))
    print("    " + cross.to_string().replace("\n", "\n    "))
    # the shortest transient the orbit method can run: detection needs DETECTION_WINDOW +
    # max_period_revs sections, integrated in stretches of STRETCH_REVOLUTIONS
    from hammerstudy.sim import orbit as orbit_module

    stretch = orbit_module.STRETCH_REVOLUTIONS
    floor = stretch * -(-(orbit_module.DETECTION_WINDOW + s.max_period_revs) // stretch)
    floor_s = floor * np.mean([60.0 / r["tool.speed_bpm"] for r in rows])
    print(f"  transient revolutions: fewest {o['stat.transient_revs'].min():.0f}, mean "
          f"{o['stat.transient_revs'].mean():.1f}; the detection cannot start before {floor} "
          f"revolutions (DETECTION_WINDOW {orbit_module.DETECTION_WINDOW} + max_period_revs "
          f"{s.max_period_revs} sections, in stretches of {stretch}), {floor_s:.3f} s simulated "
          "on average over these points, whatever sim.transient_s says")

    print(f"\nTargets (reported, not asserted)\n  mean simulated time per run <= "
          f"{TARGET_SIMULATED_S:g} s: {mean_sim:.3f} s over the {int(ok.sum())} random points "
          f"(measured) -> {_common.verdict(mean_sim <= TARGET_SIMULATED_S)}")
    if args.sobol_n > 0:
        study = sobol_study(args.sobol_n, args.jobs)
        f = study["frame"]
        runs = len(f)
        linear = study["wall"] * STUDY_RUNS / runs
        sim_mean = f["stat.simulated_s"].mean()
        print(f"  Sobol study, measured: `{study['command']}`")
        print(f"    {runs} runs ({(f['status'] == 'failed').sum()} failed) in "
              f"{study['wall']:.1f} s wall (the whole subprocess: start-up, design, collect, "
              "analysis, report)" + (f"; design phase from the log {study['design']:.1f} s"
                                     if study["design"] else ""))
        print(f"    mean simulated time per run over its rows {sim_mean:.3f} s -> "
              f"{_common.verdict(sim_mean <= TARGET_SIMULATED_S)}; orbits "
              f"{f['orbit'].value_counts().to_dict()}")
        print(f"  10 000-run Sobol study <= {TARGET_STUDY_S / 60:g} min: EXTRAPOLATED "
              f"from the {runs}-run study, the whole wall time x {STUDY_RUNS}/{runs}: "
              f"{linear:.0f} s = {linear / 60:.2f} min -> "
              f"{_common.verdict(linear <= TARGET_STUDY_S)}")
        if study["design"]:
            fixed = study["wall"] - study["design"]
            affine = fixed + study["design"] * STUDY_RUNS / runs
            print(f"    (scaling the design phase only and keeping the other {fixed:.1f} s "
                  f"fixed: {affine:.0f} s = {affine / 60:.2f} min)")
    print(f"load average (1, 5, 15 min) at end: {_common.load_average()}")


if __name__ == "__main__":
    main()
