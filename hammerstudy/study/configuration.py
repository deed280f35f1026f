"""What a study needs composed, and the app composes: the :class:`Configuration`.

The study layer sees no Hydra and no OmegaConf. Where a study needs a case composed
from overrides (the base case of a study file, a calibration's target cases, the
variants of an uncertainty study's group options) it asks the ``Configuration`` the app
hands down (:class:`hammerstudy.app.studies.HydraConfiguration`; a test may hand its
own).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Protocol

from ..sim.case import Case
from ..sim.run import SimulationResult

__all__ = ["Configuration"]


class Configuration(Protocol):
    """The composed configuration, as a study asks for it; every method raises a
    one-line ``ValueError`` naming the key on bad input."""

    #: Extra configuration directories (``--config-dir``), whose ``studies/`` are
    #: searched for study files before the package's.
    extra_dirs: Sequence[Path]
    #: The config groups whose option a user chooses (``hav=iso10068_4dof``).
    groups: Sequence[str]

    def case(self, overrides: Sequence[str], *, labels: Mapping[str, str] | None = None
             ) -> Case:
        """The checked :class:`Case` the overrides compose (group choices first)."""

    def options(self, group: str) -> list[str]:
        """The options of a config group."""

    def chosen_option(self, group: str, overrides: Sequence[str]) -> str:
        """The option of ``group`` that ``overrides`` (else the configuration) choose."""

    def no_grip(self, case: Case) -> str | None:
        """Why ``hav.grip_n`` has no effect on the hand of ``case``, or None."""

    def simulate(self, overrides: Sequence[str]) -> SimulationResult:
        """One run of the configuration with ``overrides`` (as ``hs.simulate``)."""
