"""Solver benchmark: hammerstudy's compiled DOPRI5 against SciPy and fixed-step RK4.

    python benchmarks/bench_solver.py                       # about 1-2 minutes
    python benchmarks/bench_solver.py --baseline b30d881    # and before/after in one run
    python benchmarks/bench_solver.py --rtol 1e-6 tool.leak_area_m2=0
    python benchmarks/bench_solver.py --smoke               # seconds: a 0.1 s window at 20 kHz

Everything runs in one process, one thing after another (BLAS, OpenMP and numba threads
pinned to 1), on the default configuration (plus any overrides given) with the fixed
window ``sim.steady=window sim.duration_s=1.0 sim.measure_s=0.5`` (30 whole crank
revolutions from the static start, metrics over the last 15), so that every solver
integrates the same span. Times are CPU seconds of this thread (``time.thread_time``):
other processes' load inflates them less than wall time (the load average is printed).

1. **ours**: the whole ``hs.simulate(overrides)`` call, composition to metrics (median
   of ``--repeats`` warm calls), split into its stages by timing wrappers;
2. **solve_ivp RK45 and LSODA** on the same right-hand side as efficient pure Python
   (``_python_rhs.py``: the kernel's source rewritten mechanically, bit for bit the
   same derivatives, checked), the same initial state, parameters, error norm, first
   and largest step. solve_ivp cannot keep our modes (which contacts are closed,
   whether the bushing is seated or holds the bolt): every evaluation takes the mode
   from the signs of the switching functions at its own state, as ``integrate_rk4``
   does. The states on our sampling grid come from the dense output, the metrics from
   the same ``measure``;
3. **fixed-step RK4** through ``hs.simulate(... solver=rk4)``;
4. **a converged reference**: ours at ``sim.rtol=1e-10``;
5. **what bounds the RHS calls per revolution** (the step counts by cause, the
   calls with the largest step lifted and with a tenth of the tolerance, and SciPy's
   RK45 against its 8th-order DOP853 with the switches located) and **the µs per
   RHS call** (stepping, the dense sampling, one call alone and its parts);
6. with ``--baseline REV``: the same figures of our kernel at another git revision,
   built in a temporary ``git worktree``, measured in worker processes that take turns
   with this checkout's, so that the machine's load falls on both alike.

Nothing is asserted; a target is printed beside its figure with "met" / "not met".
"""

from __future__ import annotations

import _common

_common.pin_threads()

import argparse  # noqa: E402
import contextlib  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import os  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from collections import defaultdict  # noqa: E402
from pathlib import Path  # noqa: E402

import numba  # noqa: E402
import numpy as np  # noqa: E402
from _python_rhs import PythonRHS, build  # noqa: E402
from scipy.integrate import solve_ivp  # noqa: E402
from scipy.optimize import brentq  # noqa: E402

import hammerstudy as hs  # noqa: E402
from hammerstudy.app import build as build_module  # noqa: E402
from hammerstudy.kernel import hammer as kernel  # noqa: E402
from hammerstudy.kernel.hammer import A, Counter, P, S, Switch  # noqa: E402
from hammerstudy.kernel.pack import hand_coupling, new_record  # noqa: E402
from hammerstudy.sim import integrate as integrate_module  # noqa: E402
from hammerstudy.sim import run as run_module  # noqa: E402
from hammerstudy.sim.integrate import INITIAL_STEP_S, Integrator  # noqa: E402
from hammerstudy.sim.measure import SEGMENT_METRICS, measure  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CLOCK = time.thread_time
CONVERGED_RTOL = 1e-10
TARGET_SPEEDUP = 45.0  # the kernel against SciPy's RK45 on the same right-hand side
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
#: Switches the located SciPy runs follow (the force switches are constant unless
#: tool.clip_contact_forces; the held seat is not modelled there).
LOCATED = (Switch.STRIKER_BOLT_GAP, Switch.BOLT_BIT_GAP, Switch.BOLT_BODY_GAP,
           Switch.BUSHING_SEAT)


def window(duration_s: float, measure_s: float) -> list[str]:
    return ["sim.steady=window", f"sim.duration_s={duration_s:g}", f"sim.measure_s={measure_s:g}"]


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
            start = CLOCK()
            try:
                return function(*args, **kwargs)
            finally:
                seconds[stage] += CLOCK() - start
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
            start = CLOCK()
            result = hs.simulate(overrides)
            totals.append(CLOCK() - start)
        splits.append(seconds)
        counters.append(record.pop().counters.copy())
    median = sorted(range(repeats), key=totals.__getitem__)[repeats // 2]
    return {"totals": totals, "median": totals[median], "split": splits[median],
            "integration": splits[median]["integration"], "result": result,
            "counters": counters[median],
            "calls": float(counters[median][Counter.RHS_CALLS])}


# ------------------------------------------------------------------ the problem
class Problem:
    """The window of ``overrides`` exactly as ``sim.run._window`` builds it."""

    def __init__(self, overrides: list[str]) -> None:
        self.case = case = hs.default_case(overrides)
        s = case.settings
        if s.record != "measured" or s.starts[0] != "static":
            raise ValueError("the baseline reproduces sim.record=measured from a static start")
        static, self.handle_reference = run_module.static_initial_state(
            case.tool, case.workpiece, case.hand)
        self.integrator = Integrator(case.tool, case.workpiece, case.hand, s,
                                     handle_reference_m=self.handle_reference)
        self.y0 = static.state
        self.T = T = self.integrator.revolution_s
        self.total = max(int(math.floor(s.duration_s / T + 1e-9)), 2)
        self.measured = min(max(int(round(s.measure_s / T)), 1), self.total - 1)
        self.per_rev = self.integrator.per_rev
        self.t0, self.t_end = (self.total - self.measured) * T, self.total * T
        self.dt = T / self.per_rev
        self.times = self.t0 + self.dt * np.arange(self.measured * self.per_rev + 1)

    def control(self, rtol: float | None = None, max_step_s: float | None = None):
        s = self.case.settings
        return kernel.StepControl(rtol or s.rtol, self.integrator.scale, self.integrator.rel,
                                  INITIAL_STEP_S, max_step_s or s.max_step_s, s.max_steps, 0.0)

    def integrate(self, sampled: bool = True, y0: np.ndarray | None = None,
                  revolutions: int | None = None, **control) -> tuple[float, np.ndarray]:
        """Our ``integrate_dopri5`` over the window, sampled as the run samples it, or
        at the sections only (one sample per revolution), from the static start or
        for ``revolutions`` from the section state ``y0``: CPU seconds, counters."""
        per_rev = self.per_rev if sampled else 1
        total = self.total if revolutions is None else revolutions
        measured = self.measured if sampled else total
        record = new_record(self.integrator.n_states, first_sample_s=(total - measured)
                            * self.T, sample_step_s=self.T / per_rev,
                            samples=measured * per_rev + 1,
                            count_from_s=(total - measured) * self.T if sampled else math.inf,
                            max_onsets=64 * measured + 64,
                            peak_rows=self.measured if sampled else 1)
        start = CLOCK()
        status = kernel.integrate_dopri5((self.y0 if y0 is None else y0).copy(), 0.0,
                                         self.integrator.model, self.control(**control),
                                         record)
        seconds = CLOCK() - start
        if status != kernel.Status.OK:
            raise RuntimeError(f"integration: {kernel.STATUS_MESSAGES[kernel.Status(status)]}")
        return seconds, record.counters.copy()


# ------------------------------------------------------------------ the SciPy baselines
def scipy_tolerances(problem: Problem, rtol: float) -> dict:
    integ = problem.integrator
    return {"atol": rtol * integ.scale,
            "rtol": np.maximum(rtol * integ.rel, 100 * np.finfo(float).eps),
            "max_step": problem.case.settings.max_step_s}


def run_scipy(problem: Problem, method: str, rtol: float, functions: dict) -> dict:
    """solve_ivp over the window (modes from signs), the sampling pass of ours, and
    ``measure``."""
    model = problem.integrator.model
    ns = problem.y0.size
    f = PythonRHS(model, ns, functions)
    start = CLOCK()
    sol = solve_ivp(f, (0.0, problem.t_end), problem.y0.copy(), method=method,
                    dense_output=True, first_step=INITIAL_STEP_S,
                    **scipy_tolerances(problem, rtol))
    solve = CLOCK() - start
    if sol.status != 0:
        raise RuntimeError(f"solve_ivp {method}: {sol.message}")
    states = sol.sol(problem.times)
    integration = CLOCK() - start
    calls = f.calls

    # the sampling pass: derivatives and aux at every sample; the extremes over the
    # samples and the step ends in the window (as the integrators track them); contact
    # onsets located on the dense output where a gap changes sign
    start = CLOCK()
    n = problem.times.size
    rec = new_record(ns, first_sample_s=problem.t0, sample_step_s=problem.dt, samples=n,
                     count_from_s=problem.t0, max_onsets=64 * problem.measured + 64)
    gaps = np.empty((len(GAPS), n))
    for j, t in enumerate(problem.times):
        f.evaluate(t, states[:, j])
        rec.states[:, j], rec.derivatives[:, j], rec.aux[:, j] = states[:, j], f.dy, f.aux
        gaps[:, j] = [f.sw[k] for k in GAPS]
    ends = np.flatnonzero(sol.t > problem.t0)
    end_dy, end_aux = np.empty((ns, ends.size)), np.empty((int(A.SIZE), ends.size))
    for col, i in enumerate(ends):
        f.evaluate(sol.t[i], sol.y[:, i])
        end_dy[:, col], end_aux[:, col] = f.dy, f.aux
    dy = np.hstack([rec.derivatives, end_dy])
    cutting = np.hstack([rec.aux, end_aux])[A.F_CUTTING]
    peaks = rec.peaks[0]  # one slice: measure takes the extremes over all rows
    peaks[[kernel.Peak.BIT_ACC_MAX, kernel.Peak.BIT_ACC_MIN]] = (dy[S.V_BIT].max(),
                                                                 dy[S.V_BIT].min())
    peaks[[kernel.Peak.BODY_ACC_MAX, kernel.Peak.BODY_ACC_MIN]] = (dy[S.V_BODY].max(),
                                                                   dy[S.V_BODY].min())
    peaks[kernel.Peak.CUTTING_MAX] = cutting.max()
    for row, (k, counter) in enumerate(zip(GAPS, ONSET_COUNTERS, strict=True)):
        for j in np.flatnonzero((gaps[row, :-1] <= 0.0) & (gaps[row, 1:] > 0.0)):
            def gap(t, k=k):
                return f.switches(sol.sol(t))[k]
            t_on = brentq(gap, problem.times[j], problem.times[j + 1], xtol=1e-13)
            if k == Switch.STRIKER_BOLT_GAP:
                m = int(rec.counters[counter])
                rec.onset_times[m] = t_on
                rec.onset_velocities[m] = sol.sol(t_on)[S.V_STRIKER]
            rec.counters[counter] += 1
    sampling = CLOCK() - start

    start = CLOCK()
    metrics, regime = measure(rec, revolutions=problem.measured, per_rev=problem.per_rev,
                              revolution_s=problem.T, hand=problem.case.hand,
                              striker_mass_kg=problem.case.tool.mass_striker_kg,
                              chamber_area_m2=problem.case.tool.upper_chamber_area_m2)
    reduction = CLOCK() - start
    return {"solve": solve, "integration": integration, "sampling": sampling,
            "wall": integration + sampling + reduction, "calls": float(calls),
            "njev": int(sol.njev), "metrics": metrics, "regime": regime,
            "states": rec.states[:, :-1].T, "steps": len(sol.t) - 1}


def run_located(problem: Problem, y0: np.ndarray, method: str, rtol: float,
                revolutions: int, functions: dict) -> dict:
    """solve_ivp over ``revolutions`` from the section state ``y0`` in a fixed mode
    between located switches, as our kernel integrates: each of :data:`LOCATED` is a
    terminal event in the direction that leaves its mode; at the first one the mode
    changes as ``hammer._change_mode`` changes it (a seat crossed back within
    ``SLIDE_DETECT_S`` holds the bolt while the seat force stays in (0, F_S_min)) and
    the integration restarts there (SciPy picks the new first step)."""
    p = problem.integrator.model.parameters
    seat, held = Switch.BUSHING_SEAT, kernel.SEAT_HELD
    f = PythonRHS(problem.integrator.model, y0.size, functions, mode=[0.0])
    f.mode = [1.0 if s > 0.0 else 0.0 for s in f.switches(y0)]

    def seat_force(t, y) -> float:
        f.evaluate(t, y)
        return f.aux[A.F_SPRING]

    def change(k: int, t: float, y: np.ndarray, last_seat: float) -> float:
        if k != seat:
            f.mode[k] = 1.0 - f.mode[k]
            return last_seat
        if f.mode[k] > held - 0.5:  # leaving the held mode: to the side the force says
            f.mode[k] = 1.0 if seat_force(t, y) <= 0.5 * p[P.F_S_MIN] else 0.0
            return t
        if t - last_seat < kernel.SLIDE_DETECT_S:  # back at once: does the seat hold?
            previous, f.mode[k] = f.mode[k], held
            if 0.0 < seat_force(t, y) < p[P.F_S_MIN]:
                y[S.Z_BOLT] = y[S.Z_BODY] + p[P.L_UCD] + p[P.L_CBC_MAX]
                y[S.V_BOLT] = y[S.V_BODY]
                return t
            f.mode[k] = previous
        f.mode[k] = 1.0 - f.mode[k]
        return t

    t, y, t_end = 0.0, y0.copy(), revolutions * problem.T
    tolerances = scipy_tolerances(problem, rtol)
    switches = steps = restarts = 0
    last_seat = -1.0
    start = CLOCK()
    # a run that restarts 200 times a revolution chatters at a switch: stop it there
    while t < t_end * (1.0 - 1e-12) and restarts < 200 * revolutions:
        events = []
        for k in LOCATED:
            if k == seat and f.mode[k] > held - 0.5:
                def event(t, y):  # the held seat's force margin
                    force = seat_force(t, y)
                    return min(force, p[P.F_S_MIN] - force)
                event.direction = -1.0
            else:
                def event(t, y, k=k):
                    return f.switches(y)[k]
                event.direction = -1.0 if f.mode[k] > 0.5 else 1.0
            event.terminal = True
            events.append(event)
        sol = solve_ivp(f, (t, t_end), y, method=method, events=events, **tolerances)
        if sol.status < 0:
            raise RuntimeError(f"solve_ivp {method} (located): {sol.message}")
        steps += len(sol.t) - 1
        restarts += 1
        if sol.status == 1:
            t, i = min((float(te[0]), i) for i, te in enumerate(sol.t_events) if len(te))
            y = sol.y_events[i][0].copy()
            last_seat = change(LOCATED[i], t, y, last_seat)
            switches += 1
        else:
            t = t_end
    reached = t / problem.T  # revolutions
    return {"cpu": CLOCK() - start, "calls": f.calls / reached,
            "steps": steps / reached, "switches": switches / reached, "reached": reached}


# ------------------------------------------------------------------ one RHS call
@numba.njit(cache=True)
def _rhs_loop(function, times, states, modes, p, hand, repeats):
    ns = states.shape[1]
    dy, aux = np.empty(ns), np.empty(kernel.AUX_SIZE)
    work = np.empty(hand.shape[1])
    checksum = 0.0
    for _ in range(repeats):
        for j in range(states.shape[0]):
            function(times[j], states[j], p, hand, modes[j], dy, aux, work)
            checksum += dy[7]
    return checksum


def _ns_per_call(function, problem: Problem, states, modes, p, hand, repeats: int) -> float:
    args = (function, problem.times[: states.shape[0]], states, modes, p, hand)
    _rhs_loop(*args, 1)
    best = math.inf
    for _ in range(3):
        start = CLOCK()
        _rhs_loop(*args, repeats)
        best = min(best, CLOCK() - start)
    return best / (repeats * states.shape[0]) * 1e9


def rhs_costs(problem: Problem, states: np.ndarray, functions: dict, smoke: bool) -> dict:
    """One RHS call alone, mode from the signs, over the states of our measured window
    [ns]: the kernel's, and with its flow switched off (no orifice, no leak) and with a
    rigid hand, which measure those parts; and the Python rewrite [µs]. Checks first
    that the Python rewrite gives the kernel's derivatives and auxiliary outputs bit
    for bit."""
    model = problem.integrator.model
    states = np.ascontiguousarray(states)
    times = problem.times[: states.shape[0]]
    modes = np.empty((states.shape[0], kernel.N_SWITCHES))
    sw = np.empty(kernel.N_SWITCHES)
    for j in range(states.shape[0]):
        kernel.switches(states[j], model.parameters, sw)
        modes[j] = sw > 0.0
    f = PythonRHS(model, states.shape[1], functions)
    dy, aux = np.empty(states.shape[1]), np.empty(kernel.AUX_SIZE)
    work = np.empty(model.hand_coupling.shape[1])
    subset = range(0, states.shape[0], max(states.shape[0] // (500 if smoke else 5000), 1))
    for j in subset:
        kernel.rhs(times[j], states[j], model.parameters, model.hand_coupling, modes[j], dy,
                   aux, work)
        f.evaluate(times[j], states[j])
        if not (np.array_equal(dy, f.dy) and np.array_equal(aux, f.aux)):
            raise RuntimeError(f"the Python right-hand side differs from the kernel's at "
                               f"sample {j}")
    start = CLOCK()
    for j in subset:
        f(times[j], states[j])
    python_us = (CLOCK() - start) / len(subset) * 1e6

    repeats = 1 if smoke else 10
    p, hand = model.parameters, model.hand_coupling
    no_flow = p.copy()
    no_flow[P.A_UH] = no_flow[P.LEAK_AREA] = 0.0
    rigid = hand_coupling(hs.default_case(["hav=none"]).hand)
    return {
        "kernel": _ns_per_call(kernel.rhs, problem, states, modes, p, hand, repeats),
        "no flow": _ns_per_call(kernel.rhs, problem, states, modes, no_flow, hand, repeats),
        "rigid hand": _ns_per_call(kernel.rhs, problem, states, modes, p, rigid, repeats),
        "python_us": python_us,
    }


# ------------------------------------------------------------------ before / after
#: Run in a worker of either version: ours on the window and the default run.
WORKER = r"""
import json, sys, time
import hammerstudy as hs
from hammerstudy.kernel.hammer import Counter
from hammerstudy.sim import integrate as integrate_module
clock = time.thread_time
seen = {}
original = integrate_module.integrate_dopri5
def timed(*args):
    start = clock()
    status = original(*args)
    seen["integration_s"] = seen.get("integration_s", 0.0) + clock() - start
    seen["rhs_calls"] = seen.get("rhs_calls", 0.0) + float(args[-1].counters[Counter.RHS_CALLS])
    return status
integrate_module.integrate_dopri5 = timed
for line in sys.stdin:
    overrides = json.loads(line)
    seen.clear()
    start = clock()
    result = hs.simulate(overrides)
    out = {"call_s": clock() - start, **seen, "orbit": getattr(result, "orbit", ""),
           "period": getattr(result, "period_revs", 0), "regime": result.regime}
    del result
    print(json.dumps(out), flush=True)
"""


def _worker(path: Path) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(path))
    return subprocess.Popen([sys.executable, "-c", WORKER], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, text=True, env=env, cwd=path)


def _ask(worker: subprocess.Popen, overrides: list[str]) -> dict:
    worker.stdin.write(json.dumps(overrides) + "\n")
    worker.stdin.flush()
    line = worker.stdout.readline()
    if not line:
        raise RuntimeError("a benchmark worker stopped (its traceback is above)")
    return json.loads(line)


def before_after(revision: str, jobs: dict[str, list[str]], rounds: int) -> dict:
    """Each job of ``jobs`` ({label: overrides}) in a worker of ``revision`` (``.``:
    this checkout again) and of this checkout, taking turns for ``rounds`` rounds after
    one warm-up each; ``{version: {label: [results]}}``."""
    with _common.baseline_worktree(revision) as base:
        workers = {"baseline": _worker(base), "this checkout": _worker(ROOT)}
        out = {name: {label: [] for label in jobs} for name in workers}
        try:
            for worker in workers.values():  # compile / load the cache, untimed and
                for overrides in jobs.values():  # without the wall-time limit
                    _ask(worker, [*overrides, "sim.max_wall_s=0"])
            for _ in range(rounds):
                for label, overrides in jobs.items():
                    for name, worker in workers.items():
                        out[name][label].append(_ask(worker, overrides))
        finally:
            for worker in workers.values():
                worker.stdin.close()
                worker.wait(timeout=120)
    return out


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
    parser.add_argument("--rtol", type=float, default=None,
                        help="sim.rtol of ours and of solve_ivp (default: the configuration's)")
    parser.add_argument("--baseline", default=None, metavar="REV",
                        help="also measure our kernel at git revision REV ('.': this "
                             "checkout against itself, the noise of the comparison)")
    parser.add_argument("--rounds", type=int, default=5,
                        help="rounds of the before/after comparison (5)")
    parser.add_argument("--smoke", action="store_true",
                        help="a 0.1 s window sampled at 20 kHz, one call of each: seconds, "
                             "to check that the script runs (the figures mean little)")
    parser.add_argument("overrides", nargs="*", help="configuration overrides, e.g. "
                        "tool.leak_area_m2=0")
    args = parser.parse_args()
    if args.baseline:
        _common.check_revision(args.baseline)
    duration, measure_s = (0.1, 0.05) if args.smoke else (1.0, 0.5)
    repeats = 1 if args.smoke else args.repeats
    rounds = 1 if args.smoke else args.rounds
    extra = [*args.overrides, *([f"sim.rtol={args.rtol:g}"] if args.rtol else []),
             *(["sim.sample_rate_hz=20000"] if args.smoke else [])]
    span = [*window(duration, measure_s), *extra]
    print(f"hammerstudy solver benchmark: default configuration{' + ' if extra else ''}"
          f"{' '.join(extra)}, {' '.join(window(duration, measure_s))}"
          f"{' (--smoke)' if args.smoke else ''}")
    for line in _common.machine_lines():
        print("  " + line)
    print("  times: CPU seconds of this thread (time.thread_time)")

    start = CLOCK()
    hs.simulate(span)
    first_call = CLOCK() - start
    ours = time_simulate(span, repeats)
    problem = Problem(span)
    result = ours["result"]
    if not np.allclose(problem.times[:-1], result.times_s, rtol=0, atol=1e-12):
        raise RuntimeError("the baseline's sampling grid differs from ours")
    rtol = problem.case.settings.rtol
    functions = build()
    costs = rhs_costs(problem, result.states, functions, args.smoke)
    scipy_runs = {m: run_scipy(problem, m, rtol, functions) for m in ("RK45", "LSODA")}
    hs.simulate([*window(0.05, 0.02), *extra, "solver=rk4"])  # load the RK4 integrator
    rk4 = time_simulate([*span, "solver=rk4"], min(3, repeats))
    converged = time_simulate([*span, f"sim.rtol={CONVERGED_RTOL:g}"], min(3, repeats))
    rk4_step = problem.dt / math.ceil(problem.dt / rk4["result"].info["config"]["sim"][
        "rk4_step_s"] - 1e-9)

    print(f"\nSpan: {problem.t_end:.6f} s = {problem.total} crank revolutions from the static "
          f"start, metrics over the last {problem.measured}; {problem.times.size - 1:,} "
          f"samples at {1 / problem.dt:.1f} Hz; ours: regime {result.regime}")
    print(f"Tolerances: ours rtol {rtol:g}; solve_ivp rtol {rtol:g} with our error norm "
          "(atol = rtol * scale, relative control on P_UC and rho_UC only), our first step "
          f"and max_step; RK4 step {rk4_step * 1e6:.3f} µs (sim.rk4_step_s rounded to a "
          "whole number of steps per sample)\n")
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
        ["method", "call [s]", "integration [s]", "call ratio", "integr. ratio",
         "RHS calls", "µs / RHS call", "max metric diff vs ours [%]"],
        [[label, f"{wall:.4f}", f"{integ:.4f}", f"{wall / wall0:.1f}", f"{integ / integ0:.1f}",
          f"{calls:,.0f}{note}", f"{integ / calls * 1e6:.3f}",
          "-" if short == "ours" else "{:.3f} ({})".format(*largest(metrics, result.metrics))]
         for label, short, wall, integ, calls, note, metrics, _ in rows])
    print(f"  call: ours, RK4 and the reference the whole hs.simulate call (median of "
          f"{repeats}, {min(3, repeats)}, {min(3, repeats)} warm calls); solve_ivp: "
          "solve_ivp + sampling pass + measure from the packed arrays (no composition), "
          "one run each.\n"
          "  integration: integrate_dopri5 / integrate_rk4 with the dense output and the RHS "
          "at every sample; solve_ivp the call and its dense output on the grid (not its "
          "sampling pass, which evaluates the RHS at every sample as ours does: "
          + ", ".join(f"{m} {r['sampling']:.2f} s" for m, r in scipy_runs.items()) + ").\n"
          "  RHS calls: inside the integrator (solve_ivp: every call of fun, LSODA's finite-"
          f"difference Jacobians included), not the {problem.times.size:,} sample evaluations.")

    # -------------------------------------------------------------- what bounds the calls
    c = ours["counters"]
    revs = problem.total
    stepping_s, stepping_counters = min(  # one run is ~10 ms: the least of three
        (problem.integrate(sampled=False) for _ in range(1 if args.smoke else 3)),
        key=lambda run: run[0])
    lifted_s, lifted = problem.integrate(sampled=False, max_step_s=1.0)
    tighter_s, tighter = problem.integrate(sampled=False, rtol=rtol / 10)
    # from the section where the window's measurement starts, on the settled motion
    settled = np.ascontiguousarray(result.states[0])
    located_revs = 1 if args.smoke else min(2, problem.measured)
    located_rtols = (rtol,) if args.smoke else (rtol, rtol / 100)
    located = {(m, r): run_located(problem, settled, m, r, located_revs, functions)
               for r in located_rtols for m in ("RK45", "DOP853")}
    ours_settled = {r: problem.integrate(sampled=False, y0=settled, revolutions=located_revs,
                                         rtol=r)[1] for r in located_rtols}
    steps = c[Counter.ACCEPTED] + c[Counter.REJECTED] + c[Counter.EVENT_RETRIES]
    print(f"\nRHS calls per revolution ({revs} revolutions) and what sets them")
    def cause(label: str, counter: Counter, calls_each: int) -> list[str]:
        return [label, f"{c[counter] / revs:.1f}", f"{calls_each * c[counter] / revs:.0f}",
                f"{100 * calls_each * c[counter] / ours['calls']:.1f}"]

    _common.table(["figure", "per revolution", "RHS calls / rev", "share [%]"], [
        cause("accepted steps (6 calls each, FSAL)", Counter.ACCEPTED, 6),
        cause("  of them as long as max_step_s allows (the step limit, not the tolerance)",
              Counter.STEPS_AT_MAX_STEP, 6),
        cause("rejected steps (the error control)", Counter.REJECTED, 6),
        cause("steps redone to end at a located switch", Counter.EVENT_RETRIES, 6),
        cause("mode changes (a new first stage each)", Counter.SWITCH_CROSSINGS, 1),
        ["all", f"{steps / revs:.1f} steps", f"{ours['calls'] / revs:.0f}", "100.0"],
    ])
    print(f"  with sim.max_step_s=1 (the tolerance alone sets the steps): "
          f"{lifted[Counter.RHS_CALLS] / revs:.0f} RHS calls / rev "
          f"({lifted[Counter.RHS_CALLS] / stepping_counters[Counter.RHS_CALLS]:.2f}x), "
          f"{lifted[Counter.SWITCH_CROSSINGS] / revs:.1f} mode changes / rev")
    print(f"  with rtol {rtol / 10:g}: {tighter[Counter.RHS_CALLS] / revs:.0f} RHS calls / rev "
          f"({tighter[Counter.RHS_CALLS] / stepping_counters[Counter.RHS_CALLS]:.2f}x; a "
          f"5th-order method's steps grow as rtol^-1/5: {10 ** 0.2:.2f}x)")
    print(f"  a higher-order pair? SciPy's RK45 and its 8th-order DOP853 with the switches "
          f"located (a fixed mode between them, our mode changes), over the first "
          f"{located_revs} measured revolutions, the same max_step:")
    pairs = []
    for (m, r), run in located.items():
        stopped = (f"stopped after {run['reached']:.2f} rev (chattering)"
                   if run["reached"] < located_revs * (1.0 - 1e-9) else "")
        pairs.append([f"{m} rtol {r:g}", f"{run['calls']:.0f}", f"{run['steps']:.1f}",
                      f"{run['switches']:.1f}", f"{run['cpu']:.1f}", stopped])
    for r, o in ours_settled.items():
        o = o / located_revs
        pairs.append([f"ours rtol {r:g}", f"{o[Counter.RHS_CALLS]:.0f}",
                      f"{o[Counter.ACCEPTED] + o[Counter.REJECTED] + o[Counter.EVENT_RETRIES]:.1f}",
                      f"{o[Counter.SWITCH_CROSSINGS]:.1f}", "", ""])
    _common.table(["pair", "RHS calls / rev", "steps / rev", "switches / rev", "s", "note"],
                  pairs)

    # -------------------------------------------------------------- what bounds µs / call
    sampling_s = ours["integration"] - stepping_s
    samples = problem.times.size
    per_call = costs["kernel"] * 1e-3
    print("\nµs per RHS call inside our integrator, and what sets it")
    _common.table(["part", "ms", "share [%]", "per unit"], [
        ["integration (integrate_dopri5, median call)", f"{ours['integration'] * 1e3:.2f}",
         "100.0", f"{ours['integration'] / ours['calls'] * 1e6:.3f} µs / RHS call"],
        ["  stepping (the same steps, sampled once a revolution)", f"{stepping_s * 1e3:.2f}",
         f"{100 * stepping_s / ours['integration']:.1f}",
         f"{stepping_s / steps * 1e6:.2f} µs / step"],
        ["    of it the RHS calls (calls x one call alone)",
         f"{ours['calls'] * per_call * 1e-3:.2f}",
         f"{100 * ours['calls'] * per_call * 1e-6 / ours['integration']:.1f}",
         f"{costs['kernel']:.0f} ns / call"],
        ["    of it the rest (stage sums, error norm, switch checks)",
         f"{(stepping_s - ours['calls'] * per_call * 1e-6) * 1e3:.2f}",
         f"{100 * (stepping_s - ours['calls'] * per_call * 1e-6) / ours['integration']:.1f}",
         f"{(stepping_s - ours['calls'] * per_call * 1e-6) / steps * 1e9:.0f} ns / step"],
        ["  dense sampling (integration minus stepping)", f"{sampling_s * 1e3:.2f}",
         f"{100 * sampling_s / ours['integration']:.1f}",
         f"{sampling_s / samples * 1e9:.0f} ns / sample"],
        ["    of it the RHS at every sample", f"{samples * per_call * 1e-3:.2f}",
         f"{100 * samples * per_call * 1e-6 / ours['integration']:.1f}",
         f"{costs['kernel']:.0f} ns / sample"],
        ["    of it interpolation, record writes, extremes",
         f"{(sampling_s - samples * per_call * 1e-6) * 1e3:.2f}",
         f"{100 * (sampling_s - samples * per_call * 1e-6) / ours['integration']:.1f}",
         f"{(sampling_s - samples * per_call * 1e-6) / samples * 1e9:.0f} ns / sample"],
    ])
    flow = costs["kernel"] - costs["no flow"]
    hand = costs["kernel"] - costs["rigid hand"]
    print(f"  one RHS call alone (compiled, mode from the signs, the window's states): "
          f"{costs['kernel']:.0f} ns; the chamber flow (orifice and leak off) {flow:.0f} ns; "
          f"the {len(problem.case.hand.coordinate_names)}-coordinate hand-arm (against a "
          f"rigid hand) {hand:.0f} ns; the rest (the call and its arguments, crank kinematics, "
          f"orifice edges, contacts, workpiece, equations of motion, outputs) "
          f"{costs['kernel'] - flow - hand:.0f} ns")
    rk45 = scipy_runs["RK45"]
    print(f"  the same call in Python (_python_rhs.py, bit for bit the same): "
          f"{costs['python_us']:.1f} µs ({costs['python_us'] / per_call:.0f}x); "
          f"solve_ivp RK45 spends {rk45['solve'] / rk45['calls'] * 1e6:.1f} µs per call, "
          f"{rk45['solve'] / rk45['calls'] * 1e6 - costs['python_us']:.1f} of them its own")

    split, total = ours["split"], ours["median"]
    inside = ("static initial state", "model packing", "integration",
              "metrics (measure, exposure)")
    parts = [(s, split.get(s, 0.0)) for s in (*STAGES_SHOWN, *inside)]
    parts.append(("rest of simulate_case (window, labels, result)",
                  split["simulate_case"] - sum(split.get(s, 0.0) for s in inside)))
    parts.append(("rest of hs.simulate (override checks, cache dir)", total - sum(
        split[s] for s in (*STAGES_SHOWN, "simulate_case"))))
    print(f"\nOur hs.simulate call, split (the median of {repeats} calls)")
    _common.table(["stage", "ms", "share [%]"],
                  [[s, f"{v * 1e3:.2f}", f"{v / total * 100:.1f}"] for s, v in parts]
                  + [["total (median call)", f"{total * 1e3:.2f}", "100.0"]])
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

    if args.baseline:
        jobs = {f"{duration:g}-s window": span, "default run (nominal)": extra,
                "period-1 run (tool.speed_bpm=1600)": [*extra, "tool.speed_bpm=1600"]}
        compared = before_after(args.baseline, jobs, rounds)
        print(f"\nBefore / after: our kernel at {args.baseline} (baseline) and this checkout, "
              f"each in its own worker process, taking turns, {rounds} rounds (medians; "
              "CPU seconds of the worker)")
        table = []
        for label in jobs:
            base, this = (compared[v][label] for v in ("baseline", "this checkout"))

            def med(results, key):
                return float(np.median([r.get(key, math.nan) for r in results]))

            figures = [("whole hs.simulate call [ms]", "call_s", 1e3),
                       ("integration [ms]", "integration_s", 1e3)]
            for name, key, unit in figures:
                b, t = med(base, key) * unit, med(this, key) * unit
                table.append([f"{label}: {name}", f"{b:.2f}", f"{t:.2f}", f"{b / t:.2f}"])
            b_calls, t_calls = med(base, "rhs_calls"), med(this, "rhs_calls")
            table.append([f"{label}: RHS calls", f"{b_calls:,.0f}", f"{t_calls:,.0f}",
                          f"{b_calls / t_calls:.2f}"])
            b_us = med(base, "integration_s") / b_calls * 1e6
            t_us = med(this, "integration_s") / t_calls * 1e6
            table.append([f"{label}: µs / RHS call", f"{b_us:.3f}", f"{t_us:.3f}",
                          f"{b_us / t_us:.2f}"])
            if label.endswith("window"):
                table.append([f"{label}: RHS calls / revolution", f"{b_calls / revs:.0f}",
                              f"{t_calls / revs:.0f}", f"{b_calls / t_calls:.2f}"])
            else:
                table.append([f"{label}: orbit (period) / regime",
                              f"{base[0]['orbit']} ({base[0]['period']}) / {base[0]['regime']}",
                              f"{this[0]['orbit']} ({this[0]['period']}) / {this[0]['regime']}",
                              ""])
        _common.table(["figure", "baseline", "this checkout", "baseline / this"], table)

    print("\nTargets (reported, not asserted)")
    kernel_ratio = rk45["integration"] / integ0
    print(f"  the kernel >= {TARGET_SPEEDUP:g}x solve_ivp RK45 on the same right-hand side "
          f"(integration vs integration, ours with its sampling pass): {kernel_ratio:.1f}x -> "
          f"{_common.verdict(kernel_ratio >= TARGET_SPEEDUP)}")
    if args.baseline:
        base = np.median([r["integration_s"] for r in compared["baseline"][
            f"{duration:g}-s window"]])
        print(f"    at the baseline {args.baseline} (its worker's integration time): "
              f"{rk45['integration'] / base:.1f}x")
    call_ratio = rk45["integration"] / total
    print(f"  for information: the whole hs.simulate call against the solve_ivp call: "
          f"{call_ratio:.1f}x (composition and metrics included on our side only); "
          f"stepping only (ours sampled once a revolution against solve_ivp without "
          f"its dense output on the grid): {rk45['solve'] / stepping_s:.1f}x")
    print(f"load average (1, 5, 15 min) at end: {_common.load_average()}")


if __name__ == "__main__":
    main()
