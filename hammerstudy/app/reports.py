"""Report commands: ``python -m hammerstudy.app.reports {hand-arm,chapter4,continuation}``.

``hand-arm``: the linear hand-arm analyses (Tables 2.3, 2.6; DPMI and transmissibility
tables and plots like the thesis's Figures 2.7-2.14).
``chapter4``: every case of the thesis's Tables 4.3-4.14 simulated, each thesis value
beside ours with the error and whether the change from the table's nominal case agrees
in direction; rows where no reading of the equations reproduces the thesis
(``docs/model.md#where-the-model-and-the-thesis-disagree``) are flagged, not hidden.
``continuation KEY=LOW:HIGH:POINTS [OVERRIDE ...]``: the steady state followed through
the parameter's range (at most 1000 points), up and down
(:mod:`hammerstudy.sim.continuation`), as CSV and bifurcation diagrams
(:mod:`hammerstudy.report.continuation`).

Bad input is refused before any run, as the main app refuses it: every override is
composed and validated like the main app's, ``--out`` must be writable,
``--jobs`` at least 1; one line ``hammerstudy reports: error: ...`` and exit code 2.
"""

from __future__ import annotations

import argparse
import csv
import math
import re
import sys
from importlib import resources
from pathlib import Path

import numpy as np
import yaml
from omegaconf import OmegaConf

from ..report.chapter4 import (
    Chapter4Spec,
    case_overrides,
    compare,
    thesis_rows,
    write_chapter4_report,
)
from ..report.continuation import DEFAULT_METRICS as DEFAULT_CONTINUATION_METRICS
from ..report.hand_arm import BENT_ARM_OPTIONS, GLOVE_OPTION, HAV_OPTIONS, write_report
from ..sim.integrate import SimulationError
from ..study.study_file import check_integer_values
from .build import hand_arm_model, simulate
from .compose import compose

__all__ = ["hand_arm_cases", "chapter4_comparison", "main"]

CHAPTER4_TABLES = tuple(f"4.{i}" for i in range(3, 15))


def hand_arm_cases():
    """(hav option, glove option, model) for every option, bent-arm ones also gloved."""
    cases = []
    for name in HAV_OPTIONS:
        cases.append((name, "none", hand_arm_model(name)))
        if name in BENT_ARM_OPTIONS:
            cases.append((name, GLOVE_OPTION, hand_arm_model(name, GLOVE_OPTION)))
    return cases


def _simulate_case(overrides: tuple[str, ...]) -> dict:
    try:
        result = simulate(list(overrides))
    except Exception as error:  # noqa: BLE001 - a failed case is a row, not a crash
        return {"error": f"{type(error).__name__}: {error}".splitlines()[0]}
    return dict(result.metrics, regime=result.regime, orbit=result.orbit,
                orbit_borderline=result.orbit_borderline,
                orbit_evidence=result.orbit_evidence, starts=result.starts)


def chapter4_spec() -> Chapter4Spec:
    """``studies/chapter4.yaml``: the Chapter-4 cases as configuration changes."""
    text = resources.files("hammerstudy.studies").joinpath("chapter4.yaml").read_text()
    return Chapter4Spec.from_mapping(yaml.safe_load(text), "studies/chapter4.yaml")


#: The overrides a Chapter-4 comparison accepts: how it is solved, and the seal leak.
CHAPTER4_EXTRAS = ("sim.", "solver", "tool.leak_area_m2=")


def chapter4_comparison(n_jobs: int = 2, extra: tuple[str, ...] = ()) -> list[dict]:
    """Simulate every Chapter-4 case once and compare it with the thesis (rows of dicts).

    ``extra`` overrides (solver and ``sim.*`` settings, e.g. ``solver=rk4``, and
    ``tool.leak_area_m2``, the one tool value the thesis does not set: ``=0`` is its
    leak-free chamber) apply to every case; other tool, hand and workpiece changes
    would contradict the cases and are refused."""
    for item in extra:
        if not item.lstrip("+~").startswith(CHAPTER4_EXTRAS):
            raise ValueError(f"study=chapter4 takes only solver, sim.* and tool.leak_area_m2 "
                             f"overrides, not {item!r}: the thesis's cases set the tool, hand "
                             "and workpiece")
    from joblib import Parallel, delayed

    spec = chapter4_spec()
    rows = thesis_rows(CHAPTER4_TABLES)
    nominal_configs = {"": compose([]), "glove": compose(["glove=dong_air_bladder"])}

    def nominal(key: str) -> float:
        cfg = nominal_configs["glove" if key.startswith("glove.") else ""]
        return float(OmegaConf.select(cfg, key))

    by_overrides: dict[tuple[str, ...], list[tuple[str, str]]] = {}
    for row in rows:
        overrides = case_overrides(row.table, row.case, nominal, spec)
        if overrides is not None:
            by_overrides.setdefault(tuple(overrides), []).append((row.table, row.case))
    unique = list(by_overrides)
    results = Parallel(n_jobs=n_jobs)(delayed(_simulate_case)((*o, *extra)) for o in unique)
    ours = {}
    for overrides, metrics in zip(unique, results, strict=True):
        for key in by_overrides[overrides]:
            ours[key] = metrics
    table = compare(rows, ours, spec)
    for record in table:
        metrics = ours[(record["table"], record["case"])]
        record["regime"] = metrics.get("regime", "failed")
        record["orbit"] = metrics.get("orbit", "")
        record["orbit_borderline"] = metrics.get("orbit_borderline", False)
        record["orbit_evidence"] = metrics.get("orbit_evidence", "")
        record["starts"] = metrics.get("starts", [])
        record["attractor_count"] = metrics.get("attractor_count", math.nan)
        record["overrides"] = " ".join(
            next(o for o in unique if (record["table"], record["case"]) in by_overrides[o])
        )
    return table


def _print_chapter4(table: list[dict]) -> None:
    print(
        f"{'table':6s}{'case':31s}{'quantity':22s}{'thesis':>11s}{'ours':>11s}{'error':>8s}"
        f"{'Δthesis':>9s}{'Δours':>8s}  direction"
    )
    for r in table:
        agrees = {True: "agrees", False: "differs", None: ""}[r["direction_agrees"]]
        flag = "  (known)" if r["known_disagreement"] else ""
        dt = "" if math.isnan(r["thesis_change_pct"]) else f"{r['thesis_change_pct']:+.1f}%"
        do = "" if math.isnan(r["our_change_pct"]) else f"{r['our_change_pct']:+.1f}%"
        print(
            f"{r['table']:6s}{r['case']:31s}{r['quantity']:22s}{r['thesis']:11.5g}"
            f"{r['ours']:11.5g}{r['error_pct']:+7.1f}%{dt:>9s}{do:>8s}  {agrees}{flag}"
        )


_SPEC = re.compile(r"^(?P<key>[A-Za-z_][\w.]*)=(?P<low>[^:]+):(?P<high>[^:]+):(?P<points>[^:]+)$")

#: The most points a continuation takes: each is two runs (up and down), about a
#: second each, so 1000 points are half an hour or more on two cores.
MAX_CONTINUATION_POINTS = 1000

PROG = "hammerstudy reports"


def parse_continuation(spec: str, case) -> tuple[str, list[float]]:
    """``KEY=LOW:HIGH:POINTS`` -> (key, the values); one-line ValueErrors naming the key
    or the spec."""
    match = _SPEC.match(spec)
    usage = "write KEY=LOW:HIGH:POINTS, e.g. tool.speed_bpm=1300:2600:40"
    if match is None:
        raise ValueError(f"continuation range {spec!r} is not KEY=LOW:HIGH:POINTS: {usage}")
    key = match["key"]
    case.numeric(key)  # unknown or not numeric: its own one-line message
    try:
        low, high = float(match["low"]), float(match["high"])
        points = int(match["points"])
    except ValueError:
        raise ValueError(f"continuation range {spec!r}: LOW and HIGH must be numbers and "
                         f"POINTS an integer; {usage}") from None
    if points < 2:
        raise ValueError(f"continuation range {spec!r}: {points} point(s); a continuation "
                         f"needs at least 2; {usage}")
    if points > MAX_CONTINUATION_POINTS:
        raise ValueError(f"continuation range {spec!r}: {points} points is too many: at most "
                         f"{MAX_CONTINUATION_POINTS} (each point is two runs, up and down)")
    if not low < high:
        raise ValueError(f"continuation range {spec!r}: LOW must be below HIGH")
    values = list(np.linspace(low, high, points))
    if case.field_type(key) is int:  # a value between integers would run rounded: refuse
        check_integer_values(key, values, f"continuation range {spec!r}")
        values = [int(round(v)) for v in values]
    for bound in (values[0], values[-1]):
        case.with_values({key: bound})  # outside the declared range: the key's message
    return key, values


def continuation_report(spec: str, overrides: list[str], out: Path | None,
                        metrics: list[str]) -> list[Path]:
    """Run ``python -m hammerstudy.app.reports continuation SPEC [overrides]``."""
    from ..report.continuation import write_continuation_report
    from ..sim.catalogue import known_metrics
    from ..sim.continuation import continue_steady_state
    from ..study.runner import Progress
    from .build import default_case

    check_overrides(overrides, "continuation")
    case = default_case(overrides)
    key, values = parse_continuation(spec, case)
    for item in overrides:
        if item.lstrip("+").partition("=")[0] == key:
            raise ValueError(f"{item}: the continuation sets {key} at every point (the range "
                             f"{spec}); drop this override")
    for metric in metrics:
        if metric not in known_metrics():
            raise ValueError(f"--metrics: unknown metric {metric!r}: available metrics are "
                             f"{', '.join(known_metrics())}")
    quantity = case.quantity(key)
    label = f"{quantity.description} [{quantity.unit}]" if quantity.unit else \
        quantity.description
    folder = out or Path("outputs") / "continuation" / (
        f"{key}-{values[0]:g}-{values[-1]:g}-{len(values)}")
    check_out(folder, given=out is not None)
    bar = Progress(2 * len(values), True, f"continuation of {key}")
    try:
        points = continue_steady_state(case, key, values, progress=lambda: bar.update(1))
    finally:
        bar.close()
    return write_continuation_report(points, key, folder, parameter_label=label,
                                     metrics=metrics,
                                     title=f"Continuation in {key} ({' '.join(overrides)})"
                                     if overrides else f"Continuation in {key}")


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (``hammerstudy reports: error: ...``, exit 2)."""

    def error(self, message: str):
        self.exit(2, f"{PROG}: error: {message} (see {self.prog} --help)\n")


def _jobs(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not allowed: must be a whole number "
                                         ">= 1 (parallel simulations)") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{value} is not allowed: must be a whole number "
                                         ">= 1 (parallel simulations)")
    return value


#: Override prefixes no report reads: a report is not a Hydra job nor a study.
_NOT_REPORT_KEYS = {"hydra": "a report is not a Hydra job: choose its directory with --out",
                    "study": "a report is not a study: it reads no study.* setting"}


def check_overrides(overrides: list[str], command: str) -> None:
    """Every override of a report, checked before any run the way the main app checks
    its command line (:func:`hammerstudy.app.precheck.precheck`: composed and converted
    into the model's dataclasses): one-line ValueErrors naming the key and what is
    allowed."""
    from .errors import one_line, split_sweeps
    from .precheck import precheck

    for item in overrides:
        key = item.lstrip("+~").partition("=")[0]
        root = re.split(r"[./]", key, maxsplit=1)[0]
        if root in _NOT_REPORT_KEYS:
            raise ValueError(f"{item}: {command} takes model and solver overrides, not "
                             f"{root} ones; {_NOT_REPORT_KEYS[root]}")
    try:
        _, sweeps = split_sweeps(overrides)
    except Exception:  # noqa: BLE001 - a malformed override: precheck names it below
        sweeps = []
    if sweeps:
        key, values = sweeps[0]
        raise ValueError(f"{key}: {command} takes one value per key, not a sweep "
                         f"({','.join(values)}); run the report once per value")
    try:
        precheck(overrides)
    except ValueError as error:
        raise ValueError(str(error).splitlines()[0]) from None
    except Exception as error:  # noqa: BLE001 - every bad input ends in one line
        raise ValueError(one_line(error)) from None


def check_chapter4_overrides(overrides: list[str]) -> None:
    """The overrides ``chapter4`` takes (:data:`CHAPTER4_EXTRAS`, as
    :func:`chapter4_comparison` refuses others), each checked before any run."""
    for item in overrides:
        if not item.lstrip("+~").startswith(CHAPTER4_EXTRAS):
            raise ValueError(f"chapter4 takes only solver, sim.* and tool.leak_area_m2 "
                             f"overrides, not {item!r}: the thesis's cases set the tool, hand "
                             "and workpiece")
    check_overrides(overrides, "chapter4")


def check_out(folder: Path, *, given: bool = True) -> None:
    """The output directory must be writable before any run: a one-line ValueError
    naming ``--out`` otherwise (an existing empty directory is all it leaves)."""
    from ..study.session import cannot_write

    reason = cannot_write(folder)
    if reason:
        where = f"--out {folder}" if given else \
            f"the output directory {folder} (under {Path.cwd()})"
        raise ValueError(f"{where}: cannot write there ({reason}); give a writable "
                         "directory with --out DIR")


def _parsers() -> dict[str, argparse.ArgumentParser]:
    prog = "python -m hammerstudy.app.reports"
    hand = _Parser(prog=f"{prog} hand-arm", description="the linear hand-arm analyses")
    hand.add_argument("--out", type=Path, default=None, metavar="DIR",
                      help="output directory (default: outputs/hand_arm_report)")
    thesis = _Parser(prog=f"{prog} chapter4", description="Tables 4.3-4.14 beside ours")
    thesis.add_argument("--out", type=Path, default=None, metavar="DIR",
                        help="output directory (default: outputs/thesis_comparison)")
    thesis.add_argument("--jobs", type=_jobs, default=2, metavar="N",
                        help="parallel simulations, >= 1 (default: 2)")
    thesis.add_argument("overrides", nargs="*", metavar="OVERRIDE",
                        help="solver, sim.* and tool.leak_area_m2 overrides (optional)")
    cont = _Parser(
        prog=f"{prog} continuation",
        usage="%(prog)s [-h] [--out DIR] [--metrics LIST] KEY=LOW:HIGH:POINTS [OVERRIDE ...]",
        description="a bifurcation diagram: the steady state followed through "
                    "KEY=LOW:HIGH:POINTS, up and down")
    cont.add_argument("spec", nargs="?", metavar="KEY=LOW:HIGH:POINTS",
                      help="the parameter and its range (required), e.g. "
                           f"tool.speed_bpm=1300:2600:40; at most {MAX_CONTINUATION_POINTS} "
                           "points")
    cont.add_argument("overrides", nargs="*", metavar="OVERRIDE",
                      help="further overrides for every point (optional)")
    cont.add_argument("--out", type=Path, default=None, metavar="DIR",
                      help="output directory (default: outputs/continuation/<range>)")
    cont.add_argument("--metrics", default=",".join(DEFAULT_CONTINUATION_METRICS),
                      metavar="LIST", help="comma-separated metrics to plot")
    return {"hand-arm": hand, "chapter4": thesis, "continuation": cont}


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parsers = _parsers()
    if not argv or argv[0] not in parsers:
        names = ", ".join(parsers)
        if argv and argv[0] in ("-h", "--help"):
            print(f"usage: python -m hammerstudy.app.reports {{{names}}} ...\n\n{__doc__}")
            return 0
        print(f"hammerstudy reports: error: name a report: one of {names}", file=sys.stderr)
        return 2
    command = argv[0]
    args = parsers[command].parse_intermixed_args(argv[1:])
    try:
        if command == "hand-arm":
            out = args.out or Path("outputs/hand_arm_report")
            check_out(out, given=args.out is not None)
            return write_report(hand_arm_cases(), out)
        if command == "continuation":
            if args.spec is None:
                parsers[command].error("no range given: name the parameter and its range "
                                       "first, KEY=LOW:HIGH:POINTS, e.g. "
                                       "tool.speed_bpm=1300:2600:40")
            metrics = [m for m in args.metrics.split(",") if m]
            written = continuation_report(args.spec, list(args.overrides), args.out, metrics)
            print("wrote " + ", ".join(str(p) for p in written))
            return 0
        return _chapter4_main(args)
    except ValueError as error:
        print(f"hammerstudy reports: error: {str(error).splitlines()[0]}", file=sys.stderr)
        return 2
    except SimulationError as error:  # a run that failed: the report cannot be drawn
        print(f"hammerstudy reports: a simulation failed: {str(error).splitlines()[0]}",
              file=sys.stderr)
        return 1
    except OSError as error:  # a write after the runs (disk full, a removed directory)
        where = f"{error.filename}: " if error.filename else ""
        print(f"hammerstudy reports: error: {where}{error.strerror or error}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"hammerstudy reports: interrupted ({command})", file=sys.stderr)
        return 130


def _chapter4_main(args) -> int:
    out = args.out or Path("outputs/thesis_comparison")
    check_chapter4_overrides(list(args.overrides))
    check_out(out, given=args.out is not None)
    table = chapter4_comparison(args.jobs, tuple(args.overrides))
    if not table:
        print("no Chapter-4 case ran", file=sys.stderr)
        return 1
    _print_chapter4(table)
    path = out / "chapter4.csv"
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(table[0]))
        writer.writeheader()
        writer.writerows(table)
    report = write_chapter4_report(table, out, chapter4_spec())
    print(f"\nwrote {path} and {report}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
