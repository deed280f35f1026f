"""Compose the Hydra configuration outside a Hydra app (``hs.simulate``, tests).

This module and :mod:`hammerstudy.app.main` are the only places that see OmegaConf
objects; everything they hand on is a plain dataclass.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

from hydra import compose as hydra_compose
from hydra import initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from omegaconf import DictConfig

from .schema import register_schemas

__all__ = ["CONF_DIR", "compose"]

#: The configuration directory: ``conf/`` at the top of the repository, or the
#: directory named by the environment variable ``HAMMERSTUDY_CONF``.
CONF_DIR = Path(os.environ.get("HAMMERSTUDY_CONF", Path(__file__).resolve().parents[2] / "conf"))


def compose(overrides: Sequence[str] = ()) -> DictConfig:
    """Compose ``conf/config.yaml`` with Hydra override strings (``"hav=iso10068_4dof"``)."""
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
