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


@pytest.fixture(scope="module")
def small_search(tmp_path_factory):
    """The small search run once with the default 2 workers: ``(working directory, its
    command-line arguments, its store root, the rows it stored)``. The rows are read
    here, before a test resumes the store with a larger budget."""
    tmp_path = tmp_path_factory.mktemp("small_search")
    design = tmp_path / "small_search.yaml"
    design.write_text(SEARCH_FILE)
    args = ["study=optimize", f"study.design={design}", f"study.store_dir={tmp_path}/s",
            "study.progress=false", f"hydra.run.dir={tmp_path}/run"]
    done = _hammerstudy(args, tmp_path)
    assert done.returncode == 0, done.stderr
    (root,) = (tmp_path / "s").iterdir()
    return tmp_path, args, root, pd.read_parquet(root / "results.parquet")


@pytest.mark.slow
def test_optimize_writes_a_checked_front_and_resumes(small_search):
    import hammerstudy as hs

    tmp_path, args, root, frame = small_search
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
def test_optimize_trials_do_not_depend_on_the_worker_count(small_search, tmp_path):
    """The same search on 1 worker proposes and stores what it does on 2 (the default,
    :func:`small_search`)."""
    design = tmp_path / "small_search.yaml"
    design.write_text(SEARCH_FILE)
    store = tmp_path / "s1"
    done = _hammerstudy(["study=optimize", f"study.design={design}",
                         f"study.store_dir={store}", "study.n_jobs=1",
                         "study.progress=false", f"hydra.run.dir={tmp_path}/r1"], tmp_path)
    assert done.returncode == 0, done.stderr
    (root,) = store.iterdir()
    two_workers = small_search[3]
    assert len(two_workers) == 8 and two_workers["sample_index"].is_unique
    frames = [pd.read_parquet(root / "results.parquet").sort_values("sample_index"),
              two_workers.sort_values("sample_index")]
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
    def running_after_a_stored_row() -> bool:
        """Some rows stored, and trials running now (the kill must leave some)."""
        dbs = list(tmp_path.glob("s/*/optuna.db"))
        if not dbs or not list(tmp_path.glob("s/*/parts/part-*.parquet")):
            return False
        try:
            trials = optuna.load_study(study_name=dbs[0].parent.name,
                                       storage=f"sqlite:///{dbs[0]}").trials
        except Exception:  # noqa: BLE001 - the database is still being created
            return False
        return any(t.state == optuna.trial.TrialState.RUNNING for t in trials)

    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not running_after_a_stored_row():
        assert proc.poll() is None, "the search ended before it could be killed"
        time.sleep(0.02)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(timeout=60)
    (root,) = (tmp_path / "s").iterdir()
    storage = f"sqlite:///{root}/optuna.db"
    killed = optuna.load_study(study_name=root.name, storage=storage)
    before = len(killed.trials)
    left_running = [t.number for t in killed.trials
                    if t.state == optuna.trial.TrialState.RUNNING]
    assert left_running, "the kill fell between two rounds: nothing to reconcile"
    done = _hammerstudy(args, tmp_path)
    assert done.returncode == 0, done.stderr
    study = optuna.load_study(study_name=root.name, storage=storage)
    complete = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    lost = [t for t in study.trials if t.user_attrs.get("hammerstudy.lost")]
    assert len(complete) == 16 - sum(t.state == optuna.trial.TrialState.FAIL
                                     and not t.user_attrs.get("hammerstudy.lost")
                                     for t in study.trials)
    assert all(t.state == optuna.trial.TrialState.FAIL for t in lost)
    # every trial the kill left running was told its stored outcome or failed as lost
    assert not [t for t in study.trials if t.state == optuna.trial.TrialState.RUNNING]
    stored = set(pd.read_parquet(root / "results.parquet")["sample_index"])
    for number in left_running:
        trial = study.trials[number]
        assert (number in stored) != bool(trial.user_attrs.get("hammerstudy.lost"))
    frame = pd.read_parquet(root / "results.parquet")
    assert frame["sample_index"].is_unique
    # the resumed sampler moved on: its first trial is not the first sampled trial again
    assert study.trials[before].params != study.trials[1].params


def _optuna_study(url: str, name: str):
    import optuna

    return optuna.create_study(study_name=name, storage=url, load_if_exists=True,
                               directions=["minimize", "maximize"])


def test_reconcile_takes_only_this_stores_trials_in_a_shared_storage(tmp_path):
    """A shared storage: trials another store left running are not touched; in the
    store's own database every running trial is this store's, owner or not."""
    import optuna

    from hammerstudy.study.search import (
        LOST_ATTR,
        OWNER_ATTR,
        _reconcile_killed_trials,
        _store_owner,
    )
    from hammerstudy.study.session import StudySession

    (tmp_path / "store").mkdir()
    owner = _store_owner(tmp_path / "store")
    assert owner == _store_owner(tmp_path / "store")  # made once, read back after
    study_file = _study_file([{"metric": "handle_acc_hw_rms_m_s2", "direction": "minimize"},
                              {"metric": "blow_energy_j", "direction": "maximize"}])
    study = _optuna_study(f"sqlite:///{tmp_path}/shared.db", "s")
    mine, theirs, legacy = study.ask(), study.ask(), study.ask()
    mine.set_user_attr(OWNER_ATTR, owner)
    theirs.set_user_attr(OWNER_ATTR, "another store")
    session = StudySession("s", tmp_path / "store", settings=None, group_choices={})
    _reconcile_killed_trials(study, session, study_file, owner)
    states = {t.number: (t.state, t.user_attrs.get(LOST_ATTR)) for t in study.trials}
    running = optuna.trial.TrialState.RUNNING
    assert states[mine.number] == (optuna.trial.TrialState.FAIL, True)
    assert states[theirs.number][0] == running and states[legacy.number][0] == running
    # the store's own database: every trial left running is this store's
    _reconcile_killed_trials(study, session, study_file, None)
    assert all(t.state == optuna.trial.TrialState.FAIL for t in study.trials)


def test_a_trial_finishing_between_the_reads_is_counted_once(tmp_path):
    """The budget a round may still ask is counted from one read of the study: another
    machine tells its trial without the study's lock, so a trial running at a first read
    and complete at a second would be counted in neither, and a ninth trial asked for a
    budget of 8 (the PostgreSQL test saw it). Here the other machine's tell comes right
    after every read."""
    import optuna

    from hammerstudy.study.search import _trials_taken

    url = f"sqlite:///{tmp_path}/shared.db"
    study = _optuna_study(url, "s")
    done = study.ask()
    study.tell(done, [1.0, 1.0])
    ours, theirs = study.ask(), study.ask()
    other_machine = _optuna_study(url, "s")

    class TellsBetweenReads:
        """The study as this machine reads it, the other machine's tell after a read."""

        def get_trials(self, **kwargs):
            trials = study.get_trials(**kwargs)
            if other_machine.trials[theirs.number].state == optuna.trial.TrialState.RUNNING:
                other_machine.tell(theirs.number, [2.0, 2.0])
            return trials

    finished, running = _trials_taken(TellsBetweenReads())
    assert finished + running == 3  # every trial once: 1 + 2 before the tell, or 2 + 1
    assert (finished, running) == (1, 2)
    assert _trials_taken(study) == (2, 1)
    assert ours.number not in {done.number, theirs.number}


@pytest.mark.slow
def test_a_lost_nominal_trial_is_queued_again(tmp_path):
    """A first batch killed before any row was stored, on another host and by a version
    that set no owner: its trials are failed as lost, the nominal design is queued
    again, the budget is reached and the report names the trial that ran the nominal."""
    import optuna

    import hammerstudy as hs
    from hammerstudy.study.search import NOMINAL_ATTR

    design = tmp_path / "small_search.yaml"
    design.write_text(SEARCH_FILE)
    root = tmp_path / "s" / "lost-nominal"
    root.mkdir(parents=True)
    url = f"sqlite:///{root}/optuna.db"
    killed = _optuna_study(url, "lost-nominal")
    killed.enqueue_trial({"tool.orifice_diameter_m": 0.004}, user_attrs={NOMINAL_ATTR: True})
    for _ in range(4):
        killed.ask()  # RUNNING, no owner attribute, no stored row
    args = ["study=optimize", f"study.design={design}", f"study.store_dir={tmp_path}/s",
            "study.name=lost-nominal", "study.progress=false", f"hydra.run.dir={tmp_path}/r"]
    done = _hammerstudy(args, tmp_path)
    assert done.returncode == 0, done.stderr
    study = optuna.load_study(study_name="lost-nominal", storage=url)
    lost = [t.number for t in study.trials if t.user_attrs.get("hammerstudy.lost")]
    assert lost == [0, 1, 2, 3]
    finished = [t for t in study.trials if t.number not in lost]
    assert len(finished) == 8 and all(t.state != optuna.trial.TrialState.RUNNING
                                      for t in finished)
    (nominal,) = [t for t in finished if t.user_attrs.get(NOMINAL_ATTR)]
    default = hs.default_case()
    assert nominal.params == {k: default.numeric(k) for k in nominal.params}
    assert nominal.number == 4
    report = (root / "report.md").read_text()
    assert "The nominal design: trial 4." in report and "Nominal design (trial 4)" in report


@pytest.mark.slow
def test_two_stores_sharing_a_study_stop_at_its_budget(tmp_path):
    """Two jobs on one shared storage: together they run the study's budget (not each
    its own), each store only its own rows; a third that joins after the budget is
    spent runs nothing and says so."""
    import time

    import optuna

    design = tmp_path / "small_search.yaml"
    design.write_text(SEARCH_FILE.replace("trials: 8,", "trials: 16,"))
    url = f"sqlite:///{tmp_path}/shared.db"
    slow = {**os.environ, "HAMMERSTUDY_FAULTS": "slow@*"}  # every row 0.1 s longer

    def job(name):
        args = ["study=optimize", f"study.design={design}", f"study.store_dir={tmp_path}/{name}",
                "study.name=shared", f"study.optuna_storage={url}", "study.n_jobs=1",
                "study.progress=false", f"hydra.run.dir={tmp_path}/r{name}"]
        return subprocess.Popen([sys.executable, "-m", "hammerstudy", *args], cwd=tmp_path,
                                env=slow, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                text=True)

    first = job("a")
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:  # the second joins once the first has asked
        try:
            if optuna.load_study(study_name="shared", storage=url).trials:
                break
        except KeyError:
            pass
        time.sleep(0.2)
    second = job("b")
    for proc in (first, second):
        assert proc.wait(timeout=600) == 0, proc.stderr.read()
    study = optuna.load_study(study_name="shared", storage=url)
    assert len(study.trials) == 16
    assert all(t.state != optuna.trial.TrialState.RUNNING for t in study.trials)
    indices = [set(pd.read_parquet(tmp_path / n / "shared" / "results.parquet")
                   ["sample_index"]) for n in ("a", "b")]
    assert not indices[0] & indices[1] and indices[0] | indices[1] == set(range(16))
    third = job("c")
    assert third.wait(timeout=600) == 0, third.stderr.read()
    assert len(optuna.load_study(study_name="shared", storage=url).trials) == 16
    assert "This store ran no trial" in (tmp_path / "c" / "shared" / "report.md").read_text()


@pytest.mark.slow
def test_a_qmc_search_extended_continues_its_sequence(tmp_path):
    """QMC keeps its place in its sequence in the study: 2 trials, then study.trials=4,
    proposes exactly what a straight 4-trial run proposes (rounds of 2: the resumed
    run's round is a round of the sequence's own; one worker, short windows: only the
    proposals are compared)."""
    import optuna

    design = tmp_path / "qmc.yaml"
    design.write_text(SEARCH_FILE.replace("sampler: nsga2", "sampler: qmc")
                      .replace("trials: 8", "trials: 4").replace("batch: 4", "batch: 2")
                      .replace("sim.duration_s=0.5, sim.measure_s=0.2",
                               "sim.duration_s=0.3, sim.measure_s=0.1"))

    def params(store, *extra):
        args = ["study=optimize", f"study.design={design}", f"study.store_dir={store}",
                "study.name=q", "study.progress=false", "study.n_jobs=1",
                f"hydra.run.dir={store}-run", *extra]
        done = _hammerstudy(args, tmp_path)
        assert done.returncode == 0, done.stderr
        study = optuna.load_study(study_name="q", storage=f"sqlite:///{store}/q/optuna.db")
        return [t.params for t in study.trials]

    params(tmp_path / "resumed", "study.trials=2")
    resumed = params(tmp_path / "resumed", "study.trials=4")
    straight = params(tmp_path / "straight")
    assert len(resumed) == len(straight) == 4
    assert resumed == straight
