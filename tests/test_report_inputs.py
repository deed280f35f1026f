"""Inputs of the report commands and the defects a new user found (Hardening 4 and 6).

* ``python -m hammerstudy.app.reports``: every override, ``--out``, ``--jobs`` and the
  continuation range checked before any run, with one line and exit code 2;
* the calibration report says when SciPy stopped at its evaluation limit and flags a
  parameter near a bound;
* ``runs show`` / ``runs diff`` say which of several stores a run id was taken from,
  and ``--store`` chooses;
* a search's ``pareto.parquet`` sits in ``reports/``, outside the store's row files;
* ``runs list`` does not follow symbolic links out of the tree it lists.

Every command here is refused before a simulation starts (or runs none), so the
subprocesses cost their imports only.
"""

from __future__ import annotations

import contextlib
import io
import os
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest
from conftest import run_main

from hammerstudy import results
from hammerstudy.study.store import RunStore, record_from_result

REPORTS = "hammerstudy.app.reports"
PREFIX = "hammerstudy reports: error: "


def reports(cwd: Path, *args: str, timeout: float = 90) -> subprocess.CompletedProcess:
    """``python -m hammerstudy.app.reports ARGS`` as a user runs it; a command that is
    not refused at once runs into ``timeout`` (the test then fails)."""
    return subprocess.run([sys.executable, "-m", REPORTS, *args], cwd=cwd,
                          capture_output=True, text=True, encoding="utf-8", timeout=timeout)


def reports_here(cwd: Path, *args: str) -> subprocess.CompletedProcess:
    """The same command through ``main(argv)`` in this process (a child costs seconds of
    imports); for the commands that a check refuses, or that run nothing."""
    return run_main(REPORTS, args, cwd=cwd)


def one_line(done: subprocess.CompletedProcess, *needles: str, prefix: str = PREFIX) -> str:
    assert done.returncode == 2, done.stdout + done.stderr
    assert "Traceback" not in done.stderr, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, done.stderr
    assert lines[0].startswith(prefix), lines[0]
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]


def nothing_ran(cwd: Path, done: subprocess.CompletedProcess) -> None:
    """No simulation started: no progress bar, no table, no report written."""
    assert "continuation of" not in done.stderr
    assert done.stdout == ""
    written = [p for p in cwd.rglob("*") if p.is_file()]
    assert written == [p for p in written if p.name == "file.txt"], written


# ------------------------------------------------------------- 4. the reports' inputs


OVERRIDE_CASES = [
    (["chapter4", "solver=euler"], ["solver", "'euler'", "dopri5, rk4"]),
    (["chapter4", "sim.rtol=-1"], ["sim.rtol", "-1", ">= 1e-13"]),
    (["chapter4", "sim.rtol=abc"], ["sim.rtol", "must be a number"]),
    (["chapter4", "sim.nosuch=1"], ["sim.nosuch"]),
    (["chapter4", "solver=rk4,dopri5"], ["solver", "not a sweep"]),
    (["chapter4", "sim.rtol"], ["sim.rtol", "no value"]),
    (["chapter4", "tool.speed_bpm=2000"], ["tool.speed_bpm", "solver, sim.*"]),
    (["continuation", "tool.speed_bpm=1300:1400:2", "solver=euler"], ["solver", "rk4"]),
    (["continuation", "tool.speed_bpm=1300:1400:2", "study.n=3"], ["study.n=3", "not a study"]),
    (["continuation", "tool.speed_bpm=1300:1400:2", "hydra.run.dir=x"], ["hydra", "--out"]),
    (["continuation", "tool.speed_bpm=1300:1400:2", "tool.speed_bpm=1500"],
     ["tool.speed_bpm=1500", "drop"]),
]


@pytest.mark.parametrize(("args", "needles"), OVERRIDE_CASES,
                         ids=[" ".join(args) for args, _ in OVERRIDE_CASES])
def test_every_override_is_checked_before_any_run(tmp_path, args, needles):
    done = reports_here(tmp_path, *args, "--out", str(tmp_path / "out"))
    one_line(done, *needles)
    nothing_ran(tmp_path, done)


@pytest.mark.slow
@pytest.mark.parametrize("override", ["solver=euler", "sim.rtol=-1"])
def test_the_issues_overrides_as_a_user_runs_them(tmp_path, override):
    """The two command lines of the issue, which printed a table of nan and exited 0."""
    done = reports(tmp_path, "chapter4", override, "--out", str(tmp_path / "out"))
    one_line(done, override.partition("=")[0])
    nothing_ran(tmp_path, done)


@pytest.mark.parametrize("command", [
    ["hand-arm"], ["chapter4"], ["continuation", "tool.speed_bpm=1300:1400:2"]])
def test_an_unwritable_out_is_one_line_before_the_points(tmp_path, command):
    # root writes through chmod: a path under a regular file cannot be a directory
    (tmp_path / "file.txt").write_text("not a directory")
    out = tmp_path / "file.txt" / "sub"
    run = reports if command[0] == "continuation" else reports_here  # its bar: a child
    done = run(tmp_path, *command, "--out", str(out))
    one_line(done, "--out", str(out), "cannot write there")
    nothing_ran(tmp_path, done)


def test_the_number_of_continuation_points_has_a_limit(tmp_path):
    from hammerstudy.app.build import default_case
    from hammerstudy.app.reports import MAX_CONTINUATION_POINTS, parse_continuation

    done = reports(tmp_path, "continuation",
                   f"tool.speed_bpm=1300:2600:{MAX_CONTINUATION_POINTS + 1}",
                   "--out", str(tmp_path / "out"), timeout=60)
    one_line(done, "tool.speed_bpm", f"at most {MAX_CONTINUATION_POINTS}")
    assert "continuation of" not in done.stderr
    one_line(reports_here(tmp_path, "continuation", "tool.speed_bpm=1300:2600:100000000000"),
             "too many")
    key, values = parse_continuation(f"tool.speed_bpm=1300:2600:{MAX_CONTINUATION_POINTS}",
                                     default_case())
    assert key == "tool.speed_bpm" and len(values) == MAX_CONTINUATION_POINTS


@pytest.mark.parametrize("jobs", ["0", "-3", "two"])
def test_jobs_below_one_names_jobs(tmp_path, jobs):
    done = reports_here(tmp_path, "chapter4", "--jobs", jobs, "--out", str(tmp_path / "out"))
    one_line(done, "--jobs", ">= 1")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("args", [[], ["--out", "elsewhere"], ["--metrics", "p_uc_max_pa"]])
def test_a_missing_continuation_range_is_refused(tmp_path, args):
    line = one_line(reports_here(tmp_path, "continuation", *args), "KEY=LOW:HIGH:POINTS",
                    "no range given")
    assert "overrides" not in line and "required: spec" not in line


def test_the_continuation_usage_says_overrides_are_optional(tmp_path):
    usage = reports_here(tmp_path, "continuation", "--help")
    assert usage.returncode == 0
    first = usage.stdout.split("\n\n")[0]
    assert "KEY=LOW:HIGH:POINTS [OVERRIDE ...]" in first, first
    assert "[KEY=LOW:HIGH:POINTS]" not in first  # the range is not optional
    assert "(optional)" in usage.stdout and "(required)" in usage.stdout


def test_the_checks_pass_good_input_through_to_the_comparison(tmp_path, monkeypatch):
    """A good command line reaches the comparison with its overrides and jobs (the
    comparison itself stubbed: it is the slow part)."""
    from hammerstudy.app import reports as module

    seen = {}

    def fake(n_jobs, extra):
        seen.update(n_jobs=n_jobs, extra=extra)
        return []

    monkeypatch.setattr(module, "chapter4_comparison", fake)
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        code = module.main(["chapter4", "--jobs", "1", "solver=rk4", "sim.rtol=1e-7",
                            "tool.leak_area_m2=0", "--out", str(tmp_path / "c4")])
    assert code == 1 and "no Chapter-4 case ran" in err.getvalue()
    assert seen == {"n_jobs": 1, "extra": ("solver=rk4", "sim.rtol=1e-7", "tool.leak_area_m2=0")}


# ------------------------------------------------------------- 6. calibration report


def _calibration(root: Path, message: str):
    from hammerstudy.study.calibrate import Calibration, Target
    from hammerstudy.study.design import Factor
    from hammerstudy.study.search_spec import SearchSpec

    factors = [Factor("tool.handle_mass_kg", 0.05, 1.0),
               Factor("tool.handle_stiffness_n_per_m", 1e4, 1e7, "log"),
               Factor("tool.handle_damping_ns_per_m", 1.0, 3000.0, "log")]
    targets = [Target("lab", "nominal", (), "handle_acc_hw_rms_m_s2", 5.51, 1.0, ""),
               Target("tool", "nominal", (), "p_uc_max_pa", 5e5, 1.0, "")]
    names = [f.name for f in factors]
    return Calibration(
        "cal-synthetic", root, factors,
        start=dict(zip(names, (0.3, 1e5, 100.0), strict=True)),
        # the lab-handle fit of docs/studies.md: 0.053 kg against a 0.05 kg bound
        fitted=dict(zip(names, (0.053, 1.03e4, 1528.0), strict=True)),
        std=dict(zip(names, (0.4, 5e5, 9e3), strict=True)),
        correlation=np.eye(3), targets=targets, fit_groups=("lab", "tool"),
        before={"nominal": {"handle_acc_hw_rms_m_s2": 7.51, "p_uc_max_pa": 5.1e5}},
        after={"nominal": {"handle_acc_hw_rms_m_s2": 6.60, "p_uc_max_pa": 5.05e5}},
        regimes_before={"nominal": "working"}, regimes_after={"nominal": "working"},
        evaluations=122, cost=0.0123, message=message,
        search=SearchSpec(sampler="tpe", trials=96, polish=10))


def test_calibration_report_says_not_converged_and_flags_near_bounds(tmp_path):
    from hammerstudy.report.calibrate import write_calibration_report

    text = write_calibration_report(_calibration(
        tmp_path, "The maximum number of function evaluations is exceeded.")).read_text()
    assert "stopped early: not converged" in text
    assert "limit of 10 evaluations" in text
    rows = {line.split("|")[2].strip(" `"): line for line in text.splitlines()
            if line.startswith("| ") and "`tool." in line}
    assert "(not converged)" in rows["tool.handle_mass_kg"]
    assert "within 1 % of the low bound (0.05)" in rows["tool.handle_mass_kg"]
    assert "within 1 % of the low bound (1e+04)" in rows["tool.handle_stiffness_n_per_m"]
    assert "bound" not in rows["tool.handle_damping_ns_per_m"].split("|")[-2]
    params = pd.read_csv(tmp_path / "parameters.csv").set_index("key")
    assert params["near_bound"].tolist() == [True, True, False]
    assert not params["converged"].any()


def test_calibration_report_gives_a_long_run_means_interval(tmp_path):
    """A target whose model value is a long-run mean (a chaotic case) is shown with its
    95 % half-width, and the report says how many such values there are; a periodic
    one (half-width 0) is shown bare."""
    from hammerstudy.report.calibrate import write_calibration_report

    cal = _calibration(tmp_path, "`ftol` termination condition is satisfied.")
    cal.after["nominal"]["handle_acc_hw_rms_m_s2_ci95"] = 0.33
    cal.after["nominal"]["p_uc_max_pa_ci95"] = 0.0
    text = write_calibration_report(cal).read_text()
    assert "| 6.60 ± 0.33 |" in text  # rounded to its uncertainty
    assert "1 of 2 model values after the fit come from motions without a stable period" \
        in text and "median ±5.0 %" in text
    table = pd.read_csv(tmp_path / "calibration.csv")
    assert table["model_after_ci95"].tolist() == [0.33, 0.0]


def test_calibration_report_of_a_converged_fit_says_so(tmp_path):
    from hammerstudy.report.calibrate import write_calibration_report

    text = write_calibration_report(_calibration(
        tmp_path, "`ftol` termination condition is satisfied.")).read_text()
    assert "not converged" not in text
    assert "converged (`ftol` termination condition is satisfied.)" in text


# ------------------------------------------------------------- 6. runs show / diff


def _fake_result(value: float, run_id: str):
    config = {"tool": {"speed_bpm": 1830.0}, "hav": {"kind": "serial_chain", "push_n": 75.0},
              "glove": {"kind": "none"}, "sim": {"method": "dopri5"}}
    return SimpleNamespace(metrics={"handle_acc_hw_rms_m_s2": value}, regime="working",
                           orbit="periodic", wall_time_s=0.25, stats={},
                           info={"config": config, "config_hash": run_id})


def runs(cwd: Path, *args: str) -> subprocess.CompletedProcess:
    """``python -m hammerstudy.app.runs ARGS`` through ``main(argv)`` in this process."""
    from hammerstudy.app.runs import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.chdir(cwd), contextlib.redirect_stdout(out), \
            contextlib.redirect_stderr(err):
        try:
            code = main(list(args))
        except SystemExit as stop:
            code = stop.code if isinstance(stop.code, int) else int(stop.code is not None)
    return subprocess.CompletedProcess(list(args), code, out.getvalue(), err.getvalue())


@pytest.fixture
def twice(tmp_path):
    """One run id in two single-run stores: 7.0 in the older, 8.0 in the newer."""
    run_id = "0123456789abcdef"
    paths = []
    for day, value in (("2026-12-15", 7.0), ("2026-12-16", 8.0)):
        store = RunStore(tmp_path / "outputs" / "runs" / day / "10-00-00")
        store.write_part([record_from_result(_fake_result(value, run_id), study_id="single",
                                             sample_index=0)])
        store.collect()
        paths.append(store.root.relative_to(tmp_path))
        time.sleep(0.01)
    return SimpleNamespace(cwd=tmp_path, run_id=run_id, old=str(paths[0]), new=str(paths[1]))


def _metric(text: str) -> list[str]:
    return next(line for line in text.splitlines() if "handle_acc_hw_rms_m_s2" in line).split()


def test_show_says_which_store_and_store_chooses(twice):
    done = runs(twice.cwd, "show", twice.run_id[:8])
    assert done.returncode == 0, done.stderr
    note = done.stderr.strip()
    assert note.startswith("hammerstudy runs: note: ") and len(note.splitlines()) == 1
    assert f"showing {twice.new}" in note and f"not {twice.old}" in note
    assert "--store" in note
    assert f"store      {twice.new}" in done.stdout and _metric(done.stdout)[2] == "8"

    chosen = runs(twice.cwd, "show", twice.run_id, "--store", twice.old)
    assert chosen.returncode == 0, chosen.stderr
    assert chosen.stderr == ""
    assert f"store      {twice.old}" in chosen.stdout and _metric(chosen.stdout)[2] == "7"


def test_diff_says_which_store_and_store_chooses_each_side(twice):
    done = runs(twice.cwd, "diff", twice.run_id, twice.run_id)
    assert done.returncode == 0, done.stderr
    assert len(done.stderr.strip().splitlines()) == 1 and f"showing {twice.new}" in done.stderr

    both = runs(twice.cwd, "diff", twice.run_id, twice.run_id,
                "--store", twice.old, "--store", twice.new)
    assert both.returncode == 0, both.stderr
    assert both.stderr == ""
    store_line = next(line for line in both.stdout.splitlines() if line.startswith("store"))
    assert store_line.split()[1:] == [twice.old, twice.new]
    assert _metric(both.stdout)[2:5] == ["7", "8", "+14.3"]


@pytest.mark.parametrize(("args", "needles"), [
    (["show", "0123456789", "--store", "nowhere"], ["--store nowhere", "no such directory"]),
    (["show", "0123456789", "--store", "outputs/runs"], ["--store outputs/runs",
                                                        "no run store here"]),
    (["show", "fedcba9876", "--store", "outputs/runs/2026-12-15/10-00-00"],
     ["no run with id 'fedcba9876'"]),
    (["diff", "0123456789", "0123456789", "--store", "a", "--store", "b", "--store", "c"],
     ["--store given 3 times"]),
])
def test_store_mistakes_are_one_line(twice, args, needles):
    done = runs(twice.cwd, *args)
    one_line(done, *needles, prefix="hammerstudy runs: error: ")


# ------------------------------------------------------------- 6. secondary tables


SEARCH_FILE = (
    "description: a search for the test\n"
    "objectives:\n"
    "  - {metric: handle_acc_hw_rms_m_s2, direction: minimize}\n"
    "  - {metric: blow_energy_j, direction: maximize}\n"
    "constraints: [regime == working]\n"
    "search: {sampler: nsga2, trials: 4, seed: 3, batch: 4, population: 4}\n"
    "overrides: []\n"
    "factors:\n"
    "  tool.orifice_diameter_m: [0.003, 0.005]\n"
)


def test_secondary_tables_are_out_of_the_row_files(tmp_path):
    from hammerstudy.report.runs import find_store_dirs
    from hammerstudy.report.search import write_search_report
    from hammerstudy.study.design import Factor
    from hammerstudy.study.search import SearchRun
    from hammerstudy.study.study_file import load_study_file

    design = tmp_path / "search.yaml"
    design.write_text(SEARCH_FILE)
    root = tmp_path / "outputs" / "studies" / "opt-test"
    store = RunStore(root)
    records = []
    for i, (hw, energy) in enumerate(((5.0, 10.0), (6.0, 12.0), (7.0, 11.0))):
        result = _fake_result(hw, f"{i:016x}")
        result.metrics = {"handle_acc_hw_rms_m_s2": hw, "blow_energy_j": energy,
                          "a8_m_s2": hw / 2, "time_to_action_value_h": 8.0,
                          "time_to_limit_value_h": 16.0}
        result.info["config"]["tool"]["orifice_diameter_m"] = 0.003 + 0.001 * i
        result.info["config"]["exposure"] = {"daily_hours": 4.0}
        override = f"tool.orifice_diameter_m={0.003 + 0.001 * i}"
        records.append(record_from_result(result, study_id="opt-test", sample_index=i,
                                          overrides=[override]))
    store.write_part(records)
    store.collect()
    (root / "pareto.parquet").write_bytes(b"left by an older version")
    run = SearchRun("opt-test", root, load_study_file(str(design)),
                    [Factor("tool.orifice_diameter_m", 0.003, 0.005)],
                    f"sqlite:///{root}/optuna.db", results.load(root), nominal_index=0)
    report = write_search_report(run).read_text()

    assert "`reports/pareto.parquet`" in report
    front = pd.read_parquet(root / "reports" / "pareto.parquet")
    assert sorted(front["sample_index"]) == [0, 1]  # trial 2 is dominated by trial 1
    # the store's directory holds one row file, and the rows are the three runs
    assert sorted(p.name for p in root.glob("*.parquet")) == ["results.parquet"]
    assert len(results.load(root)) == 3
    assert results.report_tables(root) == {"pareto": root / "reports" / "pareto.parquet"}
    with pytest.raises(results.StoreError, match="not its run rows"):
        results.load(root / "reports" / "pareto.parquet")
    # the run browser finds the store (not reports/) and names its tables
    assert find_store_dirs(tmp_path / "outputs") == [root]
    shown = runs(tmp_path, "show", "outputs/studies/opt-test")
    assert shown.returncode == 0, shown.stderr
    assert "reports/pareto.parquet (a report's, not rows)" in shown.stdout
    # the duckdb query the documentation gives counts every run once
    duckdb = pytest.importorskip("duckdb")
    count = duckdb.sql(f"SELECT count(*) FROM read_parquet('{tmp_path}/outputs/**/"
                       "results.parquet', union_by_name = true)").fetchall()[0][0]
    assert count == 3


# ------------------------------------------------------------- 6. runs list and links


def test_list_does_not_follow_links_out_of_the_tree(tmp_path):
    outside = tmp_path / "elsewhere" / "runs" / "x"
    store = RunStore(outside)
    store.write_part([record_from_result(_fake_result(7.0, "00000000000000aa"),
                                         study_id="single", sample_index=0)])
    store.collect()
    tree = tmp_path / "tree"
    inside = RunStore(tree / "runs" / "y")
    inside.write_part([record_from_result(_fake_result(8.0, "00000000000000bb"),
                                          study_id="single", sample_index=0)])
    inside.collect()
    (tree / "out").symlink_to(tmp_path / "elsewhere", target_is_directory=True)
    (tree / "a_store").symlink_to(tmp_path / "elsewhere" / "runs" / "x",
                                  target_is_directory=True)  # a store itself: listed
    (tree / "b_root").symlink_to("/", target_is_directory=True)  # never walked
    (tree / "again").symlink_to(tree / "runs", target_is_directory=True)  # inside: followed
    (tmp_path / "link").symlink_to(tree, target_is_directory=True)  # the root itself a link

    from hammerstudy.report.runs import find_store_dirs

    # the store inside once (through the first of its two ways), the linked store, and
    # nothing through "out" or "/"
    assert find_store_dirs(tmp_path / "link") == [tmp_path / "link" / "a_store",
                                                  tmp_path / "link" / "again" / "y"]
    assert find_store_dirs(tmp_path / "elsewhere") == [outside]


def test_list_of_proc_self_ends_at_once(tmp_path):
    if not os.path.isdir("/proc/self"):
        pytest.skip("no /proc")
    start = time.monotonic()
    done = subprocess.run([sys.executable, "-m", "hammerstudy.app.runs", "list", "/proc/self"],
                          cwd=tmp_path, capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert "no run stores under /proc/self" in done.stdout
    assert time.monotonic() - start < 30
    assert done.stderr == ""
