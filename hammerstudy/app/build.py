"""From a composed configuration to model dataclasses, and ``simulate``.

The boundary between Hydra and the model: :func:`build_case` validates every ranged
field (:func:`hammerstudy.app.schema.validate`) and hands on frozen dataclasses;
nothing below this module sees OmegaConf.
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from hydra.errors import ConfigCompositionException
from omegaconf import DictConfig, OmegaConf

from ..models.hammer import ToolParameters, WorkpieceParameters
from ..models.hand_arm import HandArmModel, build_hand_arm
from ..study.simulate import (
    InitialState,
    SimulationResult,
    SimulationSettings,
    run,
)
from ..study.store import run_id
from .build_hand_arm import _check_option, glove_parameters, hand_arm_parameters
from .compose import CONF_DIR, compose
from .schema import ConfigSchema, validate, validate_top_level

__all__ = ["Case", "build_case", "run_case", "simulate", "config_hash", "continuation_state"]

#: Override prefixes that a continuation's nominal run keeps (hand, glove, solver);
#: tool and workpiece changes are what the continuation moves away from.
_NOMINAL_KEEPS = ("hav", "glove", "solver", "sim.")


@dataclass(frozen=True)
class Case:
    """Everything one run needs, as plain dataclasses, plus its resolved config."""

    tool: ToolParameters
    workpiece: WorkpieceParameters
    hand: HandArmModel
    settings: SimulationSettings
    config: dict
    config_hash: str


def _plain(schema_object, prefix: str) -> dict:
    validate(schema_object, prefix)
    values = dataclasses.asdict(schema_object)
    values.pop("source", None)
    return values


def config_hash(config: dict) -> str:
    """The run id of a resolved config (:func:`hammerstudy.study.store.run_id`)."""
    return run_id(config)


def build_case(cfg: DictConfig) -> Case:
    """Convert a composed configuration into a validated :class:`Case`."""
    allowed = {f.name for f in dataclasses.fields(ConfigSchema)}
    unknown = sorted(set(cfg.keys()) - allowed)
    if unknown:
        raise ValueError(f"unknown configuration key {unknown[0]!r}: the top-level keys are "
                         f"{', '.join(sorted(allowed))}")
    obj = OmegaConf.to_object(cfg)
    validate_top_level(obj)
    tool = ToolParameters(**_plain(obj.tool, "tool"))
    workpiece = WorkpieceParameters(**_plain(obj.workpiece, "workpiece"))
    settings = SimulationSettings(**_plain(obj.sim, "sim"))
    hav, glove = hand_arm_parameters(obj.hav), glove_parameters(obj.glove)
    if glove is not None and obj.hav.kind != "bent_arm":
        raise ValueError(
            f"glove: a glove needs the bent-arm hand (its two driving points), but hav is a "
            f"{obj.hav.kind} model; use hav=adewusi_6dof_p50 or adewusi_6dof_p75, or glove=none"
        )
    try:
        hand = build_hand_arm(hav, glove)
    except ValueError as error:
        text = str(error)
        raise ValueError(text if text.startswith(("hav.", "glove.")) else f"hav.{text}") from None
    config = OmegaConf.to_container(cfg, resolve=True)
    return Case(tool, workpiece, hand, settings, config, config_hash(config))


def _check_group_overrides(overrides: Sequence[str]) -> None:
    """Name the unknown option and list the known ones (Hydra's own message is long)."""
    for item in overrides:
        key, _, value = item.partition("=")
        key = key.lstrip("+~")
        if key in ("hav", "glove", "tool", "workpiece", "solver", "study") and value:
            _check_option(key, value)


def _cache_dir() -> Path:
    return CONF_DIR.parent / "outputs" / ".cache" / "continuation"


_MEMORY: dict[str, InitialState] = {}


def _kernel_stamp() -> str:
    """A digest of the kernel's and the model's source: a cached settled state is only
    reused by the code that computed it."""
    from ..kernel import hammer as kernel
    from ..models import hammer as model

    text = Path(kernel.__file__).read_bytes() + Path(model.__file__).read_bytes()
    return hashlib.sha256(text).hexdigest()[:8]


def continuation_state(overrides: Sequence[str] = ()) -> InitialState:
    """The settled nominal cycle to continue from: the final state of a static-start
    run with the default tool and workpiece and the given hand, glove and solver
    overrides. Computed once per configuration, kept in memory and on disk
    (``outputs/.cache/continuation``)."""
    keep = [o for o in overrides if o.lstrip("+~").startswith(_NOMINAL_KEEPS)]
    keep = [o for o in keep if not o.lstrip("+~").startswith("sim.initial_state")]
    cfg = compose([*keep, "sim.initial_state=static"])
    case = build_case(cfg)
    key = case.config_hash
    if key in _MEMORY:
        return _MEMORY[key]
    path = _cache_dir() / f"{key}-{_kernel_stamp()}.npz"
    if path.is_file():
        with np.load(path) as data:
            state = InitialState(data["state"].copy(), float(data["phase"]),
                                 float(data["reference"]), "continuation")
    else:
        result = run(case.tool, case.workpiece, case.hand, case.settings)
        state = InitialState(
            result.final_state.copy(),
            result.final_crank_phase_rad,
            result.initial_state.handle_reference_m,
            "continuation",
        )
        path.parent.mkdir(parents=True, exist_ok=True)
        # a unique temporary name: parallel workers may write the same entry at once
        handle, tmp = tempfile.mkstemp(dir=path.parent, suffix=".npz.tmp")
        with os.fdopen(handle, "wb") as stream:
            np.savez(stream, state=state.state, phase=state.crank_phase_rad,
                     reference=state.handle_reference_m)
        os.replace(tmp, path)
    _MEMORY[key] = state
    return state


def _compose_checked(overrides: Sequence[str]) -> DictConfig:
    """Compose, turning OmegaConf's and Hydra's multi-line errors into one-line
    ValueErrors that name the key."""
    from omegaconf.errors import OmegaConfBaseException

    from .errors import one_line

    try:
        return compose(overrides)
    except (OmegaConfBaseException, ConfigCompositionException) as error:
        raise ValueError(one_line(error)) from error


def simulate(overrides: Sequence[str] = ()) -> SimulationResult:
    """Run the model on ``conf/config.yaml`` with Hydra override strings.

    >>> res = simulate(["tool.speed_bpm=2600", "hav=iso10068_4dof"])  # doctest: +SKIP
    >>> res.metrics["handle_acc_hw_rms_m_s2"], res.regime              # doctest: +SKIP
    """
    overrides = list(overrides)
    _check_group_overrides(overrides)
    return run_case(build_case(_compose_checked(overrides)), overrides)


def run_case(case: Case, overrides: Sequence[str] = ()) -> SimulationResult:
    """Run a built case; ``overrides`` (those it was composed with) define the nominal
    configuration a continuation starts from."""
    initial = None
    if case.settings.initial_state == "continuation":
        initial = continuation_state(overrides)
    result = run(case.tool, case.workpiece, case.hand, case.settings, initial)
    result.info["config"] = case.config
    result.info["config_hash"] = case.config_hash
    result.info["initial_state"] = result.initial_state.strategy
    return result
