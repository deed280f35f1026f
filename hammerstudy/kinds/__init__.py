"""Study kinds: one module per ``study=`` option that runs a study file, each a
:class:`~.base.StudyKind` declaring its ``study.*`` keys, its study-file fields, its
pre-run check, its plan and run and its report (:mod:`.base` says what each means).

The app composes the configuration into a :class:`~.base.StudyRequest` and calls
:func:`run_study` (or, before Hydra starts, :func:`check_study`); nothing here knows
Hydra. Adding a kind: its module, its line in :func:`~.base.register` below, and its
option ``conf/study/<name>.yaml``; ``tests/test_kinds.py`` then holds it to the
contract every kind keeps.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from ..report.inputs import append_inputs
from ..study.settings import StudySettings
from ..study.study_file import StudyFile
from .base import StudyKind, StudyRequest, kind_of, register, registered
from .calibrate import Calibrate
from .compare import Compare
from .grid import Grid
from .morris import Morris
from .optimize import Optimize
from .sobol import Sobol
from .uncertainty import Uncertainty

__all__ = ["StudyKind", "StudyRequest", "kind_of", "kind_names", "registered", "check_study",
           "run_study", "planned_rows"]

# The shipped kinds, in the order the messages and documents list them.
register(Grid(), Sobol(), Morris(), Optimize(), Calibrate(), Uncertainty(), Compare())


def kind_names() -> tuple[str, ...]:
    """The ``study=`` options that run a study file."""
    return tuple(kind.name for kind in registered())


def planned_rows(kind: str, settings: StudySettings, study_file: StudyFile
                 ) -> tuple[int | None, int | None]:
    """The rows a study of ``kind`` stores when complete, and per block (a watcher's
    progress: :func:`hammerstudy.study.watch.study_plan`)."""
    return kind_of(kind).planned(settings, study_file)


def check_study(request: StudyRequest) -> Any:
    """Everything the study of ``request`` checks before a row runs (one ValueError
    line for the first problem); its plan."""
    return kind_of(request.settings.kind).plan(request)


def run_study(request: StudyRequest) -> Path:
    """Check, run (or resume) and report the study of ``request`` (its report ends with
    what it ran from: :func:`~hammerstudy.report.inputs.append_inputs`); its store
    directory."""
    kind = kind_of(request.settings.kind)
    plan = kind.plan(request)
    run = kind.run(plan)
    inputs = plan.inputs
    append_inputs(kind.report(run), kind=kind.name, study_id=run.root.name, store=run.root,
                  study_file=inputs.study_file.path, design=request.settings.design,
                  description=inputs.study_file.description,
                  settings={k: getattr(request.settings, k) for k in kind.keys},
                  base_overrides=inputs.base, command_overrides=inputs.command_overrides)
    return run.root
