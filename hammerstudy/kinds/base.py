"""What a study kind is, what the app hands it, and what every kind starts from.

A **study kind** (``study=grid``, ``study=sobol``, ...) is one :class:`StudyKind` in a
module of its own (:mod:`hammerstudy.kinds`). It declares there, in one place:

* :attr:`~StudyKind.keys`: the ``study.*`` keys it reads beyond :data:`COMMON_KEYS`
  (any other on the command line is refused: it would be ignored);
* :attr:`~StudyKind.fields`: the study-file fields it accepts (any other is refused for
  it), and in :attr:`~StudyKind.parsers` how to read a field the study-file parser
  does not know (a new kind's own field);
* :meth:`~StudyKind.plan`: every check of its input before a row runs (one
  ``ValueError`` line for the first problem), and what its rows will be;
* :meth:`~StudyKind.run`: its rows, run and stored through a
  :class:`~hammerstudy.study.session.StudySession` (resume, interrupts, store errors);
* :meth:`~StudyKind.report`: the report it writes beside its store.

The app composes the configuration and dispatches (:func:`hammerstudy.kinds.run_study`):
a kind sees no Hydra and no OmegaConf; whatever it needs composed (the base case of a
study file's overrides, a calibration's target cases, an uncertainty study's group
options) it asks of the :class:`~hammerstudy.study.configuration.Configuration` the
app hands it in the :class:`StudyRequest`. Adding a kind is its module and its line
in the registration (:mod:`hammerstudy.kinds`); ``tests/test_kinds.py`` then holds it
to the contract.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

from ..sim.case import Case
from ..study.configuration import Configuration
from ..study.design import Factor
from ..study.settings import StudySettings
from ..study.study_file import (
    STUDY_FILE_FIELDS,
    StudyFile,
    check_factors_not_fixed,
    check_fields_read,
    check_integer_factors,
    check_model_overrides,
    check_range_factors,
    design_factors,
    load_study_file,
)

__all__ = [
    "COMMON_KEYS",
    "DESIGN_FIELDS",
    "EXECUTION_PREFIXES",
    "Configuration",
    "StudyRequest",
    "StudyInputs",
    "StudyKind",
    "register",
    "registered",
    "kind_of",
    "FactorRules",
    "open_study",
    "study_file_fields",
]

#: The ``study.*`` keys every kind of study file reads: which study, where and how its
#: rows run and are stored.
COMMON_KEYS = ("kind", "design", "name", "n_jobs", "store_dir", "progress", "executor",
               "dask_address", "submitit_folder", "submitit_cluster", "slurm_partition",
               "timeout_min", "rows_per_job")
#: The study-file fields of a design: what it varies, what it fixes, what it analyses.
DESIGN_FIELDS = ("description", "outputs", "overrides", "factors")
#: Overrides that say how a job runs, not what a row simulates.
EXECUTION_PREFIXES = ("study", "rerun", "resume", "force", "hydra")

#: How a kind reads a study-file field of its own: ``parse(value, where) -> value``
#: (``where`` is ``"study file <path>"``, for its one-line ValueError).
FieldParser = Callable[[Any, str], Any]


@dataclass(frozen=True)
class StudyRequest:
    """A study to run, as the app hands it to its kind: the validated ``study.*``
    settings, the command line's overrides, the configuration that composes cases, and
    how the job runs (resume, force, the resolved configuration for the store)."""

    settings: StudySettings
    overrides: tuple[str, ...]
    configuration: Configuration
    group_choices: Mapping[str, str] = field(default_factory=dict)
    resume: bool = True
    force: bool = False
    config_yaml: str | None = None


@dataclass(frozen=True)
class FactorRules:
    """How a kind sets its factors' values, so that :func:`open_study` refuses what it
    would silently round or ignore: ``continuous`` (how it draws continuous values, e.g.
    ``"a Sobol design samples"``: an integer parameter would run rounded), ``levels``
    (per factor: an integer parameter's levels must be whole; ``even_levels``, Morris's
    level counts are even), ``set_in_every_row`` (a design: a value an override fixes
    for a factor with absolute bounds would be ignored)."""

    continuous: str | None = None
    levels: int | None = None
    even_levels: bool = False
    set_in_every_row: bool = False


@dataclass(frozen=True)
class StudyInputs:
    """What every kind of study file starts from (:func:`open_study`): the request,
    its study file, the overrides every row starts from (the study file's, then the
    command line's), the case they compose and the factors with absolute bounds (none
    where the kind reads its factors itself)."""

    request: StudyRequest
    study_file: StudyFile
    base: tuple[str, ...]
    case: Case
    factors: list[Factor] = field(default_factory=list)

    @property
    def settings(self) -> StudySettings:
        return self.request.settings

    @property
    def where(self) -> str:
        return f"study file {self.study_file.path}"

    @property
    def command_overrides(self) -> tuple[str, ...]:
        """The command line's part of :attr:`base` (after the study file's overrides)."""
        return self.base[len(self.study_file.overrides):]


class StudyKind(ABC):
    """One kind of study (module docstring): its declarations, and its three steps.
    ``plan`` checks everything before a row runs and returns the plan (an object with
    the :class:`StudyInputs` it started from as ``inputs``), ``run`` runs its rows
    (through a ``StudySession``) and returns what ran (an object with a ``root``, its
    store directory), ``report`` writes its report there and returns its path."""

    #: The ``study=`` option (and ``study.kind``).
    name: ClassVar[str]
    #: One line: what it does.
    summary: ClassVar[str]
    #: The ``study.*`` keys it reads beyond :data:`COMMON_KEYS`.
    keys: ClassVar[tuple[str, ...]] = ()
    #: The study-file fields it accepts.
    fields: ClassVar[tuple[str, ...]] = DESIGN_FIELDS
    #: How to read the fields of :attr:`fields` that the study-file parser does not know.
    parsers: ClassVar[Mapping[str, FieldParser]] = {}
    #: How its study file gives a factor: ``"range"`` (bounds to vary it over) or
    #: ``"distribution"`` (what to draw it from, a config group's options included).
    factor_form: ClassVar[str] = "range"

    @abstractmethod
    def plan(self, request: StudyRequest) -> Any:
        """Check the request, its study file and factors; what the rows will be."""

    @abstractmethod
    def run(self, plan: Any) -> Any:
        """Run (or resume) the rows of ``plan`` and collect the store."""

    @abstractmethod
    def report(self, run: Any) -> Path:
        """Write the report of ``run``; the path of ``report.md``."""

    def reads(self) -> tuple[str, ...]:
        """Every ``study.*`` key it reads."""
        return (*COMMON_KEYS, *self.keys)

    def planned(self, settings: StudySettings, study_file: StudyFile
                ) -> tuple[int | None, int | None]:
        """The rows it stores when complete and the rows of one block of them (a
        Saltelli block, a Morris trajectory), each None where unknown: what a watcher
        of its store shows as progress."""
        return None, None


#: The registered kinds, in the order messages and documents list them.
_REGISTERED: dict[str, StudyKind] = {}


def register(*kinds: StudyKind) -> None:
    """Register study kinds (:mod:`hammerstudy.kinds` does, for every shipped one)."""
    for kind in kinds:
        if kind.name in _REGISTERED and _REGISTERED[kind.name] is not kind:
            raise ValueError(f"study kind {kind.name!r} is registered twice")
        _REGISTERED[kind.name] = kind


def registered() -> tuple[StudyKind, ...]:
    """The registered kinds, in their order."""
    return tuple(_REGISTERED.values())


def kind_of(name: str) -> StudyKind:
    """The registered kind ``name``; a one-line ValueError for another name."""
    if name not in _REGISTERED:
        raise ValueError(f"study.kind = {name!r} is not a study of a study file: must be "
                         f"one of {', '.join(map(repr, _REGISTERED))}")
    return _REGISTERED[name]


def open_study(request: StudyRequest, kind: StudyKind,
               rules: FactorRules | None = None) -> StudyInputs:
    """Read and check the study file of ``request`` for ``kind`` (its fields, its
    overrides), compose the case every row starts from and, with ``rules``, the
    factors with absolute bounds (``relative`` ranges times the case's value), checked
    against ``rules`` and the hand (``hav.grip_n`` needs a grip). One ValueError line
    for the first problem, naming the study file where the problem comes from it."""
    parsers: dict[str, FieldParser] = {}
    for other in registered():
        parsers.update(other.parsers)
    study_file = load_study_file(request.settings.design, request.configuration.extra_dirs,
                                 parsers=parsers)
    check_fields_read(study_file, kind.name, {k.name: k.fields for k in registered()})
    check_model_overrides(study_file, EXECUTION_PREFIXES)
    user = tuple(o for o in request.overrides
                 if not o.lstrip("+~").startswith(EXECUTION_PREFIXES))
    base = (*study_file.overrides, *user)
    try:
        case = request.configuration.case(base)
    except ValueError as error:
        if study_file.overrides:
            raise ValueError(f"{error} (with the overrides of study file "
                             f"{study_file.path})") from None
        raise
    if rules is None:
        return StudyInputs(request, study_file, base, case)
    check_range_factors(study_file, kind.name, request.configuration.groups,
                        [k.name for k in registered() if k.factor_form == "distribution"])
    factors = design_factors(study_file, case)
    check_integer_factors(study_file, factors, case, continuous=rules.continuous,
                          levels=rules.levels, even_levels=rules.even_levels)
    if any(f.name == "hav.grip_n" for f in factors):
        no_grip = request.configuration.no_grip(case)
        if no_grip:
            raise ValueError(f"study file {study_file.path}: factors.hav.grip_n: {no_grip}")
    if rules.set_in_every_row:
        check_factors_not_fixed(study_file, factors, base)
    return StudyInputs(request, study_file, base, case, factors)


def study_file_fields() -> tuple[str, ...]:
    """Every field a study file may have: the parser's and the registered kinds' own."""
    own = [f for kind in registered() for f in kind.parsers if f not in STUDY_FILE_FIELDS]
    return (*STUDY_FILE_FIELDS, *dict.fromkeys(own))
