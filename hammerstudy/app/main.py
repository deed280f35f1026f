"""The Hydra entry point: ``python -m hammerstudy [overrides]``.

Composes ``conf/config.yaml`` (tool, hand-arm, glove, workpiece, solver and study
groups) and runs what ``study`` asks for:

* ``study=single`` (default): one simulation; prints what ran, its metrics (beside the
  thesis's nominal values when the tool, hand and workpiece are nominal) and its
  exposure verdict (:mod:`hammerstudy.report.single_run`), writes
  ``metrics.json`` and a one-row Parquet store into the run directory, and with
  ``rerun=save`` the time series as ``run.rrd`` (``rerun=spawn`` opens the viewer).
  In a multirun (``-m``) every job adds its row to the sweep directory's store and
  the sweep is collected into ``results.parquet`` when it ends (also when jobs failed).
* ``study=grid|sobol|morris|optimize|calibrate|uncertainty|compare``: a study of a study file
  (``study.design=...``), run inside this one job by its kind
  (:mod:`hammerstudy.app.studies`, :mod:`hammerstudy.kinds`).
* ``study=chapter4``: the thesis's Tables 4.3-4.14 beside ours.

Ctrl-C and SIGTERM end the command with one line, "interrupted (...) ... run the same
command to resume", and exit code 130 or 143, whenever they come: while this module's
imports load (about 2 s: nothing runs yet, the command exits at once), during a study
(it stops its workers, stores what finished and says how much), and again while it
does so (ignored for :data:`STOP_GRACE_S` s so that the stop completes; one after that
exits at once).
"""

from __future__ import annotations

import atexit
import os
import signal
import sys
import time
from typing import Any

#: Ctrl-C and SIGTERM (a ``kill``, a batch scheduler's pre-emption) stop a study.
_STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)

#: After the first Ctrl-C or SIGTERM, how long further ones are ignored while the study
#: stops its workers and stores what finished [s]; one after that exits at once.
STOP_GRACE_S = 10.0


def _signal_name(signum: int) -> str:
    return "SIGTERM" if signum == signal.SIGTERM else "Ctrl-C"


def _exit_code(signal_name: str) -> int:
    return 143 if signal_name == "SIGTERM" else 130


def _interrupted_line(signal_name: str) -> str:
    return (f"hammerstudy: interrupted ({signal_name}); what finished is stored: run the "
            "same command to resume")


def _quit_now(signum: int, frame=None) -> None:  # noqa: ARG001 - a signal handler
    """Exit at once with the interrupted line: before anything runs (the imports), or
    when a stop has not ended :data:`STOP_GRACE_S` s after the first signal. Finished
    rows are stored already (every part is written atomically) and the workers follow
    this process (they watch it: :func:`hammerstudy.study.runner._guard_worker`)."""
    name = _signal_name(signum)
    line = (_interrupted_line(name) + "\n").encode()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, RuntimeError, ValueError):  # closed, or in the middle of a write
            pass
    try:  # not print(): the main thread may be inside a write to sys.stderr
        os.write(sys.stderr.fileno(), line)
    except (OSError, AttributeError, ValueError):  # no file descriptor (redirected)
        try:
            sys.stderr.write(line.decode())
            sys.stderr.flush()
        except (OSError, RuntimeError, ValueError):
            pass
    os._exit(_exit_code(name))


def _install(handler) -> dict[int, Any]:
    """``handler`` for Ctrl-C and SIGTERM (not where they are ignored, as under
    ``nohup``); the previous handlers."""
    previous: dict[int, Any] = {}
    for signum in _STOP_SIGNALS:
        current = signal.getsignal(signum)
        if current is signal.SIG_IGN:
            continue
        try:
            signal.signal(signum, handler)
        except ValueError:  # not the main thread: signals stay as they are
            return previous
        previous[signum] = current
    return previous


def _invoked_as_cli() -> bool:
    """``python -m hammerstudy`` or the ``hammerstudy`` script (not an import by a test,
    a report or a worker process)."""
    spec = getattr(sys.modules.get("__main__"), "__spec__", None)
    script = os.path.basename(sys.argv[0]) if sys.argv else ""
    return getattr(spec, "name", None) == "hammerstudy.__main__" or script == "hammerstudy"


def _ignore_at_the_end() -> None:
    """The last exit handler: Ctrl-C and SIGTERM are ignored from here on. Python puts
    back their default action (death by the signal: exit code -2 or -15) after the exit
    handlers, while it takes its modules down, which can take a moment."""
    for signum in _STOP_SIGNALS:
        signal.signal(signum, signal.SIG_IGN)


if _invoked_as_cli():  # before the imports below, which take about 2 s
    _install(_quit_now)
    atexit.register(_ignore_at_the_end)  # first registered: run last

# The imports below come after the handlers above on purpose (E402).
import json  # noqa: E402
import logging  # noqa: E402
import math  # noqa: E402
from pathlib import Path  # noqa: E402

import hydra  # noqa: E402
from hydra.core.hydra_config import HydraConfig  # noqa: E402
from hydra.types import RunMode  # noqa: E402
from omegaconf import DictConfig  # noqa: E402

from ..report.chapter4 import nominal_thesis_values  # noqa: E402
from ..report.single_run import single_run_text  # noqa: E402
from ..sim.run import SimulationError, set_cache_dir, simulate_case  # noqa: E402
from ..study.execute import StudyInterrupted  # noqa: E402
from ..study.store import RunStore, record_failure, record_from_result  # noqa: E402
from .build import (  # noqa: E402
    APP_JOBS,
    CACHE_DIR,
    build_case,
    compose_checked,
    reference_overrides,
)
from .compose import CONF_MODULE, add_config_dir  # noqa: E402
from .errors import one_line  # noqa: E402
from .precheck import check_output_directory, precheck  # noqa: E402
from .schema import register_schemas  # noqa: E402

log = logging.getLogger("hammerstudy")

_DEBUG = False
_USER_ERRORS = (ValueError, SimulationError)


def _is_nominal(overrides: list[str]) -> bool:
    return all(o.startswith(("sim.", "solver=", "hydra", "rerun", "study")) for o in overrides)


def _group_choices() -> dict[str, str]:
    choices = HydraConfig.get().runtime.choices
    return {k: str(v) for k, v in choices.items() if not k.startswith("hydra") and v is not None}


def _fail(error: BaseException) -> None:
    if _DEBUG:
        raise error
    # SystemExit passes through Hydra's error reporting: one line, no traceback
    print(f"hammerstudy: error: {error}", file=sys.stderr)
    sys.exit(2)


@hydra.main(config_path=f"pkg://{CONF_MODULE}", config_name="config", version_base="1.3")
def _main(cfg: DictConfig) -> float:
    hydra_cfg = HydraConfig.get()
    overrides = list(hydra_cfg.overrides.task)
    kind = cfg.study.kind
    try:
        if kind not in APP_JOBS:  # a study kind (hammerstudy.kinds)
            from .studies import run_study

            root = run_study(cfg, overrides, _group_choices())
            print(f"study store: {root}\nreport: {root / 'report.md'}")
            return 0.0
        if kind == "chapter4":
            from .reports import main as reports_main

            # every other override goes to the comparison, which refuses (one line) what
            # would contradict the thesis's cases rather than ignore it
            extra = [o for o in overrides if not o.lstrip("+~").startswith(
                ("study", "hydra", "rerun", "resume", "force"))]
            args = ["chapter4", "--out", hydra_cfg.runtime.output_dir,
                    "--jobs", str(cfg.study.n_jobs), *extra]
            code = reports_main(args)
            if code:  # its one-line message is printed: exit with its code
                sys.exit(code)
            return 0.0
    except _USER_ERRORS as error:
        _fail(error)
    return _single(cfg, overrides, hydra_cfg)


def _single(cfg: DictConfig, overrides: list[str], hydra_cfg) -> float:
    out = Path(hydra_cfg.runtime.output_dir)
    multirun = hydra_cfg.mode == RunMode.MULTIRUN
    store = RunStore(Path(hydra_cfg.sweep.dir) if multirun else out)
    study_id = Path(hydra_cfg.sweep.dir).name if multirun else "single"
    index = int(hydra_cfg.job.num) if multirun else 0
    try:
        case = build_case(cfg, reference_cfg=compose_checked(reference_overrides(overrides)))
        stored = multirun and cfg.resume and not cfg.force
        if stored and case.config_hash in store.completed_run_ids():
            log.info("job %d: already stored (resume=true; force=true reruns it)", index)
            return math.nan
        set_cache_dir(CACHE_DIR)
        result = simulate_case(case)
    except _USER_ERRORS as error:
        if not multirun:
            _fail(error)
        # a sweep goes on: the failed job is a row with its reason
        kind = error.kind if isinstance(error, SimulationError) else "invalid-input"
        store.write_part(
            [
                record_failure(
                    None,
                    study_id=study_id,
                    sample_index=index,
                    error=error,
                    kind=kind,
                    group_choices=_group_choices(),
                    overrides=overrides,
                )
            ]
        )
        log.error("job %d failed: %s", index, error)
        return math.nan
    reference = nominal_thesis_values() if _is_nominal(overrides) else None
    print(single_run_text(case, result, reference=reference, choices=_group_choices(),
                          overrides=overrides))
    record = record_from_result(
        result,
        study_id=study_id,
        sample_index=index,
        group_choices=_group_choices(),
        overrides=overrides,
    )
    store.write_part([record])
    if not multirun:
        store.collect()
    summary = {
        "regime": result.regime,
        "orbit": result.orbit,
        "period_revs": result.period_revs,
        "orbit_residual": result.residual,
        "floquet_multipliers": [[float(m.real), float(m.imag)] for m in
                                result.floquet_multipliers],
        "starts": result.starts,
        "metrics": result.metrics,
        "config_hash": case.config_hash,
        "run_id": case.config_hash,  # the run's id in every store (runs show / diff)
        "initial_state": result.initial_state.strategy,
        "wall_time_s": result.wall_time_s,
        "solver_stats": result.stats,
    }
    (out / "metrics.json").write_text(json.dumps(summary, indent=2, default=float))
    if cfg.rerun != "off":
        from ..report.rerun_log import log_series

        path = out / "run.rrd" if cfg.rerun == "save" else None
        log_series(
            result.series,
            path=path,
            spawn=cfg.rerun == "spawn",
            recording_name=f"{study_id}-{index}",
        )
        if path:
            log.info("rerun recording: %s (open with: rerun %s)", path, path)
    log.info("run directory: %s", out)
    return float(result.metrics["handle_acc_hw_rms_m_s2"])


class Terminated(KeyboardInterrupt):
    """SIGTERM, handled like Ctrl-C: finished rows stored, workers stopped."""

    signal_name = "SIGTERM"


#: When the first Ctrl-C or SIGTERM of this command came (``time.monotonic()``).
_first_stop: float | None = None


def _on_stop_signal(signum, frame) -> None:  # noqa: ARG001 - the signal module's signature
    """The first Ctrl-C or SIGTERM raises (KeyboardInterrupt, :class:`Terminated`): the
    study stops its workers, stores what finished and ends with its one line. Another
    one while it does so is ignored (it would break off the stop and kill this process
    by signal, or leave it waiting for workers no one stops), for up to
    :data:`STOP_GRACE_S` s; one after that exits at once (:func:`_quit_now`)."""
    global _first_stop
    now = time.monotonic()
    if _first_stop is None:
        _first_stop = now
        raise Terminated() if signum == signal.SIGTERM else KeyboardInterrupt()
    if now - _first_stop < STOP_GRACE_S:
        return
    _quit_now(signum)


def main() -> None:
    """Console entry point; bad input ends with a one-line error and exit code 2
    (``--debug`` shows the traceback); Ctrl-C and SIGTERM with one line saying what is
    stored and exit code 130 or 143."""
    global _first_stop
    _first_stop = None
    previous = _install(_on_stop_signal)
    try:
        _run()
    except StudyInterrupted as interrupt:
        print(f"hammerstudy: {interrupt.line()}", file=sys.stderr)
        sys.exit(_exit_code(interrupt.signal_name))
    except KeyboardInterrupt as interrupt:
        name = getattr(interrupt, "signal_name", "Ctrl-C")
        print(_interrupted_line(name), file=sys.stderr)
        sys.exit(_exit_code(name))
    finally:
        # a command keeps them to its end (a signal while the interpreter shuts down,
        # its workers with it, is one of the stop); a call in a process (a test) restores
        if not _invoked_as_cli():
            for signum, handler in previous.items():
                signal.signal(signum, handler)


def _run() -> None:
    global _DEBUG
    register_schemas()
    logging.captureWarnings(True)  # runner warnings go to the job log, not stderr
    if "--debug" in sys.argv:
        sys.argv.remove("--debug")
        _DEBUG = True
    from hydra._internal.utils import get_args_parser

    args, _ = get_args_parser().parse_known_args(sys.argv[1:])
    overrides = list(args.overrides or [])
    if args.config_dir:
        try:
            add_config_dir(args.config_dir)
        except ValueError as error:
            print(f"hammerstudy: error: {error}", file=sys.stderr)
            sys.exit(2)
    if _DEBUG:
        os.environ["HYDRA_FULL_ERROR"] = "1"
    if not (args.help or args.hydra_help or args.cfg or args.info or args.shell_completion):
        try:
            precheck(overrides)
            check_output_directory(overrides, bool(args.multirun))
        except Exception as error:  # noqa: BLE001 - every bad input ends in one line
            if _DEBUG:
                raise
            print(f"hammerstudy: error: {one_line(error)}", file=sys.stderr)
            sys.exit(2)
    if args.help:
        _help()
        return
    _main()


def _help() -> None:
    """Hydra's ``--help``, without the schema entries the ConfigStore adds to each group
    (``*_schema``, ``_common``): they are not options a user can choose."""
    import contextlib
    import io

    text = io.StringIO()
    with contextlib.redirect_stdout(text):
        try:
            _main()
        except SystemExit as done:
            if done.code not in (0, None):
                raise
    print(hide_schema_options(text.getvalue()), end="")


def hide_schema_options(help_text: str) -> str:
    """The lines ``group: a, b_schema, c`` of a Hydra help text without the schema
    options (names ending in ``_schema`` or starting with ``_``)."""
    out = []
    for line in help_text.splitlines(keepends=True):
        group, sep, options = line.partition(": ")
        if sep and group.isidentifier() and "," in options:
            kept = [o for o in (x.strip() for x in options.split(","))
                    if o and not o.endswith("_schema") and not o.startswith("_")]
            line = f"{group}: {', '.join(kept)}\n"
        out.append(line)
    return "".join(out)
