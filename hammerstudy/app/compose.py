"""Compose the Hydra configuration outside a Hydra app (``hs.simulate``, tests).

The configuration is ``conf/`` at the top of the checkout, shipped as the package
``hammerstudy.conf`` (``pyproject.toml`` maps the one onto the other; on Hydra's search
path as ``pkg://hammerstudy.conf``). A user's own options (``hav/my_hand.yaml``, ...)
are added from further directories: ``--config-dir DIR`` on the command line, or
:func:`add_config_dir` in Python. The app layer (:mod:`hammerstudy.app`) is the only
one that sees OmegaConf objects; what it hands to the layers below is plain
dataclasses, dicts and arrays.
"""

from __future__ import annotations

import copy
import re
from collections.abc import Sequence
from functools import lru_cache
from importlib import resources
from pathlib import Path

from hydra import compose as hydra_compose
from hydra import initialize_config_module
from hydra.core.global_hydra import GlobalHydra
from omegaconf import DictConfig, OmegaConf

from .schema import register_schemas

__all__ = ["CONF_MODULE", "compose", "add_config_dir", "config_dirs", "available_options",
           "package_conf"]

#: The package that holds the configuration.
CONF_MODULE = "hammerstudy.conf"

#: Extra configuration directories, searched before the package's own.
_EXTRA_DIRS: list[Path] = []


def package_conf():
    """The package's configuration directory (an importlib ``Traversable``)."""
    return resources.files(CONF_MODULE)


def add_config_dir(path: str | Path) -> None:
    """Search ``path`` for configuration options too (like Hydra's ``--config-dir``):
    ``<path>/hav/my_hand.yaml`` makes ``hav=my_hand`` available."""
    directory = Path(path).expanduser().resolve()
    if not directory.is_dir():
        raise ValueError(f"--config-dir {path}: not a directory")
    if directory not in _EXTRA_DIRS:
        _EXTRA_DIRS.append(directory)
        _cached_compose.cache_clear()


def config_dirs() -> list[Path]:
    """The extra configuration directories, in search order."""
    return list(_EXTRA_DIRS)


def available_options(group: str) -> list[str]:
    """Names of the options of a config group: the YAML files in ``<group>/`` of the
    package's configuration and of every extra directory (``_``-prefixed files are
    shared bases, not options)."""
    names = set()
    package_group = package_conf().joinpath(group)
    if package_group.is_dir():
        names.update(p.name[:-5] for p in package_group.iterdir() if p.name.endswith(".yaml"))
    for directory in _EXTRA_DIRS:
        names.update(p.stem for p in (directory / group).glob("*.yaml"))
    return sorted(n for n in names if not n.startswith("_"))


def compose(overrides: Sequence[str] = ()) -> DictConfig:
    """Compose ``config.yaml`` with Hydra override strings (``"hav=iso10068_4dof"``).

    Plain value overrides (``tool.speed_bpm=2600``) are applied to a cached composition
    of the group choices, typed and struct-checked by OmegaConf exactly as Hydra would
    (Hydra's own composition costs ~0.05 s, more than a short simulation); anything
    else in Hydra's override grammar goes through Hydra unchanged.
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


def _search_path_override() -> list[str]:
    if not _EXTRA_DIRS:
        return []
    return ["hydra.searchpath=[" + ",".join(f"file://{d}" for d in _EXTRA_DIRS) + "]"]


def _hydra_compose(overrides: tuple[str, ...]) -> DictConfig:
    register_schemas()
    if GlobalHydra.instance().is_initialized():
        # Inside a running Hydra app the search path (with --config-dir) is set up.
        return hydra_compose(config_name="config", overrides=list(overrides))
    with initialize_config_module(config_module=CONF_MODULE, version_base="1.3"):
        return hydra_compose(config_name="config",
                             overrides=[*_search_path_override(), *overrides])
