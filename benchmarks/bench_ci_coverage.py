"""Do a chaotic row's confidence intervals cover the mean of a run ten times longer?

    python benchmarks/bench_ci_coverage.py                 # 160 points of design_sensitivity
    python benchmarks/bench_ci_coverage.py --points 400 --factor 10
    python benchmarks/bench_ci_coverage.py --smoke         # seconds: 4 points, 2x longer

A motion without a stable period is measured as long-run means with 95 % confidence
half-widths (``<metric>_ci95``, batch means; docs/model.md, "Measuring a motion"). If
the half-widths are honest, the mean of a much longer run of the same motion lies
inside them at about the nominal rate. This measures that rate on real rows, not on a
synthetic series:

1. ``--points`` seeded random points of ``design_sensitivity``
   (:func:`hammerstudy.study.robustness.random_rows`) run at the defaults; the rows
   whose orbit is ``chaotic``, ``quasi_periodic`` or ``aperiodic`` (the study file sets
   ``sim.lyapunov=false``) are kept;
2. each kept row runs again with ``sim.max_measure_s`` ``--factor`` times the default
   and ``sim.mean_tolerance`` so small that it measures the whole span (the same start
   and transient, so the same motion);
3. for every averaged metric, the row's interval covers when
   ``|mean - long mean| <= ci95`` (the long run's own error is ``1/sqrt(factor)`` of the
   short one's, so the expected rate is a little under 95 %: 93.8 % at a factor of 10
   for normal errors); printed per metric and over all, with a Wilson interval, and
   the rows that a longer run moved to another attractor (labels differ) apart.

Nothing is asserted.
"""

from __future__ import annotations

import _common

_common.pin_threads()

import argparse  # noqa: E402
import math  # noqa: E402
import time  # noqa: E402

#: Averaged metrics whose intervals are checked.
METRICS = ("handle_acc_hw_rms_m_s2", "handle_acc_rms_m_s2", "bit_acc_rms_m_s2",
           "p_uc_max_pa", "cutting_force_peak_n", "blow_energy_j", "impact_power_w")


def run_point(overrides: list[str]) -> dict:
    """Module level, so that it pickles for the workers."""
    import hammerstudy as hs

    try:
        result = hs.simulate(overrides)
    except (RuntimeError, ValueError) as error:
        return {"error": str(error).splitlines()[0]}
    out = {"orbit": result.orbit, "regime": result.regime,
           "borderline": result.orbit_borderline}
    for metric in METRICS:
        out[metric] = result.metrics[metric]
        out[f"{metric}_ci95"] = result.metrics.get(f"{metric}_ci95", 0.0)
    return out


def wilson(k: int, n: int) -> tuple[float, float]:
    if n == 0:
        return math.nan, math.nan
    z = 1.959963984540054
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return centre - half, centre + half


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=160)
    parser.add_argument("--factor", type=float, default=10.0,
                        help="how many times longer the reference run measures")
    parser.add_argument("--seed", type=int, default=22)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--smoke", action="store_true",
                        help="4 points, factor 2, in this process (no workers): seconds")
    args = parser.parse_args()
    if args.smoke:
        args.points, args.factor, args.jobs = 4, 2.0, 1

    from joblib import Parallel, delayed

    import hammerstudy as hs
    from hammerstudy.study.robustness import random_rows
    from hammerstudy.study.study_file import design_factors, load_study_file

    print("\n".join(_common.machine_lines()))
    case = hs.default_case()
    study_file = load_study_file("design_sensitivity")
    rows = random_rows(design_factors(study_file, case), args.points, args.seed)
    points = [[*study_file.overrides, *(f"{k}={v!r}" for k, v in row.items())]
              for row in rows]
    t0 = time.perf_counter()
    first = Parallel(n_jobs=args.jobs)(delayed(run_point)(p) for p in points)
    kept = [(p, r) for p, r in zip(points, first, strict=True)
            if r.get("orbit") in ("chaotic", "quasi_periodic", "aperiodic")]
    longer = f"sim.max_measure_s={case.settings.max_measure_s * args.factor:g}"
    second = Parallel(n_jobs=args.jobs)(
        delayed(run_point)([*p, longer, "sim.mean_tolerance=1e-6"]) for p, _ in kept)
    print(f"{len(points)} points, {len(kept)} without a period; the reference measures "
          f"{args.factor:g} x {case.settings.max_measure_s:g} s; "
          f"{time.perf_counter() - t0:.0f} s of wall time\n")
    same = [(r, s) for (_, r), s in zip(kept, second, strict=True)
            if "error" not in s and s["orbit"] == r["orbit"]]
    moved = len(kept) - len(same)
    rows_out, total_k, total_n = [], 0, 0
    for metric in METRICS:
        covered = [abs(r[metric] - s[metric]) <= r[f"{metric}_ci95"] for r, s in same
                   if math.isfinite(r[f"{metric}_ci95"])]
        k, n = sum(covered), len(covered)
        total_k, total_n = total_k + k, total_n + n
        low, high = wilson(k, n)
        rows_out.append([metric, str(n), f"{100 * k / n:.1f} %" if n else "-",
                         f"[{100 * low:.1f}, {100 * high:.1f}] %" if n else "-"])
    low, high = wilson(total_k, total_n)
    rows_out.append(["all metrics", str(total_n),
                     f"{100 * total_k / total_n:.1f} %" if total_n else "-",
                     f"[{100 * low:.1f}, {100 * high:.1f}] %" if total_n else "-"])
    _common.table(["metric", "rows", "covered", "95 % Wilson interval"], rows_out)
    expected = 100 * math.erf(1.959963984540054 / math.sqrt(1 + 1 / args.factor) /
                              math.sqrt(2))
    print(f"\nexpected for honest normal intervals: {expected:.1f} %; rows whose longer run "
          f"changed the orbit label (another attractor or label, left out): {moved}")
    print(f"load average at end: {_common.load_average()}")


if __name__ == "__main__":
    main()
