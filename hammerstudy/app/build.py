"""From a composed configuration to a :class:`~hammerstudy.sim.case.Case`, and the
Python entry points ``simulate`` and ``hand_arm_model``.

The boundary between Hydra and the model: :func:`build_case` turns each composed
group into its parameter dataclass (whose declarations check every value and name
the key) and hands on a frozen :class:`Case`; nothing below this module sees
OmegaConf.
"""

from __future__ import annotations

import dataclasses
import difflib
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from hydra.errors import ConfigCompositionException
from omegaconf import DictConfig, OmegaConf

from ..metrics.exposure import ExposureSettings
from ..models.hammer import ToolParameters, WorkpieceParameters
from ..models.hand_arm import HAND_ARM_KINDS, GloveParameters, HandArmModel
from ..sim.case import Case, with_handle_of
from ..sim.run import SimulationResult, set_cache_dir, simulate_case
from ..sim.settings import SimulationSettings
from ..study.settings import StudySettings
from .compose import available_options, compose
from .errors import one_line
from .schema import ConfigSchema, check_run_options, plain_values

__all__ = [
    "build_case",
    "build_study_settings",
    "check_group_choices",
    "simulate",
    "default_case",
    "hand_arm_model",
    "case_from_overrides",
    "compose_checked",
    "check_no_effect",
    "config_node",
    "grip_message",
    "GRIP_KINDS",
    "reference_overrides",
    "CACHE_DIR",
    "APP_JOBS",
    "CHOICE_GROUPS",
    "check_study_kind",
]

#: Where a continuation's settled nominal cycle is cached: under the working directory.
CACHE_DIR = Path("outputs") / ".cache"

#: The config groups whose option a user chooses (``hav=iso10068_4dof``).
CHOICE_GROUPS = ("tool", "hav", "glove", "workpiece", "solver", "study")

#: What ``study=`` runs in the app itself (one simulation; the thesis's tables); every
#: other option is a study kind (:mod:`hammerstudy.kinds`).
APP_JOBS = ("single", "chapter4")


def _build(prefix: str, cls: type, schema_object: Any):
    """``cls(**values)`` of a composed group; errors name the field with its group.

    A key added with Hydra's ``+`` that the group does not declare is an error too
    (OmegaConf keeps it as an extra attribute, which would otherwise be dropped)."""
    known = {f.name for f in dataclasses.fields(schema_object)}
    extra = sorted(set(vars(schema_object)) - known)
    if extra:
        close = difflib.get_close_matches(extra[0], sorted(known), n=1)
        hint = f"; did you mean {prefix}.{close[0]}?" if close else ""
        raise ValueError(f"unknown configuration key '{prefix}.{extra[0]}'{hint}")
    values = plain_values(schema_object)
    if "kind" in {f.name for f in dataclasses.fields(cls)}:
        values["kind"] = schema_object.kind
    try:
        return cls(**values)
    except ValueError as error:
        text = str(error)
        raise ValueError(text if text.startswith(f"{prefix}.") else f"{prefix}.{text}") \
            from None
    except TypeError as error:  # a field the schema has and the class lacks (or v.v.)
        raise ValueError(f"{prefix}: {error}") from None


def _hand_arm(hav_object: Any):
    kind = hav_object.kind
    if kind not in HAND_ARM_KINDS:
        raise ValueError(f"hav.kind = {kind!r} is not allowed: must be one of "
                         f"{', '.join(map(repr, HAND_ARM_KINDS))}")
    return _build("hav", HAND_ARM_KINDS[kind], hav_object)


def _glove(glove_object: Any) -> GloveParameters | None:
    if glove_object.kind == "none":
        return None
    if glove_object.kind != "two_point":
        raise ValueError(f"glove.kind = {glove_object.kind!r} is not allowed: must be "
                         "'none' or 'two_point'")
    return _build("glove", GloveParameters, glove_object)


def _check_top_level(cfg: DictConfig) -> None:
    allowed = {f.name for f in dataclasses.fields(ConfigSchema)}
    unknown = sorted(set(cfg.keys()) - allowed)
    if unknown:
        raise ValueError(f"unknown configuration key {unknown[0]!r}: the top-level keys are "
                         f"{', '.join(sorted(allowed))}")


def check_study_kind(kind: str) -> None:
    """A one-line ValueError unless ``kind`` is a job of the app or a study kind (a
    single run does not import the kinds)."""
    if kind in APP_JOBS:
        return
    from ..kinds import kind_names

    names = kind_names()
    if kind not in names:
        allowed = (APP_JOBS[0], *names, *APP_JOBS[1:])
        raise ValueError(f"study.kind = {kind!r} is not allowed: must be one of "
                         f"{', '.join(map(repr, allowed))}")


def _study_settings(study_object: Any) -> StudySettings:
    settings = _build("study", StudySettings, study_object)
    check_study_kind(settings.kind)
    return settings


def build_study_settings(cfg: DictConfig) -> StudySettings:
    """The validated ``study.*`` settings of a composed configuration."""
    return _study_settings(OmegaConf.to_object(cfg.study))


def build_case(
    cfg: DictConfig,
    *,
    reference_cfg: DictConfig | None = None,
    labels: Mapping[str, str] | None = None,
) -> Case:
    """Convert a composed configuration into a validated :class:`Case`.

    ``reference_cfg`` is the configuration of the case a ``continuation`` start begins
    from (the nominal tool and workpiece): its tool and workpiece are taken, with this
    case's hand, glove, settings and exposure. Without it, the package defaults are.
    """
    _check_top_level(cfg)
    obj = OmegaConf.to_object(cfg)
    check_run_options(obj)
    _study_settings(obj.study)
    case = Case(
        tool=_build("tool", ToolParameters, obj.tool),
        workpiece=_build("workpiece", WorkpieceParameters, obj.workpiece),
        hand_arm=_hand_arm(obj.hav),
        glove=_glove(obj.glove),
        settings=_build("sim", SimulationSettings, obj.sim),
        exposure=_build("exposure", ExposureSettings, obj.exposure),
        labels=dict(labels or {}),
    )
    case.hand  # noqa: B018 - assemble now, so that a bad hand fails before any run
    reference = OmegaConf.to_object(reference_cfg if reference_cfg is not None
                                    else compose([]))
    nominal = dataclasses.replace(
        case,
        tool=with_handle_of(_build("tool", ToolParameters, reference.tool), case.tool),
        workpiece=_build("workpiece", WorkpieceParameters, reference.workpiece),
        reference=None,
    )
    return dataclasses.replace(case, reference=nominal)


def check_group_choices(overrides: Sequence[str]) -> None:
    """Name an unknown group option and list the known ones (Hydra's message is long);
    refuse a list (``hav=[a,b]``) or nothing (``hav=``) where one option is chosen."""
    for item in overrides:
        key, _, value = item.partition("=")
        key = key.lstrip("+~")
        if key not in CHOICE_GROUPS:
            continue
        options = available_options(key)
        text = value.strip()
        if text in ("", "''", '""', "null"):
            raise ValueError(f"{key} is empty ({item!r}): choose one option, {key}=NAME, "
                             f"one of {', '.join(options)}")
        if text.startswith("["):
            raise ValueError(f"{key} = {text} is not allowed: {key} takes one option, not "
                             f"a list: one of {', '.join(options)} (to run several, one "
                             f"job each: -m {key}={text.strip('[]')})")
        if "," not in value and "(" not in value and value not in options:
            raise ValueError(f"unknown {key} option {value!r}: available options are "
                             f"{', '.join(options)}")


#: The hand-arm kinds with a grip: the bent-arm models (two driving points, fingers and
#: palm). In the others ``hav.grip_n`` enters nothing.
GRIP_KINDS = ("bent_arm",)

#: How a boolean may be written in an override (OmegaConf reads any number but 0 as
#: true: ``tool.choked_flow=2`` would silently become ``true``).
_BOOLEAN_WORDS = ("true", "false")


def _hav_option(overrides: Sequence[str]) -> str | None:
    chosen = [o.partition("=")[2] for o in overrides if o.partition("=")[0].lstrip("+") == "hav"]
    return chosen[-1] if chosen else None


def check_no_effect(overrides: Sequence[str], cfg: DictConfig) -> None:
    """Refuse an override that the composed configuration ``cfg`` would silently
    ignore or change: a boolean given as a number (``tool.choked_flow=2`` is read as
    true) and ``hav.grip_n`` on a hand-arm model without a grip."""
    from omegaconf.nodes import BooleanNode

    for item in overrides:
        key, sep, value = item.partition("=")
        key = key.lstrip("+")
        if not sep:
            continue
        if isinstance(config_node(cfg, key), BooleanNode) \
                and value.strip().strip("'\"").lower() not in _BOOLEAN_WORDS:
            raise ValueError(f"{key} = {value!r} is not allowed: must be true or false")
        if key == "hav.grip_n" and str(cfg.hav.kind) not in GRIP_KINDS:
            raise ValueError(grip_message(str(cfg.hav.kind), _hav_option(overrides)))


def config_node(cfg: DictConfig, key: str):
    """The OmegaConf node at the dotted ``key`` of ``cfg`` (None if there is none)."""
    node = cfg
    for part in key.split("."):
        if not isinstance(node, DictConfig) or part not in node:
            return None
        node = node._get_node(part)
    return node


def grip_message(kind: str, option: str | None = None) -> str:
    """``hav.grip_n`` has no effect on the hand-arm model ``kind``."""
    gripped = [o for o in available_options("hav")
               if OmegaConf.select(compose([f"hav={o}"]), "hav.kind") in GRIP_KINDS]
    which = f"hav={option}, a {kind} model" if option else f"the {kind} hand-arm model"
    return (f"hav.grip_n has no effect with {which}: it has no grip (the push is its only "
            f"hand force); only the bent-arm models ({', '.join(gripped)}) have one; drop "
            "it")


def compose_checked(overrides: Sequence[str]) -> DictConfig:
    """Compose, turning OmegaConf's and Hydra's multi-line errors into one-line
    ValueErrors that name the key."""
    from omegaconf.errors import OmegaConfBaseException

    try:
        cfg = compose(overrides)
    except (OmegaConfBaseException, ConfigCompositionException) as error:
        raise ValueError(one_line(error)) from error
    check_no_effect(overrides, cfg)
    return cfg


def reference_overrides(overrides: Sequence[str]) -> list[str]:
    """The group choices of the tool and the workpiece: a continuation starts from
    those options' own values."""
    keep = []
    for item in overrides:
        key = item.partition("=")[0].lstrip("+~")
        if key in ("tool", "workpiece"):
            keep.append(item)
    return keep


def _split_mapping(values: Mapping[str, Any]) -> tuple[list[str], dict[str, Any]]:
    """Group choices (``{"hav": "iso10068_4dof"}``) become overrides; dotted keys are
    parameter values, applied to the built case."""
    choices, parameters = [], {}
    for key, value in values.items():
        if not isinstance(key, str):
            raise TypeError(f"simulate(): mapping key {key!r} is not a string: write "
                            "{'tool.speed_bpm': 2600} or {'hav': 'iso10068_4dof'}")
        if "." in key:
            parameters[key] = value
        elif key in CHOICE_GROUPS:
            if not isinstance(value, str):
                raise TypeError(f"simulate(): {key} = {value!r} must be an option name (a "
                                f"string), e.g. one of {', '.join(available_options(key))}")
            choices.append(f"{key}={value}")
        else:
            raise ValueError(f"simulate(): {key!r} is neither a config group "
                             f"({', '.join(CHOICE_GROUPS)}) nor a dotted parameter key")
    return choices, parameters


def case_from_overrides(
    overrides: Sequence[str] | Mapping[str, Any] = (),
) -> tuple[Case, list[str]]:
    """The :class:`Case` of override strings or a ``{key: value}`` mapping, and the
    override strings it stands for."""
    if isinstance(overrides, str | bytes):
        raise TypeError(
            f"simulate() takes a list of override strings or a mapping {{key: value}}, not "
            f"a {type(overrides).__name__}: write simulate([{overrides!r}])"
        )
    if isinstance(overrides, Mapping):
        choices, parameters = _split_mapping(overrides)
    elif isinstance(overrides, Sequence):
        for i, item in enumerate(overrides):
            if not isinstance(item, str):
                raise TypeError(
                    f"simulate(): overrides[{i}] = {item!r} is not a string: write "
                    "'key=value', e.g. 'tool.speed_bpm=2600', or pass a mapping "
                    "{'tool.speed_bpm': 2600}"
                )
        choices, parameters = list(overrides), {}
    else:
        raise TypeError(
            "simulate() takes a list of override strings or a mapping {key: value}, not "
            f"{type(overrides).__name__}"
        )
    check_group_choices(choices)
    cfg = compose_checked(choices)
    reference = compose_checked(reference_overrides(choices))
    case = build_case(cfg, reference_cfg=reference)
    if parameters:
        if "hav.grip_n" in parameters and str(cfg.hav.kind) not in GRIP_KINDS:
            raise ValueError(grip_message(str(cfg.hav.kind), _hav_option(choices)))
        case = case.with_values(parameters)
        choices = [*choices, *(f"{k}={v!r}" if isinstance(v, float) else f"{k}={v}"
                               for k, v in parameters.items())]
    return case, choices


def default_case(overrides: Sequence[str] | Mapping[str, Any] = ()) -> Case:
    """The :class:`Case` of the package's configuration (with ``overrides``): the
    parameter dataclasses to change with ``dataclasses.replace`` or
    :meth:`Case.with_values` and run with :func:`hammerstudy.simulate_case`."""
    return case_from_overrides(overrides)[0]


def simulate(overrides: Sequence[str] | Mapping[str, Any] = ()) -> SimulationResult:
    """Run the model on the package's configuration with Hydra override strings or a
    ``{key: value}`` mapping.

    >>> res = simulate(["tool.speed_bpm=2600", "hav=iso10068_4dof"])        # doctest: +SKIP
    >>> res = simulate({"tool.speed_bpm": 2600, "hav": "iso10068_4dof"})    # doctest: +SKIP
    >>> res.metrics["handle_acc_hw_rms_m_s2"], res.regime                    # doctest: +SKIP

    Anything but a list of strings or a mapping is a one-line ``TypeError``; a bad
    key or value a one-line ``ValueError`` naming it.
    """
    case, _ = case_from_overrides(overrides)
    set_cache_dir(CACHE_DIR)
    return simulate_case(case)


def periodic_orbit(overrides: Sequence[str] | Mapping[str, Any] = ()) -> SimulationResult:
    """The periodic steady state of the configuration with ``overrides`` (as
    :func:`simulate`, which does the same by default), whatever ``sim.steady`` the
    overrides set: ``.period_revs``, ``.residual``, ``.floquet_multipliers``,
    ``.stable``, ``.orbit``, ``.regime``, ``.metrics`` and ``.series`` (one period)."""
    if isinstance(overrides, Mapping):
        return simulate({**overrides, "sim.steady": "orbit"})
    if isinstance(overrides, str | bytes) or not isinstance(overrides, Sequence):
        return simulate(overrides)  # simulate's own one-line TypeError
    return simulate([*overrides, "sim.steady=orbit"])


def hand_arm_model(
    name: str, glove: str | None = None, overrides: Sequence[str] = ()
) -> HandArmModel:
    """The linear hand-arm model of the ``hav`` option ``name``, bare (``glove=None``) or
    with the ``glove`` option; ``overrides`` are further Hydra overrides, e.g.
    ``["hav.upper_arm_inertia_kg_m2=0.061"]``."""
    glove = "none" if glove is None else glove
    choices = [f"hav={name}", f"glove={glove}"]
    check_group_choices(choices)
    cfg = compose_checked([*choices, *overrides])
    obj = OmegaConf.to_object(cfg)
    from ..models.hand_arm import build_hand_arm

    hand_arm, glove_params = _hand_arm(obj.hav), _glove(obj.glove)
    try:
        return build_hand_arm(hand_arm, glove_params)
    except ValueError as error:
        text = str(error)
        raise ValueError(text if text.startswith(("hav.", "glove.")) else f"hav.{text}") \
            from None
