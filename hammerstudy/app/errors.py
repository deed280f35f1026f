"""One-line messages for bad input at the command line.

Hydra reports a bad override with several lines (and the structured-config node it
failed in); a user wants the key, the value and what is allowed. :func:`precheck`
composes the command line's overrides the way the run will (each value of a sweep
separately), converts them into model dataclasses and checks a design study's file,
so that every bad input stops before Hydra starts, with :func:`one_line`'s message.

It also refuses what would be silently ignored or changed (a study key the chosen kind
does not read, a sweep ``a,b`` without ``-m``, an override Hydra's lexer cannot read),
and warns in one line of a key given twice (Hydra keeps the last value).
"""

from __future__ import annotations

import difflib
import re
import sys
import unicodedata
from collections.abc import Sequence

from omegaconf import OmegaConf
from omegaconf.errors import ConfigAttributeError, ConfigKeyError, ValidationError

from ..study.settings import STUDY_FILE_KINDS

__all__ = ["one_line", "precheck", "split_sweeps", "check_study_keys", "check_override_syntax",
           "duplicate_keys_warning", "STUDY_KEYS_READ"]

_TYPE_NAMES = {"Float": "a number", "Integer": "an integer", "Boolean": "true or false"}


def _known_keys(full_key: str) -> list[str]:
    from .compose import compose

    parent, _, _ = full_key.rpartition(".")
    node = compose([]) if not parent else OmegaConf.select(compose([]), parent)
    if node is None:
        return []
    return [f"{parent}.{k}" if parent else str(k) for k in node.keys()]


def _root(error: BaseException) -> BaseException:
    """Hydra wraps OmegaConf's error (which names the key) in its own; unwrap it."""
    from hydra.errors import ConfigCompositionException

    while isinstance(error, ConfigCompositionException):
        cause = error.__cause__ or error.__context__
        if cause is None:
            break
        error = cause
    return error


def one_line(error: BaseException) -> str:
    """The error as one line naming the key and what is allowed."""
    error = _root(error)
    full_key = getattr(error, "full_key", None)
    first = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
    if isinstance(error, ConfigAttributeError | ConfigKeyError) and full_key:
        close = difflib.get_close_matches(full_key, _known_keys(full_key), n=1)
        hint = f"; did you mean {close[0]}?" if close else ""
        return f"unknown configuration key {full_key!r}{hint}"
    if isinstance(error, ValidationError) and full_key:
        match = re.search(r"Value '(.*)' of type '(\w+)' could not be converted to (\w+)", first)
        if match:
            wanted = _TYPE_NAMES.get(match.group(3), match.group(3))
            return f"{full_key} = {match.group(1)!r} is not allowed: must be {wanted}"
        match = re.search(r"Value '(.*)' is not a valid bool", first)
        if match:
            return f"{full_key} = {match.group(1)!r} is not allowed: must be true or false"
        if "is not a ListConfig, list or tuple" in first:
            return (f"{full_key} is not allowed as a single value: it is a list, e.g. "
                    f"{full_key}=[a,b]")
        return f"{full_key}: {first}"
    if "does not support deletion" in first:
        return ("a configuration key cannot be deleted (~key): every parameter needs a "
                "value; set it with key=VALUE instead")
    if "Could not find" in first:  # Hydra: unknown group option
        return first.replace("In 'config': ", "")
    return first


def split_sweeps(overrides: Sequence[str]) -> tuple[list[str], list[tuple[str, list[str]]]]:
    """Plain overrides, and the sweeps as (key, values), by Hydra's own override parser
    (``a,b,c``, ``range(...)``, ``choice(...)``, ``glob(...)``)."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    plain, sweeps = [], []
    for parsed in OverridesParser.create().parse_overrides(list(overrides)):
        if parsed.is_sweep_override():
            sweeps.append((parsed.get_key_element(), list(parsed.sweep_string_iterator())))
        else:
            plain.append(parsed.input_line)
    return plain, sweeps


# ------------------------------------------------------------------ override syntax
#: What a key is, in Hydra's grammar: names (an ASCII letter or '_', then letters,
#: digits, '_' or '-') joined by '.' (or '/' for a group such as hydra/launcher), with an
#: optional @package; '+', '++' (add) or '~' (delete) may come first.
_NAME = r"[A-Za-z_][A-Za-z0-9_\-]*"
_KEY = re.compile(rf"(\+\+|\+|~)?{_NAME}([./]{_NAME})*(@{_NAME}(\.{_NAME})*)?")
KEY_SHAPE = ("a key is names of ASCII letters, digits and '_' joined by '.', "
             "e.g. tool.speed_bpm")
#: Characters that look like an ASCII minus and are not.
_MINUS_LIKE = "\u2212\u2010\u2011\u2012\u2013\u2014\u2015\ufe63\uff0d"


def _character(char: str) -> str:
    """``'−' (U+2212 MINUS SIGN)``."""
    name = unicodedata.name(char, "")
    return f"{char!r} (U+{ord(char):04X}{' ' + name if name else ''})"


def _key_problem(key: str) -> str | None:
    """What is wrong with ``key`` (without its '+'/'~' prefix), or None."""
    bare = key.lstrip("+~")
    if not bare:
        return "has no key before '='"
    odd = next((c for c in bare if ord(c) > 127), None)
    if odd is not None:
        return f"has the key {bare!r} with the character {_character(odd)}"
    if bare.startswith((".", "/")) or bare.endswith((".", "/")) or ".." in bare \
            or "//" in bare or "./" in bare or "/." in bare:
        return f"has the key {bare!r} with an empty name before or after a dot"
    for name in re.split(r"[./@]", bare):
        if name[:1].isdigit():
            return (f"has the key {bare!r}, which starts with a digit" if name == bare else
                    f"has the key {bare!r} with the name {name!r}, which starts with a digit")
    odd = next((c for c in bare if not (c.isalnum() or c in "_-./@")), None)
    if odd is not None:
        return f"has the key {bare!r} with the character {_character(odd)}"
    return None


#: ``scheme://user:password@`` in a value: the password is not repeated in a message.
_URL_PASSWORD = re.compile(r"(://[^:/@\s]*:)[^@\s]*@")


def check_override_syntax(item: str) -> None:
    """A one-line ValueError that quotes the override when Hydra's lexer or parser
    cannot read it (a Unicode minus, a non-ASCII key, ``tool..speed_bpm``, ``=1830``),
    and says what a key (or a value) must look like. A URL's password is quoted as
    ``***``."""
    try:
        _check_override_syntax(item)
    except ValueError as error:
        raise ValueError(_URL_PASSWORD.sub(r"\1***@", str(error))) from None


def _check_override_syntax(item: str) -> None:
    key, sep, value = item.partition("=")
    if not sep:
        return  # no '=': precheck says so
    problem = None if _KEY.fullmatch(key) else _key_problem(key)
    if problem:
        raise ValueError(f"override {item!r} {problem}: {KEY_SHAPE} (write key=value, "
                         "e.g. tool.speed_bpm=1830)")
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.errors import OverrideParseException

    try:
        OverridesParser.create().parse_overrides([item])
    except OverrideParseException as error:
        minus = next((c for c in value if c in _MINUS_LIKE), None)
        if minus is not None:
            fixed = "".join("-" if c in _MINUS_LIKE else c for c in value)
            raise ValueError(f"override {item!r}: {_character(minus)} is not the ASCII "
                             f"minus '-': write {key}={fixed}") from None
        odd = next((c for c in value if ord(c) > 127), None)
        if odd is not None:
            raise ValueError(f"override {item!r}: the value has the character "
                             f"{_character(odd)}, which an unquoted value cannot hold: "
                             "write numbers in ASCII, and quote text, e.g. "
                             f"{key}='{value}'") from None
        second = (str(error).strip().splitlines()[1:2] or [""])[0]
        detail = re.sub(r"\s*expecting \{.*", "", second).strip()
        raise ValueError(f"override {item!r} cannot be read as key=value"
                         f"{f' ({detail})' if detail else ''}: {KEY_SHAPE}; quote a value "
                         f"that holds special characters, e.g. {key}='...'") from None


def duplicate_keys_warning(overrides: Sequence[str]) -> str | None:
    """The warning line for keys given more than once (Hydra uses the last value), or
    None: ``tool.speed_bpm is given twice (1500, then 1600): the last, 1600, is used``."""
    seen: dict[str, list[str]] = {}
    for item in overrides:
        key, sep, value = item.partition("=")
        if sep:
            seen.setdefault(key.lstrip("+~"), []).append(value)
    parts = []
    for key, values in seen.items():
        if len(values) > 1:
            times = "twice" if len(values) == 2 else f"{len(values)} times"
            parts.append(f"{key} is given {times} ({', then '.join(values)}): the last, "
                         f"{key}={values[-1]}, is used")
    return "; ".join(parts) or None


def _not_a_sweep(key: str, values: list[str], cfg) -> str:
    """The message for ``key=a,b`` (a sweep) in a single run: what the key takes."""
    from omegaconf import ListConfig
    from omegaconf.nodes import FloatNode, IntegerNode

    from .build import CHOICE_GROUPS, config_node

    text = ",".join(values)
    sweep = f"to run each of {', '.join(values)} as its own job, add -m (--multirun)"
    if key in CHOICE_GROUPS:
        return (f"{key} = {text!r} names {len(values)} options where one is expected: "
                f"choose one, e.g. {key}={values[0]}; {sweep}")
    node = config_node(cfg, key)
    if isinstance(node, FloatNode | IntegerNode):
        wanted = "an integer" if isinstance(node, IntegerNode) else "a number"
        hint = (f" (a decimal point, not a comma: {key}={'.'.join(values)})"
                if len(values) == 2 and all(v.isdigit() for v in values) else "")
        return (f"{key} = {text!r} is a list where {wanted} is expected: write one "
                f"value{hint}; {sweep}")
    if isinstance(node, ListConfig):
        return (f"{key} = {text!r} is a list without brackets: write {key}=[{text}]; "
                f"{sweep}")
    return (f"{key} = {text!r} holds {len(values)} values where one is expected: quote it "
            f"for a text, {key}='{text}'; {sweep}")


# ------------------------------------------------------------------ study keys
_COMMON = ("kind", "design", "name", "n_jobs", "store_dir", "progress", "executor",
           "dask_address", "submitit_folder", "submitit_cluster", "slurm_partition",
           "timeout_min", "rows_per_job")
#: The study keys each kind reads; any other ``study.<key>=...`` on the command line
#: would be ignored (and would change a design study's id), so it is refused.
STUDY_KEYS_READ = {
    "single": (),
    "chapter4": ("n_jobs",),
    "grid": (*_COMMON, "levels"),
    "sobol": (*_COMMON, "n", "second_order", "seed", "num_resamples", "conf_level",
              "impute"),
    "morris": (*_COMMON, "levels", "trajectories", "seed", "num_resamples", "conf_level",
               "impute"),
    "optimize": (*_COMMON, "trials", "optuna_storage"),
    "calibrate": (*_COMMON, "trials"),
    "uncertainty": (*_COMMON, "n", "seed", "num_resamples", "conf_level"),
}


def check_study_keys(kind: str, overrides: list[str]) -> None:
    """Refuse ``study.<key>=...`` overrides that ``kind`` would ignore, so that
    ``python -m hammerstudy study.n=128`` (``study=`` forgotten) is not one silent run,
    and ``study=grid study.trajectories=8`` not a grid with another id."""
    if kind not in STUDY_KEYS_READ:
        return
    used = STUDY_KEYS_READ[kind]
    for override in overrides:
        key = override.lstrip("+~").split("=", 1)[0]
        name = key[len("study."):]
        if not key.startswith("study.") or name in used:
            continue
        if kind == "single":
            raise ValueError(f"{key} has no effect with study=single (a single run reads no "
                             "study.* key); choose a study, e.g. study=sobol "
                             "study.design=design_sensitivity")
        if kind == "chapter4":
            raise ValueError(f"{key} has no effect with study=chapter4 (it reads study.n_jobs "
                             "only); drop it")
        own = [f"study.{k}" for k in used if k not in _COMMON]
        readers = [k for k, keys in STUDY_KEYS_READ.items()
                   if name in keys and k not in ("single", "chapter4")]
        read_by = (f"{key} is read by study={'|'.join(readers)}" if readers
                   else f"no study reads {key}")
        raise ValueError(f"{key} has no effect with study={kind}, which reads "
                         f"{', '.join(own) or 'no design key'} (and the common study.* "
                         f"keys): {read_by}; drop it")


def _multirun_asked() -> bool:
    """Whether the command line (``sys.argv``) asks for a multirun (``-m``)."""
    from hydra._internal.utils import get_args_parser

    try:
        args, _ = get_args_parser().parse_known_args(sys.argv[1:])
    except SystemExit:  # pragma: no cover - Hydra's own parser refused the arguments
        return False
    return bool(args.multirun)


def precheck(overrides: Sequence[str], *, multirun: bool | None = None) -> None:
    """Compose and convert every configuration the command line will run; raise on the
    first bad one (with the error as Hydra's composition or our validation gives it).
    A design study's file, factors and overrides are checked too.

    ``multirun`` (default: whether ``sys.argv`` has ``-m``) says whether a sweep
    (``key=a,b``) is allowed. When every check passes, a key given more than once is
    reported in one warning line on stderr (Hydra uses its last value)."""
    from .build import (
        build_case,
        check_group_choices,
        compose_checked,
        reference_overrides,
    )

    if multirun is None:
        multirun = _multirun_asked() or any(
            o.replace(" ", "") in ("hydra.mode=MULTIRUN", "hydra.mode=multirun")
            for o in overrides)
    for item in overrides:
        check_override_syntax(item)
    user = [o for o in overrides if not o.lstrip("+~").startswith(("hydra.", "hydra/"))]
    for item in user:
        if item.startswith("~"):
            raise ValueError(f"{item[1:].partition('=')[0]}: a configuration key cannot be "
                             f"deleted ({item}): every parameter needs a value; set it "
                             "with key=VALUE instead")
        if "=" not in item:
            raise ValueError(f"override {item!r} has no value: write key=value "
                             "(e.g. tool.speed_bpm=2600)")
    plain, sweeps = split_sweeps(user)
    if sweeps and not multirun:
        check_group_choices(plain)
        key, values = sweeps[0]
        raise ValueError(_not_a_sweep(key, values, compose_checked(plain)))
    variants = [plain] + [[*plain, f"{key}={value}"] for key, values in sweeps for value in values]
    for variant in variants:
        check_group_choices(variant)
        cfg = compose_checked(variant)
        check_study_keys(str(cfg.study.kind), variant)
        build_case(cfg, reference_cfg=compose_checked(reference_overrides(variant)))
        if cfg.study.kind in STUDY_FILE_KINDS:
            from .studies import prepare_study

            prepare_study(cfg, variant)
    warning = duplicate_keys_warning(overrides)
    if warning:
        from .main import _check_output_directory

        # the run directory's check comes after this one in main: do it first, so that a
        # refused command still ends in one line, not a warning and an error
        _check_output_directory(list(overrides), multirun)
        print(f"hammerstudy: warning: {warning}", file=sys.stderr)
