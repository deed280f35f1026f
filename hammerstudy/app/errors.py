"""One-line messages for bad input at the command line.

Hydra reports a bad override with several lines (and the structured-config node it
failed in); a user wants the key, the value and what is allowed: :func:`one_line`. This
module also reads the overrides as Hydra's lexer will (:func:`check_override_syntax`:
a Unicode minus, a non-ASCII key, ``tool..speed_bpm``; :func:`split_sweeps`) and words
the warning for a key given twice (:func:`duplicate_keys_warning`: Hydra keeps the last
value). It imports nothing of the app but :mod:`.compose` (for the known keys), so that
every other module may use it; the check of a whole command line before Hydra starts
is :func:`hammerstudy.app.precheck.precheck`.
"""

from __future__ import annotations

import difflib
import re
import unicodedata
from collections.abc import Sequence

from omegaconf import OmegaConf
from omegaconf.errors import ConfigAttributeError, ConfigKeyError, ValidationError

__all__ = ["one_line", "split_sweeps", "check_override_syntax", "duplicate_keys_warning",
           "KEY_SHAPE"]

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
