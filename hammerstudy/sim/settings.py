"""Integration and steady-state settings of one run (config group ``solver``, keys ``sim.*``).

Every field is declared once here, with its unit and range; the values are in
``conf/solver/*.yaml`` and the Hydra schema is generated from this class.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..models.validation import check_declared, declared

__all__ = ["SimulationSettings", "STARTS", "DETECTION_WINDOW"]

#: Poincaré sections over which a period must repeat to be detected (the orbit's
#: detection, :mod:`hammerstudy.sim.orbit`, and a long run's, :mod:`hammerstudy.sim.long_run`).
DETECTION_WINDOW = 12

#: How a start begins (``sim.starts``): the static equilibrium with the crank at full
#: speed (the thesis's start); the settled nominal cycle of the same hand, glove and
#: solver (a continuation in the design parameters); the static equilibrium with the
#: crank speed ramped up from rest over ``sim.spin_up_s``, as a motor starts.
STARTS = ("static", "continuation", "spin_up")


@dataclass(frozen=True)
class SimulationSettings:
    """How one run integrates, reaches its steady state and measures it (``sim.*``)."""

    method: str = declared("integrator", choices=("dopri5", "rk4"))
    steady: str = declared(
        "how the measured cycle is reached: 'orbit' converges the periodic orbit by "
        "shooting; 'window' measures the last sim.measure_s of sim.duration_s",
        choices=("orbit", "window"))
    starts: tuple[str, ...] = declared(
        "starts run to their steady state; the first gives the metrics, all give "
        "attractor_count", choices=STARTS)
    transient_s: float = declared("transient integrated before the period is detected",
                                  unit="s", low=0.0, high=60.0, open_low=True)
    max_period_revs: int = declared("longest period of an orbit [crank revolutions]",
                                    low=1, high=24)
    orbit_tolerance: float = declared(
        "residual ||G_k(y) - y|| of a converged orbit in the kernel's scaled norm",
        low=1e-12, high=0.1)
    max_settle_s: float = declared(
        "longest transient plus shooting before the run falls back to a measured window",
        unit="s", low=0.0, high=600.0, open_low=True)
    mean_tolerance: float = declared(
        "relative 95 % half-width to which a non-periodic motion's long-run means are "
        "measured", low=0.0, high=1.0, open_low=True, open_high=True)
    max_measure_s: float = declared(
        "longest stationary span a non-periodic motion is measured over", unit="s",
        low=0.0, high=600.0, open_low=True)
    spin_up_s: float = declared("crank-speed ramp of the spin_up start", unit="s",
                                low=0.0, high=10.0, open_low=True)
    duration_s: float = declared("simulated time of sim.steady=window, rounded down to "
                                 "whole crank revolutions", unit="s", low=0.0, high=120.0,
                                 open_low=True)
    measure_s: float = declared("measured window (sim.steady=window, and the fallback "
                                "where no periodic orbit converges)", unit="s", low=0.0,
                                high=120.0, open_low=True)
    rtol: float = declared("relative tolerance of the adaptive integrator on the scaled "
                           "state", low=1e-13, high=1e-2)
    max_step_s: float = declared("largest integration step", unit="s", low=0.0, high=1e-3,
                                 open_low=True)
    rk4_step_s: float = declared("fixed step of sim.method=rk4", unit="s", low=0.0,
                                 high=1e-4, open_low=True)
    sample_rate_hz: float = declared("target sampling rate, made a whole number of samples "
                                     "per revolution", unit="Hz", low=5000.0, high=2e6)
    record: str = declared("span of the recorded series (sim.steady=window)",
                           choices=("measured", "full"))
    max_steps: int = declared("step limit of one integration", low=1000, high=10**9)
    max_wall_s: float = declared("wall-time limit of one run (0: none)", unit="s", low=0.0,
                                 high=86400.0)

    def __post_init__(self) -> None:
        check_declared(self, "sim")
        if self.measure_s > self.duration_s and self.steady == "window":
            raise ValueError(
                f"sim.measure_s = {self.measure_s:g} is out of range: must be <= sim.duration_s "
                f"= {self.duration_s:g} s"
            )
        if len(set(self.starts)) != len(self.starts):
            raise ValueError(f"sim.starts = {list(self.starts)} names a start twice: each of "
                             f"{', '.join(STARTS)} at most once")
