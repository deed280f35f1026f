"""Solver benchmark: hammerstudy's compiled DOPRI5 against SciPy and fixed-step RK4.

    python benchmarks/bench_solver.py                 # about a minute
    python benchmarks/bench_solver.py --repeats 11 --scipy-rtol 1e-7

Everything runs in one process, one thing after another, on the nominal configuration
with the fixed window ``sim.steady=window sim.duration_s=1.0 sim.measure_s=0.5`` (30
whole crank revolutions from the static start, metrics over the last 15), so that
every solver integrates the same span:

1. **ours**: the whole ``hs.simulate(overrides)`` call, composition to metrics (median
   of ``--repeats`` warm calls), split into its stages by timing wrappers;
2. **solve_ivp RK45 and LSODA** on the same right-hand side in pure Python
   (``rhs.py_func``, with the kernel's helpers swapped for their ``py_func``), the same
   initial state, parameters, error norm, first and largest step. solve_ivp cannot keep
   our modes (which contacts are closed, whether the bushing is seated or holds the
   bolt): every evaluation takes the mode from the signs of the switching functions at
   its own state, as ``integrate_rk4`` does. The states on our sampling grid come from
   the dense output, and the metrics from the same ``measure``;
3. **fixed-step RK4** through ``hs.simulate(... solver=rk4)``;
4. **a converged reference**: ours at ``sim.rtol=1e-10``.

Reported: wall and integration time, ratios to ours, RHS calls, µs per RHS call, the
metrics and their differences, and the split of our call. Nothing is asserted.
"""

from __future__ import annotations

import _common

_common.pin_threads()

import argparse  # noqa: E402
import contextlib  # noqa: E402
import math  # noqa: E402
import time  # noqa: E402
from collections import defaultdict  # noqa: E402

import numba  # noqa: E402
import numpy as np  # noqa: E402
from scipy.integrate import solve_ivp  # noqa: E402
from scipy.optimize import brentq  # noqa: E402

import hammerstudy as hs  # noqa: E402
from hammerstudy.app import build as build_module  # noqa: E402
from hammerstudy.kernel import hammer as kernel  # noqa: E402
from hammerstudy.kernel.hammer import A, Counter, Peak, S, Switch  # noqa: E402
from hammerstudy.kernel.pack import new_record  # noqa: E402
from hammerstudy.sim import integrate as integrate_module  # noqa: E402
from hammerstudy.sim import run as run_module  # noqa: E402
from hammerstudy.sim.integrate import INITIAL_STEP_S, Integrator  # noqa: E402
from hammerstudy.sim.measure import SEGMENT_METRICS, measure  # noqa: E402

WINDOW = ["sim.steady=window", "sim.duration_s=1.0", "sim.measure_s=0.5"]
CONVERGED_RTOL = 1e-10
TARGET_CALL_S, TARGET_SPEEDUP, TARGET_DIFF_PERCENT = 0.05, 45.0, 0.5
#: Physical metrics compared between solvers (relative difference); counts must agree.
COMPARED = ("p_uc_max_pa", "p_uc_min_pa", "blow_frequency_hz", "cycle_frequency_hz",
            "bit_acc_peak_down_m_s2", "bit_acc_peak_up_m_s2", "bit_acc_rms_m_s2",
            "handle_acc_rms_m_s2", "handle_acc_hw_rms_m_s2", "handle_acc_peak_down_m_s2",
            "handle_acc_peak_up_m_s2", "cutting_force_peak_n", "orifice_open_max",
            "blow_energy_j", "impact_power_w", "chamber_air_mass_mg",
            *SEGMENT_METRICS.values())
COUNTS = ("striker_bolt_impacts_per_rev", "striker_bolt_contacts_per_rev",
          "bolt_body_impacts_per_rev")
DIAGNOSTICS = ("cycle_repeat_error", "cycle_drift")
GAPS = (Switch.STRIKER_BOLT_GAP, Switch.BOLT_BIT_GAP, Switch.BOLT_BODY_GAP)
ONSET_COUNTERS = (Counter.STRIKER_BOLT_ONSETS, Counter.BOLT_BIT_ONSETS,
                  Counter.BOLT_BODY_ONSETS)


# ------------------------------------------------------------------ ours, timed by stage
#: (module, global name, stage) wrapped while ``hs.simulate`` runs.
STAGES = [
    (build_module, "compose_checked", "configuration composition (compose, twice)"),
    (build_module, "build_case", "case building (validation, dataclasses)"),
    (build_module, "simulate_case", "simulate_case"),
    (run_module, "static_initial_state", "static initial state"),
    (integrate_module, "pack_model", "model packing"),
    (integrate_module, "integrate_dopri5", "integration"),
    (integrate_module, "integrate_rk4", "integration"),
    (run_module, "measure", "metrics (measure, exposure)"),
    (run_module, "exposure_metrics", "metrics (measure, exposure)"),
]
STAGES_SHOWN = (STAGES[0][2], STAGES[1][2])


@contextlib.contextmanager
def stage_timer(seconds: dict, last_record: list):
    """Wrap the :data:`STAGES` with timers adding to ``seconds``; keeps the integrators'
    last ``Record`` in ``last_record``."""
    originals = [(m, name, getattr(m, name)) for m, name, _ in STAGES]

    def wrap(function, stage):
        def timed(*args, **kwargs):
            start = time.perf_counter()
            try:
                return function(*args, **kwargs)
            finally:
                seconds[stage] += time.perf_counter() - start
                if stage == "integration":
                    last_record[:] = [args[-1]]
        return timed

    try:
        for (module, name, stage), (_, _, function) in zip(STAGES, originals, strict=True):
            setattr(module, name, wrap(function, stage))
        yield
    finally:
        for module, name, function in originals:
            setattr(module, name, function)


def time_simulate(overrides: list[str], repeats: int) -> dict:
    """Warm ``hs.simulate(overrides)`` calls, each with its stages timed; the split is
    that of the median call. Only the counters of each call are kept: with the earlier
    calls' results (~25 MB of records each) kept alive, later calls ran ~60 % slower."""
    totals, splits, counters, result = [], [], [], None
    for _ in range(repeats):
        seconds, record = defaultdict(float), []
        result = None  # let the previous call's arrays be reused
        with stage_timer(seconds, record):
            start = time.perf_counter()
            result = hs.simulate(overrides)
            totals.append(time.perf_counter() - start)
        splits.append(seconds)
        counters.append(record.pop().counters.copy())
    median = sorted(range(repeats), key=totals.__getitem__)[repeats // 2]
    return {"totals": totals, "median": totals[median], "split": splits[median],
            "integration": splits[median]["integration"], "result": result,
            "counters": counters[median],
            "calls": float(counters[median][Counter.RHS_CALLS])}


# ------------------------------------------------------------------ the SciPy baselines
@contextlib.contextmanager
def pure_python_kernel():
    """Swap the kernel's compiled helpers for their Python functions, so that
    ``rhs.py_func`` and ``switches.py_func`` run no compiled code."""
    names = ("orifice_open_fraction", "nozzle_mass_flux")
    saved = {name: getattr(kernel, name) for name in names}
    try:
        for name in names:
            setattr(kernel, name, saved[name].py_func)
        for function in (kernel.rhs.py_func, kernel.switches.py_func):
            left = [n for n in function.__code__.co_names
                    if isinstance(getattr(kernel, n, None), numba.core.dispatcher.Dispatcher)]
            if left:
                raise RuntimeError(f"{function.__name__} still calls compiled {left}")
        yield
    finally:
        for name, function in saved.items():
            setattr(kernel, name, function)


class PythonRHS:
    """``f(t, y)`` for solve_ivp: the mode from the switching functions' signs at ``y``,
    then the kernel's right-hand side (pure Python); counts calls."""

    def __init__(self, model, n_states: int) -> None:
        self.model = model
        self.sw = np.empty(int(Switch.COUNT))
        self.mode = np.empty(int(Switch.COUNT))
        self.dy = np.empty(n_states)
        self.aux = np.empty(int(A.SIZE))
        self.work = np.empty(max(model.hand_inverse_mass.shape[0], 1))
        self.calls = 0

    def evaluate(self, t, y):
        p, minv, k, c = self.model
        kernel.switches.py_func(y, p, self.sw)
        np.greater(self.sw, 0.0, out=self.mode, casting="unsafe")
        kernel.rhs.py_func(t, y, p, minv, k, c, self.mode, self.dy, self.aux, self.work)

    def __call__(self, t, y):
        self.calls += 1
        self.evaluate(t, y)
        return self.dy.copy()  # solve_ivp keeps the arrays it is given


class Problem:
    """The window of ``overrides`` exactly as ``sim.run._window`` builds it."""

    def __init__(self, overrides: list[str]) -> None:
        self.case = case = hs.default_case(overrides)
        s = case.settings
        if s.record != "measured" or s.starts[0] != "static":
            raise ValueError("the baseline reproduces sim.record=measured from a static start")
        static, handle_reference = run_module.static_initial_state(case.tool, case.workpiece,
                                                                   case.hand)
        self.integrator = Integrator(case.tool, case.workpiece, case.hand, s,
                                     handle_reference_m=handle_reference)
        self.y0 = static.state
        self.T = T = self.integrator.revolution_s
        self.total = max(int(math.floor(s.duration_s / T + 1e-9)), 2)
        self.measured = min(max(int(round(s.measure_s / T)), 1), self.total - 1)
        self.per_rev = self.integrator.per_rev
        self.t0, self.t_end = (self.total - self.measured) * T, self.total * T
        self.dt = T / self.per_rev
        self.times = self.t0 + self.dt * np.arange(self.measured * self.per_rev + 1)


def run_scipy(problem: Problem, method: str, rtol: float) -> dict:
    """solve_ivp over the window, the sampling pass of ours, and ``measure``."""
    integ, model = problem.integrator, problem.integrator.model
    ns = problem.y0.size
    f = PythonRHS(model, ns)
    with pure_python_kernel():
        start = time.perf_counter()
        sol = solve_ivp(f, (0.0, problem.t_end), problem.y0.copy(), method=method,
                        dense_output=True, atol=rtol * integ.scale,
                        rtol=np.maximum(rtol * integ.rel, 100 * np.finfo(float).eps),
                        max_step=problem.case.settings.max_step_s, first_step=INITIAL_STEP_S)
        if sol.status != 0:
            raise RuntimeError(f"solve_ivp {method}: {sol.message}")
        states = sol.sol(problem.times)
        integration = time.perf_counter() - start
        calls = f.calls

        # the sampling pass: derivatives and aux at every sample; the extremes over the
        # samples and the step ends in the window (as the integrators track them);
        # contact onsets located on the dense output where a gap changes sign
        start = time.perf_counter()
        n = problem.times.size
        rec = new_record(ns, first_sample_s=problem.t0, sample_step_s=problem.dt, samples=n,
                         count_from_s=problem.t0, max_onsets=64 * problem.measured + 64)
        gaps = np.empty((len(GAPS), n))
        for j, t in enumerate(problem.times):
            f.evaluate(t, states[:, j])
            rec.states[:, j], rec.derivatives[:, j], rec.aux[:, j] = states[:, j], f.dy, f.aux
            gaps[:, j] = f.sw[list(GAPS)]
        ends = np.flatnonzero(sol.t > problem.t0)
        end_dy, end_aux = np.empty((ns, ends.size)), np.empty((int(A.SIZE), ends.size))
        for col, i in enumerate(ends):
            f.evaluate(sol.t[i], sol.y[:, i])
            end_dy[:, col], end_aux[:, col] = f.dy, f.aux
        dy = np.hstack([rec.derivatives, end_dy])
        cutting = np.hstack([rec.aux, end_aux])[A.F_CUTTING]
        rec.peaks[0, [Peak.BIT_ACC_MAX, Peak.BIT_ACC_MIN]] = dy[S.V_BIT].max(), dy[S.V_BIT].min()
        rec.peaks[0, [Peak.BODY_ACC_MAX, Peak.BODY_ACC_MIN]] = (dy[S.V_BODY].max(),
                                                             dy[S.V_BODY].min())
        rec.peaks[0, Peak.CUTTING_MAX] = cutting.max()
        for row, (k, counter) in enumerate(zip(GAPS, ONSET_COUNTERS, strict=True)):
            for j in np.flatnonzero((gaps[row, :-1] <= 0.0) & (gaps[row, 1:] > 0.0)):
                def gap(t, k=k):
                    kernel.switches.py_func(sol.sol(t), model.parameters, f.sw)
                    return f.sw[k]
                t_on = brentq(gap, problem.times[j], problem.times[j + 1], xtol=1e-13)
                if k == Switch.STRIKER_BOLT_GAP:
                    m = int(rec.counters[counter])
                    rec.onset_times[m] = t_on
                    rec.onset_velocities[m] = sol.sol(t_on)[S.V_STRIKER]
                rec.counters[counter] += 1
        sampling = time.perf_counter() - start

    start = time.perf_counter()
    metrics, regime = measure(rec, revolutions=problem.measured, per_rev=problem.per_rev,
                              revolution_s=problem.T, hand=problem.case.hand,
                              striker_mass_kg=problem.case.tool.mass_striker_kg,
                              chamber_area_m2=problem.case.tool.upper_chamber_area_m2)
    reduction = time.perf_counter() - start
    return {"integration": integration, "wall": integration + sampling + reduction,
            "calls": float(calls), "njev": int(sol.njev), "metrics": metrics,
            "regime": regime, "states": rec.states[:, :-1].T}


# ------------------------------------------------------------------ one RHS call
@numba.njit
def _compiled_calls(times, states, p, minv, k, c, repeats):
    ns = states.shape[1]
    dy, aux = np.empty(ns), np.empty(kernel.AUX_SIZE)
    work = np.empty(max(minv.shape[0], 1))
    sw, mode = np.empty(kernel.N_SWITCHES), np.empty(kernel.N_SWITCHES)
    checksum = 0.0
    for _ in range(repeats):
        for j in range(states.shape[0]):
            kernel.switches(states[j], p, sw)
            for i in range(sw.shape[0]):
                mode[i] = 1.0 if sw[i] > 0.0 else 0.0
            kernel.rhs(times[j], states[j], p, minv, k, c, mode, dy, aux, work)
            checksum += dy[7]
    return checksum


def rhs_microseconds(problem: Problem, states: np.ndarray) -> tuple[float, float]:
    """One RHS call with the mode from the signs [µs], compiled and pure Python (the
    solve_ivp wrapper included), over the states of our measured window."""
    states = np.ascontiguousarray(states)
    times = problem.times[: states.shape[0]]
    args = (times, states, *problem.integrator.model)
    _compiled_calls(*args, 1)
    start = time.perf_counter()
    _compiled_calls(*args, 20)
    compiled = (time.perf_counter() - start) / (20 * states.shape[0]) * 1e6
    f = PythonRHS(problem.integrator.model, states.shape[1])
    subset = range(0, states.shape[0], max(states.shape[0] // 5000, 1))
    with pure_python_kernel():
        start = time.perf_counter()
        for j in subset:
            f(times[j], states[j])
        python = (time.perf_counter() - start) / len(subset) * 1e6
    return compiled, python


# ------------------------------------------------------------------ output
def difference(value: float, reference: float) -> float:
    """Relative difference [%]."""
    if reference == 0.0:
        return 0.0 if value == 0.0 else math.inf
    return abs(value / reference - 1.0) * 100.0


def largest(metrics: dict, reference: dict) -> tuple[float, str]:
    return max((difference(metrics[m], reference[m]), m) for m in COMPARED if m in reference)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7, help="warm calls of ours (7)")
    parser.add_argument("--scipy-rtol", type=float, default=None,
                        help="solve_ivp tolerance (default: ours, sim.rtol)")
    args = parser.parse_args()
    print(f"hammerstudy solver benchmark: nominal configuration, {' '.join(WINDOW)}")
    for line in _common.machine_lines():
        print("  " + line)

    start = time.perf_counter()
    hs.simulate(WINDOW)
    first_call = time.perf_counter() - start
    ours = time_simulate(WINDOW, args.repeats)
    problem = Problem(WINDOW)
    result = ours["result"]
    if not np.allclose(problem.times[:-1], result.times_s, rtol=0, atol=1e-12):
        raise RuntimeError("the baseline's sampling grid differs from ours")
    compiled_us, python_us = rhs_microseconds(problem, result.states)
    rtol = args.scipy_rtol or problem.case.settings.rtol
    scipy_runs = {m: run_scipy(problem, m, rtol) for m in ("RK45", "LSODA")}
    hs.simulate(["sim.steady=window", "sim.duration_s=0.05", "sim.measure_s=0.02",
                 "solver=rk4"])  # warm-up: load the RK4 integrator
    rk4 = time_simulate([*WINDOW, "solver=rk4"], 3)
    converged = time_simulate([*WINDOW, f"sim.rtol={CONVERGED_RTOL:g}"], 3)
    rk4_step = problem.dt / math.ceil(problem.dt / rk4["result"].info["config"]["sim"][
        "rk4_step_s"] - 1e-9)

    print(f"\nSpan: {problem.t_end:.6f} s = {problem.total} crank revolutions from the static "
          f"start, metrics over the last {problem.measured}; {problem.times.size - 1:,} "
          f"samples at {1 / problem.dt:.1f} Hz; ours: regime {result.regime}")
    print(f"Tolerances: ours rtol {problem.case.settings.rtol:g}; solve_ivp rtol {rtol:g} "
          "with our error norm (atol = rtol * scale, relative control on P_UC and rho_UC "
          "only), our first step and max_step; RK4 step "
          f"{rk4_step * 1e6:.3f} µs (sim.rk4_step_s rounded to a whole number of steps per "
          "sample)\n")
    rows = [("ours: hs.simulate (DOPRI5, compiled)", "ours", ours["median"],
             ours["integration"], ours["calls"], "", result.metrics, result.regime)]
    for method, run in scipy_runs.items():
        note = f" (incl. {run['njev']} FD Jacobians)" if run["njev"] else ""
        rows.append((f"solve_ivp {method} (Python RHS, modes from signs)", method,
                     run["wall"], run["integration"], run["calls"], note, run["metrics"],
                     run["regime"]))
    for label, short, timing in ((f"RK4 fixed {rk4_step * 1e6:.2f} µs: solver=rk4", "RK4",
                                  rk4),
                                 (f"ours at sim.rtol={CONVERGED_RTOL:g} (reference)",
                                  f"ours {CONVERGED_RTOL:g}", converged)):
        rows.append((label, short, timing["median"], timing["integration"], timing["calls"],
                     "", timing["result"].metrics, timing["result"].regime))
    _, _, wall0, integ0, *_ = rows[0]
    print("Comparison (time ratios: method / ours; larger = ours faster)")
    _common.table(
        ["method", "wall [s]", "integration [s]", "wall ratio", "integr. ratio",
         "RHS calls", "µs / RHS call", "max metric diff vs ours [%]"],
        [[label, f"{wall:.4f}", f"{integ:.4f}", f"{wall / wall0:.1f}", f"{integ / integ0:.1f}",
          f"{calls:,.0f}{note}", f"{integ / calls * 1e6:.3f}",
          "-" if short == "ours" else "{:.3f} ({})".format(*largest(metrics, result.metrics))]
         for label, short, wall, integ, calls, note, metrics, _ in rows])
    print(f"  wall: ours, RK4 and the reference the whole hs.simulate call (median of "
          f"{args.repeats}, 3, 3 warm calls); solve_ivp: solve_ivp + sampling pass + measure "
          "from the packed arrays (no composition), one run each.\n"
          "  integration: integrate_dopri5 / integrate_rk4 with the dense output and the RHS "
          "at every sample; solve_ivp the call and its dense output on the grid.\n"
          "  RHS calls: inside the integrator (solve_ivp: every call of fun, LSODA's finite-"
          f"difference Jacobians included), not the {problem.times.size:,} sample evaluations.")
    print(f"  one RHS call alone (mode from the signs, as solve_ivp gets it): compiled "
          f"{compiled_us:.3f} µs, pure Python {python_us:.1f} µs "
          f"({python_us / compiled_us:.0f}x)\n")

    split, total = ours["split"], ours["median"]
    inside = ("static initial state", "model packing", "integration",
              "metrics (measure, exposure)")
    parts = [(s, split.get(s, 0.0)) for s in (*STAGES_SHOWN, *inside)]
    parts.append(("rest of simulate_case (window, labels, result)",
                  split["simulate_case"] - sum(split.get(s, 0.0) for s in inside)))
    parts.append(("rest of hs.simulate (override checks, cache dir)", total - sum(
        split[s] for s in (*STAGES_SHOWN, "simulate_case"))))
    print(f"Our hs.simulate call, split (the median of {args.repeats} calls)")
    _common.table(["stage", "ms", "share [%]"],
                  [[s, f"{v * 1e3:.2f}", f"{v / total * 100:.1f}"] for s, v in parts]
                  + [["total (median call)", f"{total * 1e3:.2f}", "100.0"]])
    c = ours["counters"]
    print(f"  integrator: {c[Counter.ACCEPTED]:,.0f} accepted, {c[Counter.REJECTED]:,.0f} "
          f"rejected steps, {c[Counter.EVENT_RETRIES]:,.0f} steps cut short at a switch, "
          f"{c[Counter.SWITCH_CROSSINGS]:,.0f} mode changes")
    print(f"  first call in this process (numba cache as found on disk): {first_call:.3f} s")
    print("  warm calls [s]: " + ", ".join(f"{t:.4f}" for t in ours["totals"])
          + f"; median {total:.4f}, fastest {min(ours['totals']):.4f}\n")

    print("Metrics: ours, and the others' relative difference to ours [%]")
    others = rows[1:]
    body = []
    for m in (*COMPARED, *COUNTS, *DIAGNOSTICS):
        if m not in result.metrics:
            continue
        cells = [m, f"{result.metrics[m]:.6g}"]
        for *_, metrics, _ in others:
            if m in COUNTS:
                cells.append("=" if metrics[m] == result.metrics[m] else f"{metrics[m]:g}")
            elif m in DIAGNOSTICS:
                cells.append(f"{metrics[m]:.4g}")
            else:
                cells.append(f"{difference(metrics[m], result.metrics[m]):.3f}")
        body.append(cells)
    body.append(["regime", result.regime, *(row[-1] for row in others)])
    _common.table(["metric", "ours", *(row[1] for row in others)], body)
    print("  counts: '=' when equal to ours; cycle diagnostics: the values")
    for method, run in scipy_runs.items():
        d = np.abs(run["states"] - result.states).max(axis=0)
        print(f"  {method}: largest state difference to ours over the samples: P_UC "
              f"{d[S.PRESSURE]:.3g} Pa, striker velocity {d[S.V_STRIKER]:.3g} m/s, body "
              f"position {d[S.Z_BODY] * 1e6:.3g} µm")
    reference = converged["result"].metrics
    print(f"  largest difference to the reference (ours at rtol {CONVERGED_RTOL:g}): " + "; ".join(
        "{} {:.3f} % ({})".format(row[1], *largest(row[-2], reference)) for row in rows[:-1]))
    rk45 = scipy_runs["RK45"]
    print("\nTargets of the solver issue, as the earlier README gave them (reported, not asserted)")
    print(f"  whole hs.simulate call for 1 s <= {TARGET_CALL_S:g} s: median {total:.4f} s -> "
          f"{_common.verdict(total <= TARGET_CALL_S)}")
    for label, ratio in (("whole call vs the solve_ivp call", rk45["integration"] / total),
                         ("integration vs integration", rk45["integration"] / integ0)):
        print(f"  >= {TARGET_SPEEDUP:g}x faster than solve_ivp RK45, {label}: {ratio:.1f}x -> "
              f"{_common.verdict(ratio >= TARGET_SPEEDUP)}")
    worst = max(largest(row[-2], result.metrics)[0] for row in rows[1:-1])
    print(f"  metric difference to ours <= {TARGET_DIFF_PERCENT:g} % (RK45, LSODA, RK4): largest "
          f"{worst:.3f} % -> {_common.verdict(worst <= TARGET_DIFF_PERCENT)}")
    print(f"load average (1, 5, 15 min) at end: {_common.load_average()}")


if __name__ == "__main__":
    main()
