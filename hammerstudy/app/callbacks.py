"""Hydra callbacks: collect a sweep's Parquet parts into ``results.parquet`` at its end."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback
from omegaconf import DictConfig

log = logging.getLogger("hammerstudy")

__all__ = ["CollectSweep", "collect_sweep"]


def collect_sweep(sweep_dir: Path, swept: list[str] | None = None) -> Path:
    """Collect the store of a sweep directory and write its line-plot report."""
    from ..study.store import RunStore

    store = RunStore(sweep_dir)
    path = store.collect()
    frame = store.read()
    failed = int((frame["status"] == "failed").sum()) if len(frame) else 0
    log.info("collected %d runs (%d failed) into %s", len(frame), failed, path)
    if swept and len(frame):
        _sweep_report(sweep_dir, frame, swept)
    return path


#: The metrics a sweep report plots, when the runs have them.
SWEEP_METRICS = (
    "handle_acc_hw_rms_m_s2",
    "handle_acc_rms_m_s2",
    "cutting_force_peak_n",
    "bit_acc_rms_m_s2",
    "p_uc_max_pa",
    "blow_energy_j",
    "impact_power_w",
)


def _sweep_report(sweep_dir: Path, frame, swept: list[str]) -> None:
    from ..report.grid import write_grid_report

    groups = [f"group.{k}" for k in swept if f"group.{k}" in frame.columns]
    factors = [f"cfg.{k}" for k in swept if f"cfg.{k}" in frame.columns]
    metrics = [m for m in SWEEP_METRICS if m in frame.columns]
    if not factors and groups:
        # only options swept (hav=a,b,c): the first option group is the axis
        factors, groups = groups[:1], groups[1:]
    if factors and metrics:
        write_grid_report(
            sweep_dir,
            frame,
            factors=factors,
            metrics=metrics,
            variant=groups or None,
            title=f"Sweep {sweep_dir.name}",
        )


class CollectSweep(Callback):
    """``on_multirun_end``: gather every job's part into the sweep's ``results.parquet``."""

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        from .errors import split_sweeps

        _, sweeps = split_sweeps(list(config.hydra.overrides.task))
        collect_sweep(Path(config.hydra.sweep.dir), [key.lstrip("+~") for key, _ in sweeps])
