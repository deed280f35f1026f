"""Studies that survive: failure isolation, kill-and-resume, resume and force.

Every case runs the real command line (``python -m hammerstudy study=sobol ...``) on a
small design: 2 factors, N = 8 (32 runs of 0.5 s simulated each).
"""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

ROOT = Path(__file__).resolve().parents[1]
METRICS = ["handle_acc_hw_rms_m_s2", "cutting_force_peak_n", "p_uc_max_pa", "bit_acc_rms_m_s2"]


@pytest.fixture(scope="module")
def design(short_design):
    return short_design


def _command(design: Path, store: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "hammerstudy", "study=sobol", f"study.design={design}",
            "study.n=8", "study.name=s", f"study.store_dir={store}", "study.progress=false",
            f"hydra.run.dir={store}/run", *extra]


def _run(design: Path, store: Path, *extra: str, env: dict | None = None):
    done = subprocess.run(_command(design, store, *extra), cwd=ROOT, capture_output=True,
                          text=True, timeout=300, env=dict(os.environ, **(env or {})))
    return done


def _rows(store: Path) -> pd.DataFrame:
    frame = pd.read_parquet(store / "s" / "results.parquet")
    return frame.sort_values("sample_index").reset_index(drop=True)


@pytest.fixture(scope="module")
def clean(design, tmp_path_factory):
    store = tmp_path_factory.mktemp("clean")
    done = _run(design, store)
    assert done.returncode == 0, done.stderr
    return _rows(store)


@pytest.mark.slow
def test_injected_failures_are_isolated_and_recorded(design, clean, tmp_path):
    """A run that raises, one that diverges and one that kills its worker: the other
    29 rows are present and equal to the clean study's, the three carry their reasons,
    and the Sobol analysis imputes only because it is asked to, saying so."""
    faults = {"HAMMERSTUDY_FAULTS": "raise@2,diverge@7,crash@11"}
    refused = _run(design, tmp_path / "a", env=faults)
    assert refused.returncode == 2
    assert len(refused.stderr.strip().splitlines()) == 1
    assert "study.impute" in refused.stderr and "3 failed" in refused.stderr
    assert "impute='mean'" not in refused.stderr  # the CLI names its own remedy only

    done = _run(design, tmp_path / "b", "study.impute=mean", env=faults)
    assert done.returncode == 0, done.stderr
    rows = _rows(tmp_path / "b")
    assert rows["sample_index"].tolist() == list(range(32))
    failed = rows[rows["status"] == "failed"].set_index("sample_index")
    assert sorted(failed.index) == [2, 7, 11]
    assert "fault injected" in failed.loc[2, "error"]
    assert failed.loc[7, "error_kind"] == "diverged" and "non-physical" in failed.loc[7, "error"]
    assert failed.loc[11, "error_kind"] in ("WorkerCrash", "crash")
    good = rows[rows["status"] != "failed"]
    reference = clean.set_index("sample_index").loc[good["sample_index"], METRICS]
    assert (good.set_index("sample_index")[METRICS] == reference).all().all()
    report = (tmp_path / "b" / "s" / "report.md").read_text()
    assert "Imputation" in report and "mean" in report
    assert "3 failed" in report


@pytest.mark.slow
def test_killed_study_resumes_to_the_clean_result(design, clean, tmp_path):
    """SIGKILL to the whole process group (parent and workers) at a random moment after
    the first rows are stored; the rerun resumes and the store equals the clean one,
    row for row, each run once."""
    store = tmp_path / "killed"
    parts = store / "s" / "parts"
    slow = dict(os.environ, HAMMERSTUDY_FAULTS="slow@*")  # every row 0.1 s longer
    proc = subprocess.Popen(_command(design, store), cwd=ROOT, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True, env=slow)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not list(parts.glob("part-*.parquet")):
        if proc.poll() is not None:
            break
        time.sleep(0.05)
    time.sleep(random.Random().uniform(0.0, 0.5))
    assert proc.poll() is None, "the study ended before it could be killed"
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(timeout=60)
    stored_before = len(list(parts.glob("part-*.parquet"))) if parts.is_dir() else 0
    assert stored_before > 0

    done = _run(design, store)
    assert done.returncode == 0, done.stderr
    rows = _rows(store)
    assert rows["sample_index"].tolist() == list(range(32))  # each run once
    assert (rows[METRICS] == clean[METRICS]).all().all()
    assert (rows["run_id"] == clean["run_id"]).all()
    assert "resuming" in done.stdout


@pytest.mark.slow
def test_resume_skips_stored_runs_and_force_reruns_them(design, clean, tmp_path):
    store = tmp_path / "again"
    first = _run(design, store)
    assert first.returncode == 0, first.stderr
    stamp = _rows(store)["finished_at"]
    again = _run(design, store)
    assert again.returncode == 0 and "32 of 32 runs already stored" in again.stdout
    assert (_rows(store)["finished_at"] == stamp).all()
    forced = _run(design, store, "force=true")
    assert forced.returncode == 0, forced.stderr
    rows = _rows(store)
    assert len(rows) == 32 and (rows["finished_at"] > stamp).all()
    assert (rows[METRICS] == clean[METRICS]).all().all()


@pytest.mark.slow
def test_per_run_wall_time_limit_is_a_recorded_timeout(design, tmp_path):
    done = _run(design, tmp_path, "sim.max_wall_s=1e-6", "study.impute=mean")
    assert done.returncode == 2  # every row timed out: nothing to analyse
    rows = pd.read_parquet(tmp_path / "s" / "results.parquet")
    assert len(rows) == 32
    assert set(rows["error_kind"]) == {"timeout"}
    assert rows["error"].str.contains("wall-time limit").all()


@pytest.mark.slow
def test_sweep_resumes_in_the_same_sweep_directory(tmp_path):
    command = [sys.executable, "-m", "hammerstudy", "-m", "sim.duration_s=0.5",
               "sim.measure_s=0.2", "tool.speed_bpm=1830,2600", f"hydra.sweep.dir={tmp_path}"]
    first = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert first.returncode == 0, first.stderr
    before = pd.read_parquet(tmp_path / "results.parquet").sort_values("sample_index")
    again = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr
    assert again.stdout.count("already stored") == 2
    after = pd.read_parquet(tmp_path / "results.parquet").sort_values("sample_index")
    assert len(after) == 2
    assert (after["finished_at"].to_numpy() == before["finished_at"].to_numpy()).all()


@pytest.mark.slow
def test_rerun_after_failures_retries_only_them_and_analyses_one_row_per_sample(
    design, clean, tmp_path
):
    faults = {"HAMMERSTUDY_FAULTS": "raise@2,diverge@7,crash@11"}
    first = _run(design, tmp_path, "study.impute=mean", env=faults)
    assert first.returncode == 0, first.stderr
    again = _run(design, tmp_path)  # no faults now: resume retries the 3 failed rows
    assert again.returncode == 0, again.stderr
    assert "29 of 32 runs already stored" in again.stdout
    rows = _rows(tmp_path)
    good = rows[rows["status"] != "failed"].drop_duplicates("sample_index")
    assert good["sample_index"].tolist() == list(range(32))
    assert (good[METRICS].to_numpy() == clean[METRICS].to_numpy()).all()
    report = (tmp_path / "s" / "report.md").read_text()
    assert "Imputation: none" in report


def _group_processes(pgid: int) -> list[str]:
    """Live processes of the process group (zombies, already dead, left out)."""
    out = subprocess.run(["ps", "-e", "-o", "pid=,pgid=,stat=,args="], capture_output=True,
                         text=True, check=True).stdout
    return [line for line in out.splitlines()
            if line.split()[1] == str(pgid) and not line.split()[2].startswith("Z")]


@pytest.mark.slow
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["ctrl-c", "sigterm"])
def test_interrupt_ends_in_one_line_and_leaves_no_process_or_temp_part(design, clean, tmp_path,
                                                                      signum):
    """Ctrl-C (SIGINT) or SIGTERM to the study's process: one line saying how many runs
    are stored and how to resume; no worker process and no temporary part left; the same
    command then resumes to the clean result."""
    store = tmp_path / "interrupted"
    parts = store / "s" / "parts"
    slow = dict(os.environ, HAMMERSTUDY_FAULTS="slow@*")
    proc = subprocess.Popen(_command(design, store), cwd=ROOT, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, start_new_session=True,
                            env=slow)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not list(parts.glob("part-*.parquet")):
        assert proc.poll() is None, proc.stderr.read()
        time.sleep(0.05)
    proc.send_signal(signum)  # to the parent only, as a terminal's Ctrl-C or a kill would
    _, stderr = proc.communicate(timeout=60)
    lines = stderr.strip().splitlines()
    assert len(lines) == 1, stderr
    assert "interrupted" in lines[0] and "of 32 runs stored in" in lines[0], lines[0]
    assert "run the same command to resume" in lines[0]
    assert proc.returncode == (130 if signum == signal.SIGINT else 143)
    time.sleep(1.0)
    assert _group_processes(proc.pid) == []
    assert list(parts.glob(".*.tmp")) == []
    done = _run(design, store)
    assert done.returncode == 0, done.stderr
    rows = _rows(store)
    assert rows["sample_index"].tolist() == list(range(32))
    assert (rows[METRICS] == clean[METRICS]).all().all()


@pytest.mark.slow
def test_resume_removes_temporary_parts_a_killed_writer_left(design, clean, tmp_path):
    store = tmp_path / "stale"
    parts = store / "s" / "parts"
    parts.mkdir(parents=True)
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    stale = parts / f".part-20261215T000000000000-{dead.pid}-0123abcd-4567ef01.tmp"
    stale.write_bytes(b"half a part")
    done = _run(design, store)
    assert done.returncode == 0, done.stderr
    assert not stale.exists()
