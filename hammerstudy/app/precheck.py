"""Check a whole command line before Hydra starts: :func:`precheck`.

It composes the command line's overrides the way the run will (each value of a sweep
separately), converts them into model dataclasses and checks a study's file, so that
every bad input stops before Hydra starts, with :func:`~.errors.one_line`'s message.
It also refuses what would be silently ignored or changed (a study key the chosen kind
does not read, a sweep ``a,b`` without ``-m``, a run directory that cannot be written),
and warns in one line of a key given twice (Hydra keeps the last value).
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from pathlib import Path

from ..study.session import cannot_write
from .build import (
    APP_JOBS,
    CHOICE_GROUPS,
    build_case,
    check_group_choices,
    compose_checked,
    config_node,
    reference_overrides,
)
from .errors import check_override_syntax, duplicate_keys_warning, split_sweeps

__all__ = ["precheck", "check_study_keys", "check_output_directory", "APP_JOB_KEYS"]


def _not_a_sweep(key: str, values: list[str], cfg) -> str:
    """The message for ``key=a,b`` (a sweep) in a single run: what the key takes."""
    from omegaconf import ListConfig
    from omegaconf.nodes import FloatNode, IntegerNode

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
#: The study keys the app's own jobs read: a single run none, the thesis comparison its
#: worker count. Each study kind declares its own (:attr:`hammerstudy.kinds.base.
#: StudyKind.keys`).
APP_JOB_KEYS = {"single": (), "chapter4": ("n_jobs",)}


def check_study_keys(kind: str, overrides: list[str]) -> None:
    """Refuse ``study.<key>=...`` overrides that ``kind`` would ignore, so that
    ``python -m hammerstudy study.n=128`` (``study=`` forgotten) is not one silent run,
    and ``study=grid study.trajectories=8`` not a grid with another id."""
    keys = [o.lstrip("+~").split("=", 1)[0] for o in overrides]
    if not any(k.startswith("study.") for k in keys):
        return
    if kind in APP_JOB_KEYS:
        used: tuple[str, ...] = APP_JOB_KEYS[kind]
        study_kinds = ()
    else:
        from ..kinds import registered

        study_kinds = registered()
        known = {k.name: k for k in study_kinds}
        if kind not in known:
            return  # not a kind: building the settings says so
        used = known[kind].reads()
    for key in keys:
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
        own = [f"study.{k}" for k in known[kind].keys]
        readers = [k.name for k in study_kinds if name in k.reads()]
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
        if cfg.study.kind not in APP_JOBS:
            from .studies import prepare_study  # a study's imports: only when one is asked

            prepare_study(cfg, variant)
    warning = duplicate_keys_warning(overrides)
    if warning:
        # the run directory's check comes after this one in main: do it first, so that a
        # refused command still ends in one line, not a warning and an error
        check_output_directory(list(overrides), multirun)
        print(f"hammerstudy: warning: {warning}", file=sys.stderr)


def check_output_directory(overrides: list[str], multirun: bool) -> None:
    """The run (or sweep) directory must be writable before Hydra starts: one line
    naming the key otherwise (an existing empty directory is all it leaves)."""
    key = "hydra.sweep.dir" if multirun else "hydra.run.dir"
    given = [o.partition("=")[2] for o in overrides if o.partition("=")[0] == key]
    directory = Path(given[-1]) if given else Path("outputs")
    reason = cannot_write(directory)
    if reason:
        where = f"{key} = {str(directory)!r}" if given else \
            f"the working directory {str(Path.cwd())!r}"
        raise ValueError(f"{where}: cannot write the run directory there ({reason}); run "
                         f"from a writable directory or set {key}=...")
