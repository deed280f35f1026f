"""Search studies: the Pareto front, constraints, ``study=optimize`` end to end with
resume, and ``study=calibrate`` recovering parameters it was not told.

The calibration check is an inverse problem with a known answer: targets simulated at
chosen parameter values, a fit started elsewhere, the chosen values recovered.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from hammerstudy.study.search import pareto_front
from hammerstudy.study.search_spec import parse_constraints, parse_objectives
from hammerstudy.study.study_file import StudyFile

WINDOW = ["sim.steady=window", "sim.duration_s=0.5", "sim.measure_s=0.2"]


def _study_file(objectives, constraints=()) -> StudyFile:
    return StudyFile("t", "t.yaml", "", "", (), (), {},
                     parse_objectives(objectives, "t", required=True),
                     parse_constraints(list(constraints), "t"))


def _dominated_by_brute_force(values: np.ndarray) -> np.ndarray:
    """Row i is dominated when some row is <= in every column and < in one (minimise)."""
    n = len(values)
    return np.array([any(all(values[j] <= values[i]) and any(values[j] < values[i])
                         for j in range(n) if j != i) for i in range(n)])


def test_pareto_front_is_the_non_dominated_feasible_set():
    # points on the quarter circle x^2 + y^2 = 1 are mutually non-dominated; points
    # inside it pushed outwards (x, y both larger) are dominated (minimising both)
    angles = np.linspace(0.05, 1.5, 12)
    front_x, front_y = np.cos(angles), np.sin(angles)
    inner = np.column_stack([front_x[::2] + 0.1, front_y[::2] + 0.05])
    x = np.concatenate([front_x, inner[:, 0]])
    y = np.concatenate([front_y, inner[:, 1]])
    frame = pd.DataFrame({"handle_acc_hw_rms_m_s2": x, "impact_power_w": -y,
                          "status": "ok", "regime": "working"})
    frame.loc[3, "regime"] = "sealed"  # infeasible: never on the front
    study = _study_file([{"metric": "handle_acc_hw_rms_m_s2", "direction": "minimize"},
                         {"metric": "impact_power_w", "direction": "maximize"}],
                        ["regime == working"])
    front = pareto_front(frame, study)
    expected = {round(v, 12) for i, v in enumerate(front_x) if i != 3}
    assert {round(v, 12) for v in front["handle_acc_hw_rms_m_s2"]} == expected
    feasible = frame[frame["regime"] == "working"]
    values = np.column_stack([feasible["handle_acc_hw_rms_m_s2"],
                              -feasible["impact_power_w"]])
    assert (~_dominated_by_brute_force(values)).sum() == len(front)


@pytest.mark.parametrize("text,row,holds", [
    ("cutting_force_peak_n >= 3500", {"cutting_force_peak_n": 3600.0}, True),
    ("cutting_force_peak_n >= 3500", {"cutting_force_peak_n": 3400.0}, False),
    ("cutting_force_peak_n < 3500", {"cutting_force_peak_n": 3500.0}, False),
    ("blow_energy_j <= 3", {"blow_energy_j": float("nan")}, False),
    ("regime == working", {"regime": "working"}, True),
    ("regime != working", {"regime": "working"}, False),
])
def test_constraint_violation_sign_matches_holds(text, row, holds):
    (constraint,) = parse_constraints([text], "t")
    assert constraint.holds(row) is holds
    assert (constraint.violation(row) <= 0) is holds


def _hammerstudy(args, cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONHASHSEED": "0"}
    return subprocess.run([sys.executable, "-m", "hammerstudy", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=600)


SEARCH_FILE = (
    "description: a small search\n"
    "objectives:\n"
    "  - {metric: handle_acc_hw_rms_m_s2, direction: minimize}\n"
    "  - {metric: blow_energy_j, direction: maximize}\n"
    "constraints: [regime == working]\n"
    "search: {sampler: nsga2, trials: 8, seed: 3, batch: 4, population: 4}\n"
    f"overrides: [{', '.join(WINDOW)}]\n"
    "factors:\n"
    "  tool.orifice_diameter_m: {relative: [0.8, 1.2]}\n"
    "  tool.mass_striker_kg: {relative: [0.9, 1.1]}\n"
)


@pytest.mark.slow
def test_optimize_writes_a_checked_front_and_resumes(tmp_path):
    import hammerstudy as hs

    design = tmp_path / "small_search.yaml"
    design.write_text(SEARCH_FILE)
    args = ["study=optimize", f"study.design={design}", f"study.store_dir={tmp_path}/s",
            "study.progress=false", f"hydra.run.dir={tmp_path}/run"]
    done = _hammerstudy(args, tmp_path)
    assert done.returncode == 0, done.stderr
    (root,) = (tmp_path / "s").iterdir()
    frame = pd.read_parquet(root / "results.parquet")
    assert sorted(frame["sample_index"]) == list(range(8))
    # trial 0 is the nominal design
    nominal = frame[frame["sample_index"] == 0].iloc[0]
    default = hs.default_case()
    for key in ("tool.orifice_diameter_m", "tool.mass_striker_kg"):
        assert nominal[f"cfg.{key}"] == default.numeric(key)
    assert all(item.startswith("sim.") for item in json.loads(nominal["overrides"])[:3])
    front = pd.read_csv(root / "pareto.csv")
    feasible = frame[(frame["status"] != "failed") & (frame["regime"] == "working")]
    feasible = feasible.sort_values("sample_index").drop_duplicates("run_id")
    assert front["run_id"].is_unique
    values = np.column_stack([feasible["handle_acc_hw_rms_m_s2"],
                              -feasible["blow_energy_j"]])
    assert len(front) == int((~_dominated_by_brute_force(values)).sum()) >= 1
    report = (root / "report.md").read_text()
    assert f"{len(front)} of {len(front)} reproduce their objectives within 0.5 %" in report
    assert (root / "pareto.png").stat().st_size > 10_000
    import optuna

    study = optuna.load_study(study_name=root.name, storage=f"sqlite:///{root}/optuna.db")
    assert sum(t.state == optuna.trial.TrialState.COMPLETE for t in study.trials) == 8
    # rerun: nothing new; a larger budget adds only the missing trials
    again = _hammerstudy(args, tmp_path)
    assert again.returncode == 0
    assert "resuming, 8 of 8 trials done" in again.stdout + again.stderr
    more = _hammerstudy([*args, "study.trials=12"], tmp_path)
    assert more.returncode == 0, more.stderr
    frame12 = pd.read_parquet(root / "results.parquet")
    assert sorted(frame12["sample_index"]) == list(range(12))
    first8 = frame12[frame12["sample_index"] < 8].sort_values("sample_index")
    assert np.array_equal(first8["handle_acc_hw_rms_m_s2"].to_numpy(),
                          frame.sort_values("sample_index")["handle_acc_hw_rms_m_s2"]
                          .to_numpy())


@pytest.mark.slow
def test_optimize_trials_do_not_depend_on_the_worker_count(tmp_path):
    design = tmp_path / "small_search.yaml"
    design.write_text(SEARCH_FILE)
    frames = []
    for jobs in (1, 2):
        store = tmp_path / f"s{jobs}"
        done = _hammerstudy(["study=optimize", f"study.design={design}",
                             f"study.store_dir={store}", f"study.n_jobs={jobs}",
                             "study.progress=false", f"hydra.run.dir={tmp_path}/r{jobs}"],
                            tmp_path)
        assert done.returncode == 0, done.stderr
        (root,) = store.iterdir()
        frames.append(pd.read_parquet(root / "results.parquet").sort_values("sample_index"))
    for column in ("cfg.tool.orifice_diameter_m", "cfg.tool.mass_striker_kg",
                   "handle_acc_hw_rms_m_s2", "blow_energy_j"):
        assert np.array_equal(frames[0][column].to_numpy(), frames[1][column].to_numpy())


@pytest.mark.slow
def test_calibrate_recovers_the_parameters_the_targets_were_made_with(tmp_path):
    """Targets simulated at an orifice diameter of 1.08 x nominal and a spring rate of
    4000 N/m at 1830 and 1600 bpm; the fit starts at the defaults (1.0 x, 3000 N/m) and
    must find both, and then match a speed it was not fitted on (2000 bpm)."""
    import hammerstudy as hs

    truth = {"tool.orifice_diameter_m": 1.08 * 0.00396, "tool.spring_rate_n_per_m": 4000.0}
    cases = {"nominal": ("fit", []), "slow": ("fit", ["tool.speed_bpm=1600"]),
             "fast": ("check", ["tool.speed_bpm=2000"])}
    rows = ["group,case,overrides,metric,value,weight,reference"]
    for name, (group, overrides) in cases.items():
        result = hs.simulate([*overrides, *(f"{k}={v}" for k, v in truth.items())])
        for metric in ("p_uc_max_pa", "p_uc_min_pa", "handle_acc_hw_rms_m_s2",
                       "bit_acc_rms_m_s2"):
            rows.append(f"{group},{name},{' '.join(overrides)},{metric},"
                        f"{result.metrics[metric]!r},1,")
    (tmp_path / "targets.csv").write_text("\n".join(rows) + "\n")
    (tmp_path / "fit.yaml").write_text(
        "targets: targets.csv\nfit_groups: [fit]\n"
        "search: {sampler: tpe, trials: 12, batch: 4, polish: 10, seed: 0}\n"
        "factors:\n  tool.orifice_diameter_m: {relative: [0.9, 1.2]}\n"
        "  tool.spring_rate_n_per_m: [2000.0, 6000.0]\n")
    done = _hammerstudy(["study=calibrate", f"study.design={tmp_path}/fit.yaml",
                         f"study.store_dir={tmp_path}/s", f"hydra.run.dir={tmp_path}/r"],
                        tmp_path)
    assert done.returncode == 0, done.stderr
    (root,) = (tmp_path / "s").iterdir()
    table = pd.read_csv(root / "calibration.csv")
    held = table[~table["fitted"]]
    assert np.abs(held["error_before_pct"]).max() > 0.8
    assert np.abs(held["error_after_pct"]).max() < 0.2
    fitted = pd.read_csv(root / "parameters.csv").set_index("key")["fitted"]
    for key, value in truth.items():
        assert fitted[key] == pytest.approx(value, rel=0.01), key


@pytest.mark.slow
def test_a_search_killed_mid_batch_resumes_to_its_full_budget(tmp_path):
    """SIGKILL to the whole process group after the first trials are stored: the rerun
    counts only finished trials, replaces the lost ones, ends with the whole budget of
    completed trials and does not propose the first trials' designs again."""
    import os
    import signal
    import time

    import optuna

    design = tmp_path / "small_search.yaml"
    design.write_text(SEARCH_FILE.replace("trials: 8,", "trials: 16,"))
    args = ["study=optimize", f"study.design={design}", f"study.store_dir={tmp_path}/s",
            "study.progress=false", f"hydra.run.dir={tmp_path}/run"]
    slow = {**os.environ, "HAMMERSTUDY_FAULTS": "slow@*"}  # every row 0.1 s longer
    proc = subprocess.Popen([sys.executable, "-m", "hammerstudy", *args], cwd=tmp_path,
                            env=slow, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not list(tmp_path.glob("s/*/parts/part-*.parquet")):
        assert proc.poll() is None, "the search ended before it could be killed"
        time.sleep(0.05)
    time.sleep(0.3)  # into the next batch
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(timeout=60)
    (root,) = (tmp_path / "s").iterdir()
    storage = f"sqlite:///{root}/optuna.db"
    before = len(optuna.load_study(study_name=root.name, storage=storage).trials)
    done = _hammerstudy(args, tmp_path)
    assert done.returncode == 0, done.stderr
    study = optuna.load_study(study_name=root.name, storage=storage)
    complete = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    lost = [t for t in study.trials if t.user_attrs.get("hammerstudy.lost")]
    assert len(complete) == 16 - sum(t.state == optuna.trial.TrialState.FAIL
                                     and not t.user_attrs.get("hammerstudy.lost")
                                     for t in study.trials)
    assert all(t.state == optuna.trial.TrialState.FAIL for t in lost)
    frame = pd.read_parquet(root / "results.parquet")
    assert frame["sample_index"].is_unique
    # the resumed sampler moved on: its first trial is not the first sampled trial again
    assert study.trials[before].params != study.trials[1].params
