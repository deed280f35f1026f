"""Study files: the factors, outputs and fixed overrides of a design (``docs/studies.md``).

A study file is plain YAML, found by name among the shipped ones (``studies/`` at the
top of the checkout, the package ``hammerstudy.studies`` once installed), in a
``studies/`` folder of an extra configuration directory, or given as a path::

    description: ...
    outputs: [handle_acc_hw_rms_m_s2, ...]     # metrics to analyse
    overrides: []                              # Hydra overrides applied to every row
    factors:
      tool.orifice_diameter_m: {relative: [0.6, 1.5]}   # x the configured value
      tool.speed_bpm: [1300.0, 2600.0]                  # absolute
      tool.leak_area_m2: {low: 1e-8, high: 1e-6, scale: log}

Everything is checked before a row runs: unknown fields, duplicated keys (also a key
set twice in ``overrides``), factors that are not numeric parameters of the case, bounds
outside a parameter's declared range, unknown metrics, malformed overrides, fields the
chosen kind of study would ignore (each kind declares the fields it reads:
:mod:`hammerstudy.kinds`), an integer parameter's values that would be rounded
(:func:`check_integer_factors`). Each problem is one ``ValueError`` line naming the
file and the entry. A kind with a field of its own gives its parser
(:func:`load_study_file`'s ``parsers``); the parsed value is in :attr:`StudyFile.own`.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from ..sim.case import Case
from ..sim.catalogue import known_metrics
from .design import Factor, factors_from_spec
from .search_spec import (
    Constraint,
    Objective,
    SearchSpec,
    parse_constraints,
    parse_objectives,
    parse_search,
)

__all__ = [
    "StudyFile",
    "load_study_file",
    "available_study_files",
    "design_factors",
    "typed_row",
    "check_fields_read",
    "check_model_overrides",
    "check_factors_not_fixed",
    "check_range_factors",
    "check_integer_factors",
    "check_integer_values",
    "STUDY_FILE_FIELDS",
]

#: The fields this parser reads (a kind's own fields come with their parsers).
STUDY_FILE_FIELDS = ("description", "outputs", "overrides", "factors", "objectives",
                     "constraints", "search", "targets", "fit_groups",
                     "change_weight")
@dataclass(frozen=True)
class StudyFile:
    """A parsed, checked study file (factors still as written: see :func:`design_factors`)."""

    name: str
    path: str
    text: str
    description: str
    outputs: tuple[str, ...]
    overrides: tuple[str, ...]
    factors: dict
    objectives: tuple[Objective, ...] = ()
    constraints: tuple[Constraint, ...] = ()
    search: SearchSpec = field(default_factory=SearchSpec)
    targets: str = ""
    fit_groups: tuple[str, ...] = ()
    #: ``study=calibrate``: weight of each target's change from its reference case in
    #: the fit, next to its value (0: values only).
    change_weight: float = 0.0
    #: the fields the file gives (of :data:`STUDY_FILE_FIELDS` and the kinds' own)
    given: tuple[str, ...] = ()
    #: the fields of a kind's own, as its parser read them (``load_study_file(parsers=)``)
    own: Mapping[str, Any] = field(default_factory=dict)

    def target_text(self) -> tuple[str, str]:
        """(where, CSV text) of the targets file, relative to the study file."""
        if not self.targets:
            raise ValueError(f"study file {self.path}: no targets: a calibration names a "
                             "CSV of (case, overrides, metric, value, weight, group) rows")
        target = Path(self.targets).expanduser()
        candidates = [target] if target.is_absolute() else [Path(self.path).parent / target]
        for candidate in candidates:
            if candidate.is_file():
                return str(candidate), candidate.read_text()
        packaged = _package_studies().joinpath(self.targets)
        if self.path.startswith(f"{SHIPPED_STUDIES}/") and packaged.is_file():
            return f"{SHIPPED_STUDIES}/{self.targets}", packaged.read_text()
        raise ValueError(f"study file {self.path}: targets = {self.targets!r}: no such file")


class _UniqueKeyLoader(yaml.SafeLoader):
    """A YAML loader that refuses a key given twice in one mapping and reads ``1e4`` and
    ``1.0e4`` as numbers, as YAML 1.2 and the Hydra configs do (PyYAML's YAML 1.1 wants
    ``1.0e+4``)."""


_UniqueKeyLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."),
)


def _construct_mapping(loader: _UniqueKeyLoader, node: yaml.MappingNode, deep: bool = False):
    seen = set()
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        if key in seen:
            raise yaml.constructor.ConstructorError(
                None, None, f"duplicated key {key!r}", key_node.start_mark)
        seen.add(key)
    return loader.construct_mapping(node, deep=deep)


_UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG,
                                 _construct_mapping)


#: How a shipped study file is named in messages and reports: ``studies/<name>.yaml``,
#: its place in the checkout (installed, the package ``hammerstudy.studies``).
SHIPPED_STUDIES = "studies"


def _package_studies():
    return resources.files("hammerstudy.studies")


def available_study_files(extra_dirs: Sequence[Path] = ()) -> list[str]:
    """Names of the study files in the package and in ``<dir>/studies`` of the extra
    configuration directories."""
    names = {p.name[:-5] for p in _package_studies().iterdir() if p.name.endswith(".yaml")}
    for directory in extra_dirs:
        names.update(p.stem for p in (Path(directory) / "studies").glob("*.yaml"))
    return sorted(names)


def _find(design: str, extra_dirs: Sequence[Path]) -> tuple[str, str]:
    """(path text, YAML text) of the study file ``design`` (a name or a path)."""
    available = ", ".join(available_study_files(extra_dirs))
    if not design:
        raise ValueError(f"study.design is empty: name a study file (available: {available})"
                         " or give a path to a .yaml file")
    if design.endswith((".yaml", ".yml")) or "/" in design:
        path = Path(design).expanduser()
        if not path.is_file():
            raise ValueError(f"study.design = {design!r}: no such file (available study "
                             f"files: {available})")
        try:
            return str(path), path.read_text()
        except (OSError, UnicodeDecodeError) as error:
            raise ValueError(f"study file {path}: cannot be read ({error})") from None
    for directory in extra_dirs:
        path = Path(directory) / "studies" / f"{design}.yaml"
        if path.is_file():
            return str(path), path.read_text()
    packaged = _package_studies().joinpath(f"{design}.yaml")
    if packaged.is_file():
        return f"{SHIPPED_STUDIES}/{design}.yaml", packaged.read_text()
    raise ValueError(f"study.design = {design!r}: no study file of that name (available: "
                     f"{available}); give a path to use your own")


def _check_overrides(items: Any, where: str) -> tuple[str, ...]:
    if items is None:
        return ()
    if not isinstance(items, list):
        raise ValueError(f"{where}: overrides must be a list of 'key=value' strings, not "
                         f"{type(items).__name__}")
    first: dict[str, int] = {}
    for i, item in enumerate(items):
        if not isinstance(item, str) or "=" not in item:
            raise ValueError(f"{where}: overrides[{i}] = {item!r} is not a 'key=value' "
                             "string (e.g. 'sim.duration_s=3')")
        key = item.partition("=")[0].strip().lstrip("+")
        if key in first:
            raise ValueError(f"{where}: overrides[{i}] = {item!r} sets {key} again "
                             f"(overrides[{first[key]}] = {items[first[key]]!r}): keep one")
        first[key] = i
    return tuple(items)


def _yaml_error(where: str, error: yaml.YAMLError) -> str:
    """One line: where the parser stopped (line and column, 1-based), what it expected,
    and where the construct it was reading began."""
    mark = getattr(error, "problem_mark", None)
    problem = getattr(error, "problem", None)
    if mark is None or not problem:
        return f"{where} is not valid YAML: {' '.join(str(error).split())}"
    line = f"{where}, line {mark.line + 1}, column {mark.column + 1}: not valid YAML: {problem}"
    context, start = getattr(error, "context", None), getattr(error, "context_mark", None)
    if context and start is not None:
        line += f" ({context} that began at line {start.line + 1}, column {start.column + 1})"
    return line


def load_study_file(design: str, extra_dirs: Sequence[Path] = (),
                    parsers: Mapping[str, Callable[[Any, str], Any]] | None = None
                    ) -> StudyFile:
    """Read and check the study file ``design`` (a name or a path). ``parsers`` read the
    fields this module does not know (``parse(value, "study file <path>")``, one
    ValueError line for a bad value): a study kind's own fields."""
    parsers = {k: v for k, v in (parsers or {}).items() if k not in STUDY_FILE_FIELDS}
    allowed = (*STUDY_FILE_FIELDS, *parsers)
    path, text = _find(design, extra_dirs)
    where = f"study file {path}"
    try:
        data = yaml.load(text, Loader=_UniqueKeyLoader)  # noqa: S506 - a SafeLoader subclass
    except yaml.YAMLError as error:
        raise ValueError(_yaml_error(where, error)) from None
    if not isinstance(data, dict):
        raise ValueError(f"{where}: expected a mapping with factors and outputs")
    unknown = sorted(set(data) - set(allowed))
    if unknown:
        raise ValueError(f"{where}: unknown field(s) {unknown}; allowed: "
                         f"{', '.join(allowed)}")
    outputs = data.get("outputs") or []
    if not isinstance(outputs, list) or not all(isinstance(m, str) for m in outputs):
        raise ValueError(f"{where}: outputs must be a list of metric names")
    known = known_metrics()
    for metric in outputs:
        if metric not in known:
            raise ValueError(f"{where}: unknown metric {metric!r} in outputs: available "
                             f"metrics are {', '.join(known)}")
    factors = data.get("factors")
    if not factors:
        raise ValueError(f"{where}: no factors")
    if not isinstance(factors, dict):
        raise ValueError(f"{where}: factors must be a mapping of parameter keys to ranges")
    fit_groups = data.get("fit_groups") or []
    if not isinstance(fit_groups, list) or not all(isinstance(g, str | int | float)
                                                   for g in fit_groups):
        raise ValueError(f"{where}: fit_groups must be a list of target group names")
    targets = data.get("targets") or ""
    if not isinstance(targets, str):
        raise ValueError(f"{where}: targets must be the path of a CSV file")
    change_weight = data.get("change_weight", 0.0)
    if isinstance(change_weight, bool) or not isinstance(change_weight, int | float) \
            or not (change_weight >= 0 and math.isfinite(change_weight)):
        raise ValueError(f"{where}: change_weight = {change_weight!r} is not allowed: must "
                         "be a number >= 0")
    name = Path(path).stem
    return StudyFile(name, path, text, str(data.get("description") or ""), tuple(outputs),
                     _check_overrides(data.get("overrides"), where), dict(factors),
                     parse_objectives(data.get("objectives"), where, required=False),
                     parse_constraints(data.get("constraints"), where),
                     parse_search(data.get("search"), where), targets,
                     tuple(str(g) for g in fit_groups), float(change_weight),
                     tuple(f for f in allowed if f in data),
                     {k: parse(data[k], where) for k, parse in parsers.items() if k in data})


def check_fields_read(study_file: StudyFile, kind: str,
                      fields_read: Mapping[str, Sequence[str]]) -> None:
    """Refuse a study file whose fields ``kind`` would ignore (``study=sobol`` on a file
    with objectives and constraints), naming them and the kinds that read them;
    ``fields_read`` gives the fields each kind reads."""
    read = fields_read.get(kind)
    if read is None:
        return
    ignored = [f for f in study_file.given if f not in read]
    if not ignored:
        return
    readers = sorted(k for k, fields in fields_read.items() if set(ignored) <= set(fields)) \
        or sorted({k for f in ignored for k, fields in fields_read.items() if f in fields})
    raise ValueError(
        f"study file {study_file.path}: study={kind} would ignore its "
        f"{', '.join(ignored)}: {'they are' if len(ignored) > 1 else 'it is'} read by "
        f"study={'|'.join(readers)}; choose that study, or a study file without "
        f"{'them' if len(ignored) > 1 else 'it'} (study={kind} reads "
        f"{', '.join(read)})")


def check_model_overrides(study_file: StudyFile, execution_prefixes: Sequence[str]) -> None:
    """Refuse a study file's override of how the job runs (a key starting with one of
    ``execution_prefixes``: ``study.``, ``hydra.``, ...): it would be ignored, as a
    study file's overrides set the model of every row."""
    for i, item in enumerate(study_file.overrides):
        if item.lstrip("+~").startswith(tuple(execution_prefixes)):
            raise ValueError(f"study file {study_file.path}: overrides[{i}] = {item!r} would "
                             "be ignored: a study file's overrides set the model of every "
                             "row (tool.*, hav.*, glove.*, workpiece.*, sim.*, exposure.*); "
                             "give how the study runs on the command line")


def check_factors_not_fixed(study_file: StudyFile, factors: Sequence[Factor],
                            base: Sequence[str]) -> None:
    """Refuse a value that the study file's ``overrides`` (or the command line, in
    ``base``) fixes for a factor with absolute bounds that every row sets (a design's):
    the override would be silently ignored. A relative range scales the value given."""
    where = f"study file {study_file.path}"
    for factor in factors:
        body = study_file.factors.get(factor.name)
        if isinstance(body, dict) and "relative" in body:
            continue  # an override sets the value the range is relative to
        span = f"[{factor.low:g}, {factor.high:g}]"
        for item in base:
            if item.partition("=")[0].strip().lstrip("+") != factor.name:
                continue
            if item in study_file.overrides:
                raise ValueError(f"{where}: overrides sets {item}, but factors.{factor.name} "
                                 f"varies it over {span} in every row: the override would "
                                 "be ignored; drop one of them")
            raise ValueError(f"{item} has no effect: {where} varies {factor.name} over "
                             f"{span} in every row; drop it (a relative range, "
                             f"{{relative: [low, high]}}, would scale the value you give)")


def check_range_factors(study_file: StudyFile, kind: str, groups: Sequence[str],
                        drawing_kinds: Sequence[str]) -> None:
    """Refuse, for a ``kind`` that varies each factor over a range, a factor it cannot
    read as one and name the kinds that do (``drawing_kinds``, which draw factors from
    distributions): a config group (its options are drawn only there) or a
    distribution (an uncertainty study file)."""
    where = f"study file {study_file.path}"
    drawn = f"study={'|'.join(drawing_kinds) or 'uncertainty'}"
    ranges = ("[low, high], {relative: [low, high]} or {low: L, high: H, scale: log}")
    for key, body in study_file.factors.items():
        if key in groups:
            raise ValueError(
                f"{where}: factors.{key}: {key} is a config group, whose options are drawn "
                f"only in {drawn} ({{distribution: discrete, options: {{NAME: p, ...}}}}); "
                f"study={kind} varies numeric parameters: to compare {key} options, run "
                f"the study once per option ({key}=NAME on the command line)")
        if isinstance(body, dict) and "distribution" in body:
            raise ValueError(
                f"{where}: factors.{key} is a distribution ({{distribution: "
                f"{body['distribution']}, ...}}): this is an uncertainty study file, to "
                f"run with {drawn}; study={kind} varies each factor over a range: "
                f"{ranges}")


def _numeric_parameter(case: Case, key: str, where: str) -> float:
    """The value of the numeric parameter ``key`` in ``case`` (a ValueError otherwise)."""
    try:
        return case.numeric(key)
    except ValueError as error:
        raise ValueError(f"{where}: factors.{key}: {error}") from None


def design_factors(study_file: StudyFile, case: Case) -> list[Factor]:
    """Factors with absolute bounds (``relative`` ranges times the case's value), each
    a numeric parameter of ``case`` whose both bounds its declaration accepts."""
    where = f"study file {study_file.path}"
    spec = {}
    for key, body in study_file.factors.items():
        if not isinstance(key, str):
            raise ValueError(f"{where}: factor key {key!r} is not a dotted parameter key")
        nominal = _numeric_parameter(case, key, where)
        if isinstance(body, dict) and "relative" in body:
            scale = body["relative"]
            if (not isinstance(scale, list) or len(scale) != 2
                    or not all(isinstance(v, int | float) and not isinstance(v, bool)
                               for v in scale)):
                raise ValueError(f"{where}: factors.{key}.relative must be [low, high] "
                                 f"factors, got {scale!r}")
            rest = {k: v for k, v in body.items() if k != "relative"}
            spec[key] = {"low": float(scale[0]) * nominal, "high": float(scale[1]) * nominal,
                         **rest}
        else:
            spec[key] = body
    try:
        factors = factors_from_spec(spec)
    except ValueError as error:
        raise ValueError(f"{where}: {error}") from None
    for factor in factors:
        for bound in ("low", "high"):
            value = getattr(factor, bound)
            try:
                case.with_values(typed_row(case, {factor.name: value}))
            except ValueError as error:
                raise ValueError(f"{where}: factors.{factor.name}.{bound} = {value:g} is not "
                                 f"a valid value: {error}") from None
    return factors


def check_integer_values(key: str, values: Sequence[float], where: str) -> None:
    """A one-line ValueError when a value an integer parameter ``key`` would be set to is
    not a whole number (it would be rounded: 4.5 runs as 4)."""
    odd = [v for v in values if not math.isclose(v, round(v), rel_tol=0.0, abs_tol=1e-9)]
    if odd:
        shown = ", ".join(f"{v:g}" for v in values[:8]) + (", ..." if len(values) > 8 else "")
        raise ValueError(f"{where}: {key} is an integer parameter, and {odd[0]:g} (of "
                         f"{shown}) is not an integer: it would run rounded, as "
                         f"{int(round(odd[0]))}")


def _integral_level_counts(low: int, high: int, limit: int = 64) -> list[int]:
    """The level counts that put every level of ``[low, high]`` on an integer."""
    return [n for n in range(2, min(high - low + 1, limit) + 1) if (high - low) % (n - 1) == 0]


def check_integer_factors(study_file: StudyFile, factors: Sequence[Factor], case: Case, *,
                          continuous: str | None = None, levels: int | None = None,
                          even_levels: bool = False) -> None:
    """Refuse an integer parameter's factor whose values would be rounded: bounds that are
    not whole numbers; levels between integers (``[1, 8]`` in 3 levels: 1, 4.5, 8) of a
    study that runs ``levels`` levels per factor (``even_levels``: Morris, whose level
    counts are even); any integer factor of a study that draws continuous values
    (``continuous`` says how: ``"a Sobol design samples"``)."""
    for factor in factors:
        if case.field_type(factor.name) is not int:
            continue
        place = f"study file {study_file.path}: factors.{factor.name}"
        check_integer_values(factor.name, [factor.low, factor.high], f"{place} bounds")
        if continuous:
            raise ValueError(f"{place}: {factor.name} is an integer parameter: {continuous} "
                             "continuous values, which would run rounded; vary it in "
                             "study=grid or study=optimize, or fix it in overrides")
        if levels is not None:
            values = [float(v) for v in factor.levels(levels)]
            try:
                check_integer_values(factor.name, values, f"{place} in study.levels = "
                                                          f"{levels} levels")
            except ValueError as error:
                counts = _integral_level_counts(int(round(factor.low)),
                                                int(round(factor.high)))
                if even_levels:
                    counts = [n for n in counts if n % 2 == 0]
                hint = (f"; study.levels = {' or '.join(map(str, counts[:4]))} keeps every "
                        "level on an integer" if counts and factor.scale == "linear" else
                        "; use a linear range whose width is a multiple of study.levels - 1")
                raise ValueError(f"{error}{hint}") from None


def typed_row(case: Case, row: dict[str, float]) -> dict[str, Any]:
    """A design row with the values of integer parameters as ints (grid levels and
    samples are floats; :func:`check_integer_factors` has made sure they are whole)."""
    return {key: int(round(value)) if case.field_type(key) is int else value
            for key, value in row.items()}
