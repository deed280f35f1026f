"""The Hydra entry point: ``python -m hammerstudy [overrides]``.

Composes ``conf/config.yaml`` (tool, hand-arm, glove, workpiece and solver groups),
runs one simulation, prints its metrics beside the thesis's nominal values and writes
``metrics.json`` into the run directory that Hydra creates under ``outputs/``.
"""

from __future__ import annotations

import json
import logging
import sys
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from ..study.simulate import SimulationError
from .build import build_case, run_case
from .compose import CONF_DIR
from .schema import ConfigRangeError, register_schemas

log = logging.getLogger("hammerstudy")

#: The thesis's nominal values (MODEL.md §3), shown beside ours for the default run.
NOMINAL_THESIS = {
    "p_uc_max_pa": 483007.0,
    "p_uc_min_pa": 82049.0,
    "blow_frequency_hz": 30.5,
    "bit_acc_peak_down_m_s2": 8297.81,
    "bit_acc_peak_up_m_s2": 7398.40,
    "bit_acc_rms_m_s2": 975.55,
    "handle_acc_rms_m_s2": 18.74,
    "handle_acc_hw_rms_m_s2": 7.33,
    "handle_acc_peak_down_m_s2": 28.87,
    "handle_acc_peak_up_m_s2": 51.16,
    "cutting_force_peak_n": 3755.85,
}


def format_metrics(
    metrics: dict[str, float], regime: str, reference: dict[str, float] | None
) -> str:
    """A plain-text metrics table; with ``reference``, the thesis value and our error."""
    lines = [
        f"regime: {regime}",
        f"{'metric':34s} {'ours':>14s}" + (f" {'thesis':>14s} {'error':>8s}" if reference else ""),
    ]
    for name, value in metrics.items():
        line = f"{name:34s} {value:14.6g}"
        if reference and name in reference:
            ref = reference[name]
            line += f" {ref:14.6g} {100.0 * (value / ref - 1.0):+7.1f}%"
        lines.append(line)
    return "\n".join(lines)


def _is_nominal(overrides: list[str]) -> bool:
    return all(o.startswith(("sim.", "solver=", "hydra")) for o in overrides)


@hydra.main(config_path=str(CONF_DIR), config_name="config", version_base="1.3")
def _main(cfg: DictConfig) -> float:
    overrides = list(HydraConfig.get().overrides.task)
    try:
        case = build_case(cfg)
        result = run_case(case, overrides)
    except (ConfigRangeError, ValueError, SimulationError) as error:
        if _DEBUG:
            raise
        # SystemExit passes through Hydra's error reporting: one line, no traceback
        print(f"hammerstudy: error: {error}", file=sys.stderr)
        sys.exit(2)
    reference = NOMINAL_THESIS if _is_nominal(overrides) else None
    print(format_metrics(result.metrics, result.regime, reference))
    out = Path(HydraConfig.get().runtime.output_dir)
    record = {
        "regime": result.regime,
        "metrics": result.metrics,
        "config_hash": case.config_hash,
        "initial_state": result.initial_state.strategy,
        "wall_time_s": result.wall_time_s,
        "solver_stats": result.stats,
    }
    (out / "metrics.json").write_text(json.dumps(record, indent=2, default=float))
    log.info("run directory: %s", out)
    return float(result.metrics["handle_acc_hw_rms_m_s2"])


_DEBUG = False


def main() -> None:
    """Console entry point; bad input ends with a one-line error and exit code 2
    (``--debug`` shows the traceback)."""
    global _DEBUG
    register_schemas()
    if "--debug" in sys.argv:
        sys.argv.remove("--debug")
        _DEBUG = True
    _main()
