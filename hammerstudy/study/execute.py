"""Run a design study: its rows on the workers, streamed to the store.

A design row is not a configuration composition: each worker receives the composed
base :class:`~hammerstudy.sim.case.Case` once per batch and applies its rows with
:meth:`Case.with_values`. Every finished batch goes into the run store
(``<store_dir>/<study id>/parts``) as it arrives, so a killed study is resumed by
running it again: the rows stored with status ok or weak-regime are skipped.
"""

from __future__ import annotations

import functools
import hashlib
import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from .._version import __version__
from ..sim.case import Case
from .design import Factor, row_overrides
from .session import (
    FAULTS_ENV,
    StudyInterrupted,
    StudySession,
    evaluate_row,
    failure_summary,
    one_per_sample,
)
from .settings import StudySettings
from .sobol_estimators import DEFAULT_ESTIMATOR
from .store import RunStore
from .study_file import StudyFile, typed_row

__all__ = [
    "DesignRun",
    "Design",
    "study_id_of",
    "run_design_study",
    "evaluate_row",
    "failure_summary",
    "one_per_sample",
    "FAULTS_ENV",
    "StudyInterrupted",
]

#: Study settings that decide which runs a design holds; the others (workers, executor,
#: progress, store, bootstrap) say how it is run or analysed and leave its id alone.
DESIGN_FIELDS = ("kind", "design", "n", "second_order", "levels", "trajectories", "seed")


#: A sampled design: ``(problem, samples, rows)``: the SALib problem and the
#: sampling-space matrix (None for a grid) and the rows, ``{dotted key: value}`` each.
Design = tuple[dict | None, np.ndarray | None, list[dict[str, float]]]


@dataclass
class DesignRun:
    """A design study that has run: where its rows are, and what the analysis needs."""

    study_id: str
    root: Path
    store: RunStore
    settings: StudySettings
    study_file: StudyFile
    factors: list[Factor]
    rows: list[dict[str, float]]
    problem: dict | None
    samples: np.ndarray | None
    frame: pd.DataFrame = field(default_factory=pd.DataFrame)


def study_id_of(settings: StudySettings, study_file: StudyFile, case: Case,
                base_overrides: Sequence[str], extra: str = "") -> str:
    """``<kind>-<design>-<hash>``: the hash of the design settings, the study file (and
    ``extra``, e.g. a calibration's targets), the model configuration every row starts
    from and the package version, so that a changed value in the configuration or a new
    version starts a new study."""
    if settings.name:
        return settings.name
    text = json.dumps(
        {
            "design": {f: getattr(settings, f) for f in DESIGN_FIELDS},
            # another estimator samples another design of the same study.n; the
            # default's ids stay as they were
            **({"estimator": settings.estimator}
               if settings.kind == "sobol" and settings.estimator != DEFAULT_ESTIMATOR
               else {}),
            "config": case.model_config(),
            "base": list(base_overrides),
            "file": study_file.text,
            **({"extra": extra} if extra else {}),
            "version": __version__,
        },
        sort_keys=True,
        default=str,
    )
    digest = hashlib.sha256(text.encode()).hexdigest()[:8]
    return f"{settings.kind}-{study_file.name}-{digest}"


def run_design_study(
    case: Case,
    settings: StudySettings,
    study_file: StudyFile,
    factors: list[Factor],
    design: Design,
    *,
    base_overrides: Sequence[str],
    group_choices: dict[str, str],
    resume: bool,
    force: bool,
    config_yaml: str | None = None,
) -> DesignRun:
    """Run the rows of ``design`` (sampled by its kind: :mod:`hammerstudy.kinds`) not
    stored yet and collect the store."""
    problem, samples, rows = design
    study_id = study_id_of(settings, study_file, case, base_overrides)
    session = StudySession.open(settings, study_id, group_choices=group_choices,
                                config_yaml=config_yaml)
    base = tuple(base_overrides)
    evaluate = functools.partial(evaluate_row, base_case=case, base_overrides=base,
                                 study_id=study_id, group_choices=group_choices)

    def overrides_of(index: int) -> list[str]:
        return [*base, *row_overrides(typed_row(case, rows[index]))]

    frame = session.run_design_rows(rows, evaluate, overrides_of=overrides_of,
                                    resume=resume, force=force, name=study_file.name)
    return DesignRun(study_id, session.root, session.store, settings, study_file, factors,
                     rows, problem, samples, frame)
