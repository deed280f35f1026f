"""Solver benchmark: hammerstudy's compiled DOPRI5 against SciPy and fixed-step RK4.

Run from the repository root::

    /work/venv/bin/python benchmarks/bench_solver.py            # full run, 1 s everywhere
    /work/venv/bin/python benchmarks/bench_solver.py --quick    # shorter SciPy span, fewer repeats

Everything is measured in one process, on the same equations (the kernel's ``rhs``),
for the nominal configuration with 1 s of simulated time (``sim.duration_s=1.0``,
``sim.measure_s=0.5``):

1. **ours**: the whole ``hammerstudy.simulate(overrides)`` call (configuration
   composition to metrics), after a warm-up call; the first call is reported
   separately, in this process (numba's on-disk cache as found) and in a fresh
   process with an empty numba cache (a true first compile). The call is split into
   composition, case building, integration, post-processing (``_reduce``) and the
   rest by timing wrappers placed around those functions.
2. **scipy.integrate.solve_ivp** ``RK45`` and ``LSODA`` with a pure-Python right-hand
   side: ``rhs.py_func`` with the module's ``orifice_open_fraction`` temporarily
   replaced by its own ``py_func``. Same initial state, parameters, span, sampling
   grid (dense output) and error norm as ours; the metrics come from the same
   ``_reduce`` on states, derivatives and auxiliary outputs re-evaluated at the
   samples, with the acceleration and force extremes taken over the samples and the
   step ends, as the integrators track them.
3. **fixed-step RK4** at 1e-6 s through ``simulate(overrides + ["solver=rk4"])``.
4. **a converged reference**: ours at ``sim.rtol=1e-10``, to tell which solver is
   right when two disagree.

The issue's targets are reported (met / not met), never asserted.
"""

from __future__ import annotations

import os

# One thread for every numerical library, set before numpy is first imported.
os.environ.update(
    {
        name: "1"
        for name in (
            "OMP_NUM_THREADS",
            "OPENBLAS_NUM_THREADS",
            "MKL_NUM_THREADS",
            "VECLIB_MAXIMUM_THREADS",
            "NUMEXPR_NUM_THREADS",
            "NUMBA_NUM_THREADS",
        )
    }
)

import argparse
import contextlib
import json
import math
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from dataclasses import dataclass, field

import numba
import numpy as np
import scipy
from scipy.integrate import solve_ivp

import hammerstudy
from hammerstudy.app import build as build_module
from hammerstudy.kernel import hammer as kernel_hammer
from hammerstudy.kernel.hammer import PEAK, STAT, pack_parameters
from hammerstudy.study import simulate as simulate_module
from hammerstudy.study.simulate import METRIC_NAMES, SEGMENT_METRICS

#: The benchmark case: the nominal configuration, 1 s simulated, metrics over 0.5 s.
SIMULATED_SECONDS = 1.0
NOMINAL_OVERRIDES = ["sim.duration_s=1.0", "sim.measure_s=0.5"]
#: Simulated span of the SciPy baselines with ``--quick`` (times scaled to 1 s).
QUICK_BASELINE_SECONDS = 0.25
#: Tolerance of the converged reference (ours, tightened until the metrics stop moving).
CONVERGED_RTOL = 1e-10

#: Targets of the issue.
TARGET_SIMULATE_SECONDS = 0.05
TARGET_SPEEDUP_OVER_RK45 = 45.0
TARGET_METRIC_DIFFERENCE_PERCENT = 0.5

#: Physical metrics compared between solvers (relative difference), in display order;
#: any other metric of ``_reduce`` that is neither a count nor a diagnostic joins them.
#: Physical metrics compared between solvers: the simulation's metrics without its
#: counts and cycle diagnostics, then the hand-arm segments.
COMPARED_METRICS = tuple(
    name for name in (*METRIC_NAMES, *SEGMENT_METRICS.values())
    if not name.endswith(("_per_rev", "_error", "_drift", "_max")) or name.endswith("_pa")
)
#: Event counts, compared for equality.
COUNTED_METRICS = (
    "striker_bolt_impacts_per_rev",
    "striker_bolt_contacts_per_rev",
    "bolt_body_impacts_per_rev",
)
#: Cycle diagnostics (small numbers, shown but not part of the difference figure).
DIAGNOSTIC_METRICS = ("cycle_repeat_error", "cycle_drift", "state_repeat_error")


def compared_metric_names(metrics: dict[str, float]) -> list[str]:
    """The physical metrics of ``metrics``: :data:`COMPARED_METRICS` first, then any
    other metric that is neither a count nor a cycle diagnostic."""
    known = [name for name in COMPARED_METRICS if name in metrics]
    others = [
        name
        for name in metrics
        if name not in COMPARED_METRICS
        and name not in COUNTED_METRICS
        and name not in DIAGNOSTIC_METRICS
    ]
    return known + others


def span_overrides(simulated_seconds: float) -> list[str]:
    """Overrides for ``simulated_seconds`` of simulated time, metrics over its last half."""
    return [f"sim.duration_s={simulated_seconds:g}", f"sim.measure_s={simulated_seconds / 2:g}"]


# ----------------------------------------------------------------------------- timing
class StageTimer:
    """Wall time of named functions, collected by wrappers patched into modules."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = defaultdict(float)

    def wrap(self, stage: str, function):
        def timed(*arguments, **keywords):
            start = time.perf_counter()
            try:
                return function(*arguments, **keywords)
            finally:
                self.seconds[stage] += time.perf_counter() - start

        return timed

    @contextlib.contextmanager
    def patched(self, targets: list[tuple[object, str, str]]):
        """Replace ``module.attribute`` by a timed wrapper (stage name) for the block."""
        originals = [
            (module, attribute, getattr(module, attribute)) for module, attribute, _ in targets
        ]
        try:
            for module, attribute, stage in targets:
                setattr(module, attribute, self.wrap(stage, getattr(module, attribute)))
            yield self
        finally:
            for module, attribute, original in originals:
                setattr(module, attribute, original)


#: Where ``simulate`` spends its time: (module, global name, stage).
SIMULATE_STAGES = [
    (build_module, "compose", "composition"),
    (build_module, "build_case", "case building"),
    (build_module, "run", "run"),
    (simulate_module, "static_initial_state", "initial state"),
    (simulate_module, "pack_parameters", "parameter packing"),
    (simulate_module, "integrate_dopri5", "integration"),
    (simulate_module, "integrate_rk4", "integration"),
    (simulate_module, "_reduce", "post-processing"),
]


def timed_call(function, *arguments):
    """``(seconds, result)`` of one call."""
    start = time.perf_counter()
    result = function(*arguments)
    return time.perf_counter() - start, result


@dataclass
class SimulateTiming:
    """Repeated timings of ``hammerstudy.simulate`` and the split of one call."""

    totals_s: list[float]
    stages_s: dict[str, float]  # medians over the instrumented repeats
    result: object

    @property
    def median_s(self) -> float:
        return statistics.median(self.totals_s)

    @property
    def fastest_s(self) -> float:
        return min(self.totals_s)


def time_simulate(overrides: list[str], repeats: int) -> SimulateTiming:
    """Median wall time of ``simulate(overrides)`` (already warmed up) and its split.

    The clean repeats run first; the instrumented ones (timing wrappers around the
    stages) follow, so the wrappers cannot affect the headline figure.
    """
    totals = []
    result = None
    for _ in range(repeats):
        seconds, result = timed_call(hammerstudy.simulate, overrides)
        totals.append(seconds)
    stage_samples: dict[str, list[float]] = defaultdict(list)
    for _ in range(repeats):
        timer = StageTimer()
        with timer.patched(SIMULATE_STAGES):
            seconds, _ = timed_call(hammerstudy.simulate, overrides)
        stage_samples["total"].append(seconds)
        for stage, stage_seconds in timer.seconds.items():
            stage_samples[stage].append(stage_seconds)
    stages = {stage: statistics.median(values) for stage, values in stage_samples.items()}
    return SimulateTiming(totals, stages, result)


def first_call_in_fresh_process(overrides: list[str], empty_numba_cache: bool) -> dict:
    """Import and first-``simulate`` times in a new interpreter (optionally with an
    empty numba cache directory, i.e. a true first compilation)."""
    code = (
        "import json, time\n"
        "start = time.perf_counter()\n"
        "import hammerstudy\n"
        "imported = time.perf_counter()\n"
        f"hammerstudy.simulate({overrides!r})\n"
        "done = time.perf_counter()\n"
        "print(json.dumps({'import_s': imported - start, 'first_call_s': done - imported}))\n"
    )
    environment = dict(os.environ)
    with tempfile.TemporaryDirectory(prefix="hammerstudy-numba-cache-") as cache_directory:
        if empty_numba_cache:
            environment["NUMBA_CACHE_DIR"] = cache_directory
        completed = subprocess.run(
            [sys.executable, "-c", code],
            env=environment,
            capture_output=True,
            text=True,
            check=True,
        )
    return json.loads(completed.stdout.strip().splitlines()[-1])


# ------------------------------------------------------------------ the SciPy baseline
@dataclass
class Problem:
    """The packed kernel arrays, initial state and sampling grid of one case, built
    exactly as :func:`hammerstudy.study.simulate.run` builds them."""

    case: object
    initial_state: np.ndarray
    parameters: np.ndarray
    hand_inverse_mass: np.ndarray
    hand_stiffness: np.ndarray
    hand_damping: np.ndarray
    end_time_s: float
    measure_start_s: float
    sample_times_s: np.ndarray
    sample_step_s: float
    samples_per_revolution: int
    measured_revolutions: int
    revolution_s: float

    @property
    def state_count(self) -> int:
        return self.initial_state.size

    @property
    def window(self) -> slice:
        """The measured revolutions within the sample arrays (closing sample left out)."""
        return slice(0, self.measured_revolutions * self.samples_per_revolution)


def build_problem(overrides: list[str]) -> Problem:
    case = build_module.build_case(build_module.compose(overrides))
    if case.settings.record != "measured" or case.settings.initial_state != "static":
        raise ValueError("the baseline reproduces run() for record=measured, static start only")
    initial = simulate_module.static_initial_state(case.tool, case.workpiece, case.hand)
    parameters, inverse_mass, stiffness, damping = pack_parameters(
        case.tool,
        case.workpiece,
        case.hand,
        handle_reference_m=initial.handle_reference_m,
        crank_phase_rad=initial.crank_phase_rad,
    )
    total, measured, per_revolution, step = simulate_module._revolution_grid(
        case.tool, case.settings
    )
    revolution = case.tool.revolution_s
    end_time = total * revolution
    measure_start = (total - measured) * revolution
    sample_count = int(round((end_time - measure_start) / step)) + 1
    return Problem(
        case=case,
        initial_state=np.ascontiguousarray(initial.state, dtype=np.float64),
        parameters=parameters,
        hand_inverse_mass=inverse_mass,
        hand_stiffness=stiffness,
        hand_damping=damping,
        end_time_s=end_time,
        measure_start_s=measure_start,
        sample_times_s=measure_start + step * np.arange(sample_count),
        sample_step_s=step,
        samples_per_revolution=per_revolution,
        measured_revolutions=measured,
        revolution_s=revolution,
    )


@contextlib.contextmanager
def pure_python_kernel():
    """Make ``rhs.py_func`` and ``switches.py_func`` pure Python: inside them the
    module-level ``orifice_open_fraction`` is numba's dispatcher, swapped here for its
    original Python function (restored on exit)."""
    compiled = kernel_hammer.orifice_open_fraction
    kernel_hammer.orifice_open_fraction = compiled.py_func
    try:
        for function in (kernel_hammer.rhs.py_func, kernel_hammer.switches.py_func):
            compiled_names = [
                name
                for name in function.__code__.co_names
                if isinstance(vars(kernel_hammer).get(name), numba.core.dispatcher.Dispatcher)
            ]
            if compiled_names:
                raise RuntimeError(f"{function.__name__} still calls compiled {compiled_names}")
        yield
    finally:
        kernel_hammer.orifice_open_fraction = compiled


class PythonRightHandSide:
    """``f(t, y)`` for SciPy around the kernel's Python right-hand side; counts calls."""

    def __init__(self, problem: Problem) -> None:
        self.problem = problem
        self.derivative = np.empty(problem.state_count)
        self.auxiliary = np.empty(int(kernel_hammer.A.SIZE))
        self.work = np.empty(max(problem.hand_inverse_mass.shape[0], 1))
        self.function = kernel_hammer.rhs.py_func
        self.calls = 0

    def evaluate(self, time_s, state):
        """Fill ``self.derivative`` and ``self.auxiliary`` at ``(time_s, state)``."""
        problem = self.problem
        self.function(
            time_s,
            state,
            problem.parameters,
            problem.hand_inverse_mass,
            problem.hand_stiffness,
            problem.hand_damping,
            self.derivative,
            self.auxiliary,
            self.work,
        )

    def __call__(self, time_s, state):
        self.calls += 1
        self.evaluate(time_s, state)
        return self.derivative.copy()  # SciPy keeps the returned arrays


def scipy_tolerances(problem: Problem, rtol: float) -> tuple[np.ndarray, np.ndarray]:
    """``(rtol, atol)`` vectors that give SciPy the error norm of our DOPRI5 at ``rtol``.

    Ours: ``e_i / (rtol (scale_i + weight_i max|y_i|))``; SciPy: ``e_i / (atol_i +
    rtol_i max|y_i|)``. So ``atol = rtol scale`` and ``rtol_i = rtol weight_i``
    (weight 1 for pressure and density, 0 elsewhere), floored at SciPy's minimum
    ``100 eps``.
    """
    hand_count = (problem.state_count - kernel_hammer.N_TOOL_STATES) // 2
    scale, relative_weight = simulate_module._error_scales(hand_count)
    relative = np.maximum(rtol * relative_weight, 100.0 * np.finfo(float).eps)
    return relative, rtol * scale


@dataclass
class BaselineRun:
    """One SciPy solve: timings, call counts and the metrics from ``_reduce``."""

    method: str
    integration_s: float
    sampling_s: float
    reduction_s: float
    integration_calls: int
    sampling_calls: int
    jacobian_evaluations: int
    metrics: dict[str, float]
    regime: str
    states: np.ndarray = field(repr=False)

    @property
    def total_s(self) -> float:
        return self.integration_s + self.sampling_s + self.reduction_s


def extremes(derivatives: np.ndarray, auxiliary: np.ndarray) -> np.ndarray:
    """The ``peaks`` array of the integrators (:class:`PEAK`) over the given points."""
    peaks = np.empty(int(PEAK.SIZE))
    bit, body = derivatives[:, kernel_hammer.S.V_BIT], derivatives[:, kernel_hammer.S.V_BODY]
    peaks[PEAK.BIT_ACC_MAX], peaks[PEAK.BIT_ACC_MIN] = bit.max(), bit.min()
    peaks[PEAK.BODY_ACC_MAX], peaks[PEAK.BODY_ACC_MIN] = body.max(), body.min()
    peaks[PEAK.CUTTING_MAX] = auxiliary[:, kernel_hammer.A.F_CUTTING].max()
    return peaks


def run_scipy_baseline(problem: Problem, method: str, rtol: float) -> BaselineRun:
    """Integrate with ``solve_ivp(method)`` and reduce the samples to our metrics.

    As in ours, the states on the sampling grid come from the dense output, and the
    extremes of the bit and body accelerations and the cutting force are taken over
    the samples and the step ends in the measured window.
    """
    right_hand_side = PythonRightHandSide(problem)
    relative_tolerance, absolute_tolerance = scipy_tolerances(problem, rtol)
    settings = problem.case.settings
    with pure_python_kernel():
        start = time.perf_counter()
        solution = solve_ivp(
            right_hand_side,
            (0.0, problem.end_time_s),
            problem.initial_state.copy(),
            method=method,
            dense_output=True,
            rtol=relative_tolerance,
            atol=absolute_tolerance,
            max_step=settings.max_step_s,
            first_step=1e-6,  # as ours (h_init in run())
        )
        if solution.status != 0:
            raise RuntimeError(f"solve_ivp {method} failed: {solution.message}")
        states = np.ascontiguousarray(solution.sol(problem.sample_times_s).T)
        integration_s = time.perf_counter() - start
        integration_calls = right_hand_side.calls

        # the sampling pass of ours (_sample): derivatives and aux at every sample and
        # step end, contact onsets from sign changes of the switching functions
        start = time.perf_counter()
        sample_count = states.shape[0]
        derivatives = np.empty_like(states)
        auxiliary = np.empty((sample_count, int(kernel_hammer.A.SIZE)))
        switching = np.empty((sample_count, kernel_hammer.N_SWITCHES))
        switch_function = kernel_hammer.switches.py_func
        for index in range(sample_count):
            right_hand_side.evaluate(problem.sample_times_s[index], states[index])
            derivatives[index] = right_hand_side.derivative
            auxiliary[index] = right_hand_side.auxiliary
            switch_function(states[index], problem.parameters, switching[index])
        step_ends = np.flatnonzero(solution.t > problem.measure_start_s)
        step_derivatives = np.empty((step_ends.size, problem.state_count))
        step_auxiliary = np.empty((step_ends.size, int(kernel_hammer.A.SIZE)))
        for row, index in enumerate(step_ends):
            right_hand_side.evaluate(solution.t[index], solution.y[:, index])
            step_derivatives[row] = right_hand_side.derivative
            step_auxiliary[row] = right_hand_side.auxiliary
        peaks = extremes(
            np.vstack([derivatives, step_derivatives]), np.vstack([auxiliary, step_auxiliary])
        )
        statistics_array = np.zeros(int(STAT.SIZE))
        onset_times = np.empty(0)
        for switch, stat_index in (
            (0, STAT.STRIKER_BOLT_ONSETS),
            (1, STAT.BOLT_BIT_ONSETS),
            (2, STAT.BOLT_BODY_ONSETS),
        ):
            values = switching[:, switch]
            onsets = np.flatnonzero((values[:-1] <= 0.0) & (values[1:] > 0.0)) + 1
            statistics_array[stat_index] = onsets.size
            if switch == 0:
                onset_times = problem.sample_times_s[onsets]
        sampling_s = time.perf_counter() - start

    start = time.perf_counter()
    metrics, regime = simulate_module._reduce(
        states,
        derivatives,
        auxiliary,
        problem.window,
        problem.samples_per_revolution,
        problem.sample_step_s,
        statistics_array,
        onset_times,
        peaks,
        problem.measured_revolutions,
        problem.revolution_s,
        problem.case.hand,
        settings,
    )
    reduction_s = time.perf_counter() - start
    return BaselineRun(
        method=method,
        integration_s=integration_s,
        sampling_s=sampling_s,
        reduction_s=reduction_s,
        integration_calls=integration_calls,
        sampling_calls=sample_count,
        jacobian_evaluations=int(solution.njev),
        metrics=metrics,
        regime=regime,
        states=states,
    )


# ----------------------------------------------------------------- per-call RHS costs
_AUXILIARY_SIZE = int(kernel_hammer.A.SIZE)
_BIT_VELOCITY = int(kernel_hammer.S.V_BIT)


@numba.njit(cache=False)
def _evaluate_compiled_rhs(times, states, parameters, inverse_mass, stiffness, damping, repeats):
    """Call the compiled ``rhs`` at every sample, ``repeats`` times; returns a checksum."""
    derivative = np.empty(states.shape[1])
    auxiliary = np.empty(_AUXILIARY_SIZE)
    work = np.empty(max(inverse_mass.shape[0], 1))
    checksum = 0.0
    for _ in range(repeats):
        for index in range(states.shape[0]):
            kernel_hammer.rhs(
                times[index],
                states[index],
                parameters,
                inverse_mass,
                stiffness,
                damping,
                derivative,
                auxiliary,
                work,
            )
            checksum += derivative[_BIT_VELOCITY]
    return checksum


def rhs_microseconds(problem: Problem, states: np.ndarray) -> tuple[float, float]:
    """Cost of one right-hand-side call [µs], compiled and pure Python (the SciPy
    wrapper included), over the measured samples of our run."""
    times = problem.sample_times_s
    states = np.ascontiguousarray(states)  # one sample per row, as the integrators pass it
    arguments = (
        times,
        states,
        problem.parameters,
        problem.hand_inverse_mass,
        problem.hand_stiffness,
        problem.hand_damping,
    )
    _evaluate_compiled_rhs(*arguments, 1)  # compile
    repeats = 20
    start = time.perf_counter()
    _evaluate_compiled_rhs(*arguments, repeats)
    compiled_us = (time.perf_counter() - start) / (repeats * states.shape[0]) * 1e6

    right_hand_side = PythonRightHandSide(problem)
    subset = range(0, states.shape[0], max(states.shape[0] // 5000, 1))
    with pure_python_kernel():
        start = time.perf_counter()
        for index in subset:
            right_hand_side(times[index], states[index])
        python_us = (time.perf_counter() - start) / len(subset) * 1e6
    return compiled_us, python_us


# ------------------------------------------------------------------------ measurements
@dataclass
class Comparison:
    """One row of the comparison: a method, its times for 1 s simulated and its metrics
    next to those of our solver on the same span."""

    method: str
    short_name: str
    total_s: float
    integration_s: float
    rhs_calls: float
    rhs_calls_note: str
    metrics: dict[str, float]
    regime: str
    reference_metrics: dict[str, float]

    def largest_difference(self) -> tuple[float, str]:
        """Largest relative difference over the physical metrics [%] and its metric."""
        return max(
            (relative_difference(self.metrics[name], self.reference_metrics[name]) * 100.0, name)
            for name in compared_metric_names(self.reference_metrics)
            if name in self.metrics
        )


@dataclass
class Measurements:
    """Everything one benchmark run measured."""

    repeats: int
    rk4_repeats: int
    first_call_s: float
    cold_start: dict | None
    ours: SimulateTiming
    rk4: SimulateTiming
    converged: SimulateTiming
    problem: Problem
    baseline_problem: Problem
    baseline_reference: object  # our SimulationResult over the baseline span
    baseline_time_scale: float
    baselines: list[BaselineRun]
    compiled_rhs_us: float
    python_rhs_us: float
    scipy_rtol: float

    @property
    def ours_result(self):
        return self.ours.result

    def comparisons(self) -> list[Comparison]:
        ours = self.ours_result
        scale = self.baseline_time_scale
        rows = [
            Comparison(
                "ours: hs.simulate (DOPRI5, compiled)",
                "ours",
                self.ours.median_s,
                self.ours.stages_s["integration"],
                ours.stats["rhs_calls"],
                "",
                ours.metrics,
                ours.regime,
                ours.metrics,
            )
        ]
        for baseline in self.baselines:
            note = " (scaled)" if scale != 1.0 else ""
            if baseline.jacobian_evaluations:
                note += f", incl. {baseline.jacobian_evaluations} FD Jacobians"
            rows.append(
                Comparison(
                    f"solve_ivp {baseline.method} (Python RHS)",
                    baseline.method,
                    baseline.total_s,
                    baseline.integration_s,
                    baseline.integration_calls * scale,
                    note,
                    baseline.metrics,
                    baseline.regime,
                    self.baseline_reference.metrics,
                )
            )
        rk4 = self.rk4.result
        rows.append(
            Comparison(
                "RK4 fixed 1e-6 s: hs.simulate solver=rk4",
                "RK4 1e-6",
                self.rk4.median_s,
                self.rk4.stages_s["integration"],
                rk4.stats["rhs_calls"],
                "",
                rk4.metrics,
                rk4.regime,
                ours.metrics,
            )
        )
        converged = self.converged.result
        rows.append(
            Comparison(
                f"ours at sim.rtol={CONVERGED_RTOL:g} (converged reference)",
                f"ours {CONVERGED_RTOL:g}",
                self.converged.median_s,
                self.converged.stages_s["integration"],
                converged.stats["rhs_calls"],
                "",
                converged.metrics,
                converged.regime,
                ours.metrics,
            )
        )
        return rows


def measure(quick: bool, repeats: int, scipy_rtol: float | None) -> Measurements:
    """Run every measurement, in sequence (nothing runs in parallel)."""
    baseline_seconds = QUICK_BASELINE_SECONDS if quick else SIMULATED_SECONDS

    # 1. ours: the first call of this process, then the warm timings and their split
    first_call_s, _ = timed_call(hammerstudy.simulate, NOMINAL_OVERRIDES)
    ours = time_simulate(NOMINAL_OVERRIDES, repeats)
    cold_start = None if quick else first_call_in_fresh_process(NOMINAL_OVERRIDES, True)
    problem = build_problem(NOMINAL_OVERRIDES)
    compiled_rhs_us, python_rhs_us = rhs_microseconds(problem, ours.result.states)

    # 2. SciPy baselines, with --quick over a shorter span (ours rerun on that span)
    if baseline_seconds == SIMULATED_SECONDS:
        baseline_problem, baseline_reference = problem, ours.result
    else:
        baseline_overrides = span_overrides(baseline_seconds)
        baseline_problem = build_problem(baseline_overrides)
        baseline_reference = hammerstudy.simulate(baseline_overrides)
    time_scale = SIMULATED_SECONDS / baseline_problem.end_time_s
    if baseline_seconds == SIMULATED_SECONDS:
        time_scale = 1.0  # the span is 1 s rounded down to whole revolutions, as ours
    if scipy_rtol is None:
        scipy_rtol = baseline_problem.case.settings.rtol  # the same tolerance as ours
    baselines = [
        run_scipy_baseline(baseline_problem, method, scipy_rtol) for method in ("RK45", "LSODA")
    ]
    for baseline in baselines:
        baseline.integration_s *= time_scale
        baseline.sampling_s *= time_scale
        baseline.reduction_s *= time_scale

    # 3. fixed-step RK4 at 1e-6 s through simulate (warmed up on a short span)
    hammerstudy.simulate(["sim.duration_s=0.05", "sim.measure_s=0.02", "solver=rk4"])
    rk4_repeats = max(repeats // 2, 3)
    rk4 = time_simulate([*NOMINAL_OVERRIDES, "solver=rk4"], rk4_repeats)
    if rk4.result.info["config"]["sim"]["method"] != "rk4":
        raise RuntimeError("solver=rk4 did not select the RK4 integrator")

    # 4. the accuracy reference: ours at a tolerance where the metrics have converged
    converged = time_simulate([*NOMINAL_OVERRIDES, f"sim.rtol={CONVERGED_RTOL:g}"], 5)

    return Measurements(
        repeats=repeats,
        rk4_repeats=rk4_repeats,
        first_call_s=first_call_s,
        cold_start=cold_start,
        ours=ours,
        rk4=rk4,
        converged=converged,
        problem=problem,
        baseline_problem=baseline_problem,
        baseline_reference=baseline_reference,
        baseline_time_scale=time_scale,
        baselines=baselines,
        scipy_rtol=scipy_rtol,
        compiled_rhs_us=compiled_rhs_us,
        python_rhs_us=python_rhs_us,
    )


# ---------------------------------------------------------------------------- output
def relative_difference(value: float, reference: float) -> float:
    if reference == 0.0:
        return 0.0 if value == 0.0 else math.inf
    return abs(value - reference) / abs(reference)


def machine_information() -> list[str]:
    cpu_model = platform.processor() or "unknown"
    with contextlib.suppress(OSError), open("/proc/cpuinfo") as cpuinfo:
        for line in cpuinfo:
            if line.startswith("model name"):
                cpu_model = line.split(":", 1)[1].strip()
                break
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:
        usable = os.cpu_count()
    threads = ", ".join(
        f"{name}={os.environ[name]}"
        for name in (
            "OMP_NUM_THREADS",
            "OPENBLAS_NUM_THREADS",
            "MKL_NUM_THREADS",
            "NUMBA_NUM_THREADS",
        )
    )
    return [
        f"CPU: {cpu_model}; {os.cpu_count()} logical CPUs, {usable} usable by this process",
        f"load average (1, 5, 15 min) at start: {load_average()}",
        f"Python {platform.python_version()} on {platform.platform()}",
        f"numba {numba.__version__}, numpy {np.__version__}, scipy {scipy.__version__}, "
        f"hammerstudy {hammerstudy.__version__}",
        f"threads pinned: {threads}",
        f"run started {time.strftime('%Y-%m-%d %H:%M:%S %Z')}",
    ]


def load_average() -> str:
    return ", ".join(f"{value:.2f}" for value in os.getloadavg())


def print_table(headers: list[str], rows: list[list[str]]) -> None:
    """A plain-text table: first column left-aligned, the others right-aligned."""
    widths = [
        max(len(headers[column]), *(len(row[column]) for row in rows))
        for column in range(len(headers))
    ]

    def line(cells: list[str]) -> str:
        return "  ".join(
            cell.ljust(width) if column == 0 else cell.rjust(width)
            for column, (cell, width) in enumerate(zip(cells, widths, strict=True))
        ).rstrip()

    print(line(headers))
    print("  ".join("-" * width for width in widths))
    for row in rows:
        print(line(row))


def seconds_text(seconds: float) -> str:
    """Four significant-ish decimals below a second, three above."""
    return f"{seconds:.4f}" if seconds < 1.0 else f"{seconds:.3f}"


def verdict(met: bool) -> str:
    return "MET" if met else "NOT MET"


def print_span(measurements: Measurements) -> None:
    problem = measurements.problem
    revolutions = int(round(problem.end_time_s / problem.revolution_s))
    print(
        f"Simulated span: {problem.end_time_s:.6f} s = {revolutions} crank revolutions "
        f"(1 s rounded down to whole revolutions), metrics over the last "
        f"{problem.measured_revolutions}; {problem.sample_times_s.size:,} samples at "
        f"{1.0 / problem.sample_step_s:.1f} Hz; regime of our run: "
        f"{measurements.ours_result.regime}"
    )
    ours_rtol = measurements.problem.case.settings.rtol
    print(
        f"Tolerances: ours rtol = {ours_rtol:g}; SciPy rtol = {measurements.scipy_rtol:g} "
        "with the same error norm (atol = rtol * scale and relative control on P_UC and "
        "rho_UC only, as _error_scales), max_step and first step as ours"
    )
    if measurements.baseline_time_scale != 1.0:
        span = measurements.baseline_problem.end_time_s
        print(
            f"--quick: the SciPy baselines ran over {span:.6f} s simulated; their times "
            "and call counts are scaled by "
            f"{measurements.baseline_time_scale:.3f} to 1 s, their metrics compared with our "
            f"solver over the same short span."
        )
    print()


def print_comparison(measurements: Measurements) -> None:
    comparisons = measurements.comparisons()
    ours = comparisons[0]
    rows = []
    for comparison in comparisons:
        if comparison is ours:
            difference = "0 (reference)"
        else:
            value, metric = comparison.largest_difference()
            difference = f"{value:.3f} ({metric})"
        rows.append(
            [
                comparison.method,
                seconds_text(comparison.total_s),
                seconds_text(comparison.integration_s),
                f"{comparison.total_s / ours.total_s:.1f}",
                f"{comparison.integration_s / ours.integration_s:.1f}",
                f"{comparison.rhs_calls:,.0f}{comparison.rhs_calls_note}",
                difference,
            ]
        )
    print("Comparison (1 s simulated; time ratios: method / ours, larger = ours faster)")
    print_table(
        [
            "method",
            "wall [s]",
            "integration [s]",
            "ratio (wall)",
            "ratio (integration)",
            "RHS evaluations",
            "max metric diff vs ours [%]",
        ],
        rows,
    )
    print(
        f"  wall: ours and RK4 the whole simulate call, composition to metrics (median of "
        f"{measurements.repeats} resp. {measurements.rk4_repeats} warm calls); SciPy: "
        "solve_ivp + sampling pass (Python RHS at every sample) + _reduce, from the packed "
        "arrays (no configuration composition), one run each."
    )
    print(
        "  integration: ours integrate_dopri5 / integrate_rk4 (dense output and the RHS at "
        "every sample included); SciPy the solve_ivp call and its dense output on the grid."
    )
    print(
        "  RHS evaluations: inside the integrator (SciPy: every call of fun, finite-difference "
        f"Jacobians included), not the {measurements.problem.sample_times_s.size:,} "
        "sample-point evaluations."
    )
    print()

    rows = []
    for comparison in comparisons:
        rows.append(
            [
                comparison.method,
                f"{comparison.total_s * 1e3:.1f}",
                f"{comparison.integration_s * 1e3:.1f}",
                f"{comparison.integration_s / comparison.rhs_calls * 1e6:.3f}",
            ]
        )
    print("Absolute figures")
    print_table(
        [
            "method",
            "wall ms / simulated s",
            "integration ms / simulated s",
            "integration µs / RHS call",
        ],
        rows,
    )
    print(
        f"  one RHS call alone: compiled {measurements.compiled_rhs_us:.3f} µs, pure Python "
        f"{measurements.python_rhs_us:.1f} µs (SciPy wrapper and copy included): "
        f"{measurements.python_rhs_us / measurements.compiled_rhs_us:.0f}x"
    )
    print()


def print_split(measurements: Measurements) -> None:
    stages = measurements.ours.stages_s
    total = stages["total"]
    inside_run = ("initial state", "parameter packing", "integration", "post-processing")
    run_rest = stages["run"] - sum(stages.get(stage, 0.0) for stage in inside_run)
    simulate_rest = total - sum(stages[stage] for stage in ("composition", "case building", "run"))
    split = [
        ("configuration composition (Hydra compose)", stages["composition"]),
        ("case building (validation, dataclasses, config hash)", stages["case building"]),
        ("static initial state", stages["initial state"]),
        ("parameter packing", stages["parameter packing"]),
        ("integration (integrate_dopri5, sampling included)", stages["integration"]),
        ("post-processing (_reduce: metrics, regime)", stages["post-processing"]),
        ("rest of run() (allocation, result)", run_rest),
        ("rest of simulate()", simulate_rest),
        ("total (instrumented call)", total),
    ]
    print(f"Our simulate call, split (medians of {measurements.repeats} instrumented calls)")
    print_table(
        ["stage", "ms", "share [%]"],
        [[name, f"{seconds * 1e3:.2f}", f"{seconds / total * 100:.1f}"] for name, seconds in split],
    )
    result = measurements.ours_result
    print(
        f"  post-processing share: {stages['post-processing'] / total * 100:.1f} % of the "
        f"whole call, {stages['post-processing'] / stages['run'] * 100:.1f} % of run()"
    )
    print(
        f"  our integrator: {result.stats['accepted_steps']:,.0f} accepted, "
        f"{result.stats['rejected_steps']:,.0f} rejected steps, "
        f"{result.stats['event_retries']:,.0f} steps cut short at a switch"
    )
    print(
        f"  first call in this process (numba cache as found on disk): "
        f"{measurements.first_call_s:.3f} s"
    )
    if measurements.cold_start is not None:
        print(
            f"  first call in a fresh process with an empty numba cache (true compile): "
            f"{measurements.cold_start['first_call_s']:.2f} s, after an import of "
            f"{measurements.cold_start['import_s']:.2f} s"
        )
    print(
        "  warm calls (ours) [s]: "
        + ", ".join(f"{seconds:.4f}" for seconds in measurements.ours.totals_s)
        + f"; median {measurements.ours.median_s:.4f}, fastest {measurements.ours.fastest_s:.4f}"
    )
    print()


def _metric_cell(name: str, metrics: dict, reference: dict) -> str:
    if name not in metrics:
        return "-"
    if name in COUNTED_METRICS:
        return "=" if metrics[name] == reference[name] else f"{metrics[name]:g}"
    if name in DIAGNOSTIC_METRICS:
        return f"{metrics[name]:.4g}"
    return f"{relative_difference(metrics[name], reference[name]) * 100:.3f}"


def print_metrics(measurements: Measurements) -> None:
    ours = measurements.ours_result
    references = [("ours", ours)]
    if measurements.baseline_time_scale != 1.0:
        span = measurements.baseline_problem.end_time_s
        references = [
            ("ours (1 s)", ours),
            (f"ours ({span:.3f} s)", measurements.baseline_reference),
        ]
    others = measurements.comparisons()[1:]
    rows = []
    for name in (*compared_metric_names(ours.metrics), *COUNTED_METRICS, *DIAGNOSTIC_METRICS):
        if name not in ours.metrics:
            continue
        rows.append(
            [name]
            + [f"{reference.metrics[name]:.6g}" for _, reference in references]
            + [_metric_cell(name, other.metrics, other.reference_metrics) for other in others]
        )
    rows.append(
        ["regime"]
        + [reference.regime for _, reference in references]
        + [other.regime for other in others]
    )
    print("Metrics: ours, and the others' relative difference to ours on the same span [%]")
    print_table(
        ["metric"] + [label for label, _ in references] + [other.short_name for other in others],
        rows,
    )
    print("  counts: '=' when equal to ours, else the value; cycle diagnostics: the value itself")
    for baseline in measurements.baselines:
        largest = np.max(np.abs(baseline.states - measurements.baseline_reference.states), axis=0)
        print(
            f"  solve_ivp {baseline.method}: largest state difference to ours over the samples: "
            f"P_UC {largest[kernel_hammer.S.PRESSURE]:.3g} Pa, striker velocity "
            f"{largest[kernel_hammer.S.V_STRIKER]:.3g} m/s, body position "
            f"{largest[kernel_hammer.S.Z_BODY] * 1e6:.3g} µm"
        )
    print()


def print_targets(measurements: Measurements) -> None:
    comparisons = measurements.comparisons()
    ours = comparisons[0]
    rk45 = next(row for row in comparisons if row.short_name == "RK45")
    run_s = measurements.ours.stages_s["run"]
    print("Targets of the issue (reported, not asserted)")
    print(
        f"  whole simulate call for 1 s <= {TARGET_SIMULATE_SECONDS:g} s on one core: "
        f"median {ours.total_s:.4f} s (fastest {measurements.ours.fastest_s:.4f} s) -> "
        f"{verdict(ours.total_s <= TARGET_SIMULATE_SECONDS)} "
        f"(run() alone, without composition: {run_s:.4f} s -> "
        f"{verdict(run_s <= TARGET_SIMULATE_SECONDS)})"
    )
    speedups = [
        ("whole simulate call vs the solve_ivp call", rk45.integration_s / ours.total_s),
        ("whole simulate call vs solve_ivp + sampling + _reduce", rk45.total_s / ours.total_s),
        ("run() vs the solve_ivp call", rk45.integration_s / run_s),
        ("integration vs integration", rk45.integration_s / ours.integration_s),
    ]
    print(f"  >= {TARGET_SPEEDUP_OVER_RK45:g}x faster than solve_ivp RK45 with Python RHS:")
    for label, speedup in speedups:
        print(f"    {label}: {speedup:.1f}x -> {verdict(speedup >= TARGET_SPEEDUP_OVER_RK45)}")
    print(f"  metric difference to ours <= {TARGET_METRIC_DIFFERENCE_PERCENT:g} %:")
    for row in comparisons[1:-1]:
        value, metric = row.largest_difference()
        print(
            f"    {row.short_name}: {value:.3f} % ({metric}) -> "
            f"{verdict(value <= TARGET_METRIC_DIFFERENCE_PERCENT)}"
        )
    converged = comparisons[-1].metrics
    # the rows computed over the 1 s span (with --quick the SciPy rows are not)
    against = [row for row in comparisons[:-1] if row.reference_metrics is ours.metrics]
    parts = []
    for row in against:
        value, metric = max(
            (relative_difference(row.metrics[name], converged[name]) * 100.0, name)
            for name in compared_metric_names(converged)
            if name in row.metrics
        )
        parts.append(f"{row.short_name} {value:.3f} % ({metric})")
    print(
        f"  for information, against the converged reference (ours at rtol "
        f"{CONVERGED_RTOL:g}), 1 s span: " + "; ".join(parts)
    )
    print(f"  load average (1, 5, 15 min) at end: {load_average()}")


# ------------------------------------------------------------------------------ main
def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--quick",
        action="store_true",
        help=f"SciPy baselines over {QUICK_BASELINE_SECONDS:g} s simulated "
        "(scaled to 1 s), fewer repeats, no cold-compile measurement",
    )
    parser.add_argument(
        "--repeats",
        type=int,
        default=None,
        help="repeats of the simulate timings (default 7, with --quick 5)",
    )
    parser.add_argument(
        "--scipy-rtol",
        type=float,
        default=None,
        help="relative tolerance of the SciPy baselines (default: ours, "
        "sim.rtol); the error norm stays matched to ours",
    )
    options = parser.parse_args(argv)
    repeats = options.repeats or (5 if options.quick else 7)
    if repeats < 5:
        parser.error("--repeats must be at least 5")

    print(
        f"hammerstudy solver benchmark: nominal configuration, {SIMULATED_SECONDS:g} s "
        f"simulated ({' '.join(NOMINAL_OVERRIDES)})"
    )
    for line in machine_information():
        print("  " + line)
    print()
    measurements = measure(options.quick, repeats, options.scipy_rtol)
    print_span(measurements)
    print_comparison(measurements)
    print_split(measurements)
    print_metrics(measurements)
    print_targets(measurements)


if __name__ == "__main__":
    main()
