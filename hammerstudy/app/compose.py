"""Compose the Hydra configuration outside a Hydra app (``hs.simulate``, tests).

The app layer (:mod:`hammerstudy.app`) is the only one that sees OmegaConf objects;
what it hands to the layers below is plain dataclasses, dicts and arrays.
"""

from __future__ import annotations

import copy
import os
import re
from collections.abc import Sequence
from functools import lru_cache
from pathlib import Path

from hydra import compose as hydra_compose
from hydra import initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from omegaconf import DictConfig, OmegaConf

from .schema import register_schemas

__all__ = ["CONF_DIR", "compose"]

#: The configuration directory: ``conf/`` at the top of the repository, or the
#: directory named by the environment variable ``HAMMERSTUDY_CONF``.
CONF_DIR = Path(os.environ.get("HAMMERSTUDY_CONF", Path(__file__).resolve().parents[2] / "conf"))


def compose(overrides: Sequence[str] = ()) -> DictConfig:
    """Compose ``conf/config.yaml`` with Hydra override strings (``"hav=iso10068_4dof"``).

    Plain value overrides (``tool.speed_bpm=2600``) are applied to a cached composition
    of the group choices, typed and struct-checked by OmegaConf exactly as Hydra would
    (Hydra's own composition costs ~0.05 s, more than a simulation); anything else in
    Hydra's override grammar goes through Hydra unchanged.
    """
    groups, values = [], []
    for item in overrides:
        key, sep, value = item.partition("=")
        if not sep or not _PLAIN_KEY.fullmatch(key) or not _PLAIN_VALUE.fullmatch(value):
            return _hydra_compose(tuple(overrides))
        (values if "." in key else groups).append((key, value))
    cfg = copy.deepcopy(_cached_compose(tuple(f"{k}={v}" for k, v in groups)))
    for key, value in values:
        OmegaConf.update(cfg, key, _parse_value(value), merge=False)
    return cfg


#: Keys and values the fast path handles; everything else goes to Hydra.
_PLAIN_KEY = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*")
_PLAIN_VALUE = re.compile(r"[A-Za-z0-9_.+\-]+")
_INT = re.compile(r"[+-]?[0-9]+")
_FLOAT = re.compile(r"[+-]?(([0-9]+\.?[0-9]*|\.[0-9]+)([eE][+-]?[0-9]+)?|inf|nan)", re.IGNORECASE)


def _parse_value(text: str):
    """A value as Hydra's override grammar reads it: int, float, bool, null or string."""
    lowered = text.lower()
    if lowered in ("true", "false"):
        return lowered == "true"
    if lowered == "null":
        return None
    if _INT.fullmatch(text):
        return int(text)
    if _FLOAT.fullmatch(text):
        return float(text)
    return text


@lru_cache(maxsize=64)
def _cached_compose(group_overrides: tuple[str, ...]) -> DictConfig:
    return _hydra_compose(group_overrides)


def _hydra_compose(overrides: tuple[str, ...]) -> DictConfig:
    if not (CONF_DIR / "config.yaml").is_file():
        raise FileNotFoundError(
            f"no config.yaml in {CONF_DIR}: set HAMMERSTUDY_CONF to the hammerstudy conf/ directory"
        )
    register_schemas()
    if GlobalHydra.instance().is_initialized():
        # Inside a running Hydra app the search path is already set up.
        return hydra_compose(config_name="config", overrides=list(overrides))
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return hydra_compose(config_name="config", overrides=list(overrides))
