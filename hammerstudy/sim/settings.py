"""Integration and measurement settings of one run (config group ``solver``, keys ``sim.*``).

Every field is declared once here, with its unit and range; the values are in
``hammerstudy/conf/solver/*.yaml`` and the Hydra schema is generated from this class.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..models.validation import check_declared, declared, positive

__all__ = ["SimulationSettings"]


@dataclass(frozen=True)
class SimulationSettings:
    """How one run integrates and what it measures (``sim.*``)."""

    method: str = declared("integrator", choices=("dopri5", "rk4"))
    duration_s: float = declared("simulated time, rounded down to whole crank revolutions",
                                 unit="s", low=0.0, high=120.0, open_low=True)
    measure_s: float = declared("metrics over the last whole revolutions of this span",
                                unit="s", low=0.0, high=120.0, open_low=True)
    rtol: float = declared("relative tolerance of the adaptive integrator on the scaled "
                           "state", low=1e-13, high=1e-2)
    max_step_s: float = declared("largest integration step", unit="s", low=0.0, high=1e-3,
                                 open_low=True)
    event_min_step_s: float = declared("step that crosses a located switch", unit="s",
                                       low=0.0, high=1e-5, open_low=True)
    rk4_step_s: float = declared("fixed step of sim.method=rk4", unit="s", low=0.0,
                                 high=1e-4, open_low=True)
    sample_rate_hz: float = declared("target sampling rate, made a whole number of samples "
                                     "per revolution", unit="Hz", low=5000.0, high=2e6)
    initial_state: str = declared("where a run starts", choices=("static", "continuation"))
    record: str = declared("span of the recorded series", choices=("measured", "full"))
    settle_tolerance: float = positive("per-revolution spread that still counts as settled",
                                       high=1.0)
    max_steps: int = declared("step limit of one integration", low=1000, high=10**9)
    max_wall_s: float = declared("wall-time limit of one run (0: none)", unit="s", low=0.0,
                                 high=86400.0)

    def __post_init__(self) -> None:
        check_declared(self, "sim")
        if self.measure_s > self.duration_s:
            raise ValueError(
                f"sim.measure_s = {self.measure_s:g} is out of range: must be <= sim.duration_s "
                f"= {self.duration_s:g} s"
            )
