"""Report commands: ``python -m hammerstudy.app.reports {hand-arm,chapter4} [--out DIR]``.

``hand-arm``: the linear hand-arm analyses (Tables 2.3, 2.6; DPMI and transmissibility
tables and plots like the thesis's Figures 2.7-2.14).
``chapter4``: every case of the thesis's Tables 4.3-4.14 simulated, each thesis value
beside ours with the error and whether the change from the table's nominal case agrees
in direction; rows where no reading of the equations reproduces the thesis
(``docs/model.md#where-the-model-and-the-thesis-disagree``) are flagged, not hidden.
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
from importlib import resources
from pathlib import Path

import yaml
from omegaconf import OmegaConf

from ..report.chapter4 import (
    Chapter4Spec,
    case_overrides,
    compare,
    thesis_rows,
    write_chapter4_report,
)
from ..report.hand_arm import BENT_ARM_OPTIONS, GLOVE_OPTION, HAV_OPTIONS, write_report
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
    return dict(result.metrics, regime=result.regime)


def chapter4_spec() -> Chapter4Spec:
    """``studies/chapter4.yaml``: the Chapter-4 cases as configuration changes."""
    text = resources.files("hammerstudy.studies").joinpath("chapter4.yaml").read_text()
    return Chapter4Spec.from_mapping(yaml.safe_load(text), "hammerstudy/studies/chapter4.yaml")


def chapter4_comparison(n_jobs: int = 2, extra: tuple[str, ...] = ()) -> list[dict]:
    """Simulate every Chapter-4 case once and compare it with the thesis (rows of dicts).

    ``extra`` overrides (solver and ``sim.*`` settings, e.g. ``solver=rk4``) apply to
    every case; tool, hand and workpiece changes would contradict the cases and are
    refused."""
    for item in extra:
        if not item.lstrip("+~").startswith(("sim.", "solver")):
            raise ValueError(f"study=chapter4 takes only solver and sim.* overrides, not {item!r}: "
                             "the thesis's cases set the tool, hand and workpiece")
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


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("report", choices=("hand-arm", "chapter4"))
    parser.add_argument("--out", type=Path, default=None, help="output directory")
    parser.add_argument("--jobs", type=int, default=2, help="parallel simulations (chapter4)")
    parser.add_argument("overrides", nargs="*", help="solver and sim.* overrides (chapter4)")
    args = parser.parse_args(argv)
    if args.report == "hand-arm":
        return write_report(hand_arm_cases(), args.out or Path("outputs/hand_arm_report"))
    out = args.out or Path("outputs/thesis_comparison")
    out.mkdir(parents=True, exist_ok=True)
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
