"""One-line messages for bad input at the command line.

Hydra reports a bad override with several lines (and the structured-config node it
failed in); a user wants the key, the value and what is allowed. :func:`precheck`
composes the command line's overrides the way the run will (each value of a sweep
separately), converts them into model dataclasses and checks a design study's file,
so that every bad input stops before Hydra starts, with :func:`one_line`'s message.
"""

from __future__ import annotations

import difflib
import re
from collections.abc import Sequence

from omegaconf import OmegaConf
from omegaconf.errors import ConfigAttributeError, ConfigKeyError, ValidationError

__all__ = ["one_line", "precheck", "split_sweeps", "check_study_keys"]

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


#: The study keys each kind that is not a design study reads (a design study reads
#: them all, or checks them itself).
_STUDY_KEYS_USED = {"single": (), "chapter4": ("n_jobs",)}


def check_study_keys(kind: str, overrides: list[str]) -> None:
    """Refuse ``study.<key>=...`` overrides that ``kind`` would ignore, so that
    ``python -m hammerstudy study.n=128`` (``study=`` forgotten) is not one silent run."""
    if kind not in _STUDY_KEYS_USED:
        return
    for override in overrides:
        key = override.lstrip("+~").split("=", 1)[0]
        if key.startswith("study.") and key[len("study."):] not in _STUDY_KEYS_USED[kind]:
            used = _STUDY_KEYS_USED[kind]
            reads = (f"it reads {', '.join('study.' + k for k in used)} only" if used
                     else "a single run reads no study.* key")
            remedy = ("drop it" if kind != "single" else
                      "choose a study, e.g. study=sobol study.design=design_sensitivity")
            raise ValueError(f"{key} has no effect with study={kind} ({reads}); {remedy}")


def precheck(overrides: Sequence[str]) -> None:
    """Compose and convert every configuration the command line will run; raise on the
    first bad one (with the error as Hydra's composition or our validation gives it).
    A design study's file, factors and overrides are checked too."""
    from .build import build_case, check_group_choices, compose_checked, reference_overrides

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
    variants = [plain] + [[*plain, f"{key}={value}"] for key, values in sweeps for value in values]
    for variant in variants:
        check_group_choices(variant)
        cfg = compose_checked(variant)
        check_study_keys(str(cfg.study.kind), variant)
        build_case(cfg, reference_cfg=compose_checked(reference_overrides(variant)))
        if cfg.study.kind in ("grid", "sobol", "morris", "optimize", "calibrate"):
            from .studies import prepare_study

            prepare_study(cfg, variant)
