"""Studies that survive: failure isolation, kill-and-resume, resume and force; no
process outliving a study killed with SIGKILL; Ctrl-C and SIGTERM at any moment.

Every case runs the real command line (``python -m hammerstudy study=sobol ...``) on a
small design: 2 factors, N = 8 (32 runs of 0.5 s simulated each); the kill -9 checks
also a small search (``study=optimize``) and calibration (``study=calibrate``).
"""

from __future__ import annotations

import contextlib
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
from conftest import copy_store, short_sobol_command, wait_for

ROOT = Path(__file__).resolve().parents[1]
METRICS = ["handle_acc_hw_rms_m_s2", "cutting_force_peak_n", "p_uc_max_pa", "bit_acc_rms_m_s2"]


@pytest.fixture(scope="module")
def design(shared_short_design):
    return shared_short_design


def _command(design: Path, store: Path, *extra: str) -> list[str]:
    return short_sobol_command(design, store, *extra)


def _run(design: Path, store: Path, *extra: str, env: dict | None = None):
    done = subprocess.run(_command(design, store, *extra), cwd=ROOT, capture_output=True,
                          text=True, timeout=300, env=dict(os.environ, **(env or {})))
    return done


def _rows(store: Path) -> pd.DataFrame:
    frame = pd.read_parquet(store / "s" / "results.parquet")
    return frame.sort_values("sample_index").reset_index(drop=True)


@pytest.fixture(scope="module")
def clean(short_sobol_store):
    """The rows of the session's clean study (:func:`conftest.short_sobol_store`)."""
    return _rows(short_sobol_store)


FAULTS = {"HAMMERSTUDY_FAULTS": "raise@2,diverge@7,crash@11"}


@pytest.fixture(scope="module")
def faulted(design, tmp_path_factory):
    """The store of the study with three injected failures, run with study.impute=mean
    (read by one test, copied and resumed by another)."""
    store = tmp_path_factory.mktemp("faulted")
    done = _run(design, store, "study.impute=mean", env=FAULTS)
    assert done.returncode == 0, done.stderr
    return store


@pytest.mark.slow
def test_injected_failures_are_isolated_and_recorded(design, clean, faulted, tmp_path):
    """A run that raises, one that diverges and one that kills its worker: the other
    29 rows are present and equal to the clean study's, the three carry their reasons,
    and the Sobol analysis imputes only because it is asked to, saying so."""
    # the faulted rows again without study.impute: the three failed rows are retried
    # (and fail again), the 29 stored are not run again
    refused = _run(design, copy_store(faulted, tmp_path / "a"), env=FAULTS)
    assert refused.returncode == 2
    assert len(refused.stderr.strip().splitlines()) == 1
    assert "study.impute" in refused.stderr and "3 failed" in refused.stderr
    assert "impute='mean'" not in refused.stderr  # the CLI names its own remedy only

    rows = _rows(faulted)
    assert rows["sample_index"].tolist() == list(range(32))
    failed = rows[rows["status"] == "failed"].set_index("sample_index")
    assert sorted(failed.index) == [2, 7, 11]
    assert "fault injected" in failed.loc[2, "error"]
    assert failed.loc[7, "error_kind"] == "diverged" and "non-physical" in failed.loc[7, "error"]
    assert failed.loc[11, "error_kind"] in ("WorkerCrash", "crash")
    good = rows[rows["status"] != "failed"]
    reference = clean.set_index("sample_index").loc[good["sample_index"], METRICS]
    assert (good.set_index("sample_index")[METRICS] == reference).all().all()
    report = (faulted / "s" / "report.md").read_text()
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
def test_resume_skips_stored_runs_and_force_reruns_them(design, clean, short_sobol_store,
                                                        tmp_path):
    store = copy_store(short_sobol_store, tmp_path / "again")  # a finished study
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
    design, clean, faulted, tmp_path
):
    store = copy_store(faulted, tmp_path / "faulted")  # run with the faults, imputed
    again = _run(design, store)  # no faults now: resume retries the 3 failed rows
    assert again.returncode == 0, again.stderr
    assert "29 of 32 runs already stored" in again.stdout
    rows = _rows(store)
    good = rows[rows["status"] != "failed"].drop_duplicates("sample_index")
    assert good["sample_index"].tolist() == list(range(32))
    assert (good[METRICS].to_numpy() == clean[METRICS].to_numpy()).all()
    report = (store / "s" / "report.md").read_text()
    assert "Imputation: none" in report


def _group_processes(pgid: int) -> list[str]:
    """Live processes of the process group (zombies, already dead, left out)."""
    # -ww: whole command lines (ps cuts them at 80 columns when it cannot tell the
    # width of a terminal, as under pytest)
    out = subprocess.run(["ps", "-ww", "-e", "-o", "pid=,pgid=,stat=,args="],
                         capture_output=True, text=True, check=True).stdout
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
def test_resume_removes_temporary_parts_a_killed_writer_left(design, short_sobol_store,
                                                            tmp_path):
    """A temporary part of a writer that has died is removed when the study is opened
    again (here a finished study: the resume itself runs nothing)."""
    store = copy_store(short_sobol_store, tmp_path / "stale")
    parts = store / "s" / "parts"
    parts.mkdir(parents=True, exist_ok=True)
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    stale = parts / f".part-20261215T000000000000-{dead.pid}-0123abcd-4567ef01.tmp"
    stale.write_bytes(b"half a part")
    done = _run(design, store)
    assert done.returncode == 0, done.stderr
    assert not stale.exists()


# --- no process outlives its study; Ctrl-C and SIGTERM at any moment -------------------
#: A small search and a small calibration (0.5 s windows), for the kill -9 checks.
_SEARCH = (
    "description: a small search\n"
    "objectives:\n"
    "  - {metric: handle_acc_hw_rms_m_s2, direction: minimize}\n"
    "  - {metric: blow_energy_j, direction: maximize}\n"
    "search: {sampler: nsga2, trials: 8, seed: 3, batch: 4, population: 4}\n"
    "overrides: [sim.steady=window, sim.duration_s=0.5, sim.measure_s=0.2]\n"
    "factors:\n"
    "  tool.orifice_diameter_m: {relative: [0.8, 1.2]}\n"
    "  tool.mass_striker_kg: {relative: [0.9, 1.1]}\n"
)
_FIT = (
    "targets: targets.csv\n"
    "fit_groups: [fit]\n"
    "search: {sampler: tpe, trials: 8, batch: 4, polish: 2, seed: 0}\n"
    "overrides: [sim.steady=window, sim.duration_s=0.5, sim.measure_s=0.2]\n"
    "factors:\n"
    "  tool.orifice_diameter_m: {relative: [0.9, 1.2]}\n"
    "  tool.spring_rate_n_per_m: [2000.0, 6000.0]\n"
)
_TARGETS = (
    "group,case,overrides,metric,value,weight,reference\n"
    "fit,nominal,,p_uc_max_pa,480000.0,1,\n"
    "fit,nominal,,handle_acc_hw_rms_m_s2,8.0,1,\n"
    "fit,slow,tool.speed_bpm=1600,p_uc_max_pa,450000.0,1,\n"
)
#: How long the processes of a killed study may take to go [s].
GONE_WITHIN_S = 10.0


def _study_command(kind: str, design: Path, tmp_path: Path) -> list[str]:
    """The command line of a small study of ``kind`` (its store under ``tmp_path``)."""
    store = tmp_path / "store"
    if kind in ("sobol", "sobol-dask"):
        extra = ["study.executor=dask"] if kind == "sobol-dask" else []
        return _command(design, store, *extra)
    if kind == "optimize":
        (tmp_path / "search.yaml").write_text(_SEARCH)
        spec = tmp_path / "search.yaml"
    else:
        (tmp_path / "targets.csv").write_text(_TARGETS)
        (tmp_path / "fit.yaml").write_text(_FIT)
        spec = tmp_path / "fit.yaml"
    return [sys.executable, "-m", "hammerstudy", f"study={kind}", f"study.design={spec}",
            f"study.store_dir={store}", "study.progress=false", f"hydra.run.dir={tmp_path}/run"]


def _start(command: list[str], **env: str) -> subprocess.Popen:
    """The study in a process group of its own (its pid is the group's id)."""
    return subprocess.Popen(command, cwd=ROOT, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, start_new_session=True,
                            env=dict(os.environ, **env))


def _first_row_stored(store: Path):
    return lambda: any(store.glob("**/parts/part-*.parquet"))


def _gone(pgid: int, within: float = GONE_WITHIN_S) -> list[str]:
    """The processes of the group still alive after ``within`` seconds ([] as soon as
    none is)."""
    deadline = time.monotonic() + within
    while (left := _group_processes(pgid)) and time.monotonic() < deadline:
        time.sleep(0.1)
    return left


def _kill_group(proc: subprocess.Popen) -> None:
    """Whatever is left of the study's process group (a failing test leaves nothing)."""
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(proc.pid, signal.SIGKILL)
    with contextlib.suppress(subprocess.TimeoutExpired):
        proc.communicate(timeout=30)


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["sobol", "optimize", "calibrate", "sobol-dask"])
def test_kill_9_of_the_parent_leaves_no_process(design, tmp_path, kind):
    """SIGKILL to the study's process only (an OOM kill), while its workers run rows:
    every worker and resource tracker of its process group is gone within seconds
    (they watch the parent; the trackers end with the last holder of their pipe)."""
    if kind == "sobol-dask":
        pytest.importorskip("distributed", reason="needs the 'dask' extra")
    proc = _start(_study_command(kind, design, tmp_path), HAMMERSTUDY_FAULTS="slow@*")
    try:
        wait_for(proc, _first_row_stored(tmp_path / "store"), "stored row")
        before = _group_processes(proc.pid)
        assert len(before) >= 3, before  # the study and its two workers at least
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
        left = _gone(proc.pid)
        assert left == [], f"still alive {GONE_WITHIN_S:g} s after kill -9 of the study:\n" \
            + "\n".join(left)
    finally:
        _kill_group(proc)


def _loky_workers(pgid: int) -> list[str]:
    return [line for line in _group_processes(pgid) if "LokyProcess" in line]


@pytest.mark.slow
def test_kill_9_while_the_workers_start_leaves_no_process(design, tmp_path):
    """SIGKILL to the study as soon as its loky workers exist, before any row: a worker
    whose parent died before it set up its watch ends too."""
    proc = _start(_study_command("sobol", design, tmp_path))
    try:
        wait_for(proc, lambda: _loky_workers(proc.pid), "loky worker")
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
        left = _gone(proc.pid)
        assert left == [], "still alive after kill -9 of the study:\n" + "\n".join(left)
    finally:
        _kill_group(proc)


def _one_interrupted_line(stderr: str, name: str) -> str:
    lines = stderr.strip().splitlines()
    assert len(lines) == 1, stderr
    assert lines[0].startswith(f"hammerstudy: interrupted ({name})"), lines[0]
    assert lines[0].endswith("run the same command to resume"), lines[0]
    return lines[0]


@pytest.mark.slow
def test_ctrl_c_again_and_again_while_stopping_still_ends_in_one_line(design, tmp_path):
    """Ctrl-C as a terminal sends it (to the whole process group), then again every
    50 ms until the study has ended: its workers stopped, its finished rows counted,
    and its interpreter shut down, none of them broken off by the later ones. One
    line, exit code 130 (not death by SIGINT), no process left."""
    proc = _start(_study_command("sobol", design, tmp_path), HAMMERSTUDY_FAULTS="slow@*")
    try:
        wait_for(proc, _first_row_stored(tmp_path / "store"), "stored row")
        sent = 0
        deadline = time.monotonic() + 60
        while proc.poll() is None and time.monotonic() < deadline:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGINT)
                sent += 1
            time.sleep(0.05)
        _, stderr = proc.communicate(timeout=30)
        assert proc.returncode == 130, (proc.returncode, stderr)
        assert sent >= 2, sent
        line = _one_interrupted_line(stderr, "Ctrl-C")
        assert "of 32 runs stored in" in line
        left = _gone(proc.pid)
        assert left == [], "\n".join(left)
    finally:
        _kill_group(proc)


def _handles_sigterm(pid: int) -> bool:
    """The process has a handler for SIGTERM (Linux: its SigCgt mask)."""
    try:
        with open(f"/proc/{pid}/status") as status:
            caught = next(line for line in status if line.startswith("SigCgt:"))
    except (OSError, StopIteration):
        return False
    return bool(int(caught.split()[1], 16) & (1 << (signal.SIGTERM - 1)))


@pytest.mark.parametrize("when", ["handler", "1s"], ids=["at-once", "after-1s"])
def test_sigterm_in_the_first_second_ends_in_one_line(design, tmp_path, when):
    """SIGTERM while the command still imports and composes (before any row): the
    interrupted line and exit code 143, not death by the signal. ``at-once``: as soon
    as the process handles SIGTERM, which must be within its first second."""
    proc = _start(_study_command("sobol", design, tmp_path))
    try:
        if when == "handler" and os.path.exists(f"/proc/{proc.pid}/status"):
            started = time.monotonic()
            wait_for(proc, lambda: _handles_sigterm(proc.pid), "SIGTERM handler", 10.0)
            assert time.monotonic() - started < 1.0
        else:
            time.sleep(1.0)
        proc.send_signal(signal.SIGTERM)
        _, stderr = proc.communicate(timeout=60)
        assert proc.returncode == 143, (proc.returncode, stderr)
        _one_interrupted_line(stderr, "SIGTERM")
        assert _gone(proc.pid) == []
    finally:
        _kill_group(proc)


@pytest.mark.slow
def test_sigterm_before_any_row_stops_the_starting_workers(design, tmp_path):
    """SIGTERM once the workers exist but before any row is stored: the study's line
    (0 of 32 runs stored), exit code 143, and the workers gone with it."""
    proc = _start(_study_command("sobol", design, tmp_path))
    try:
        wait_for(proc, lambda: _loky_workers(proc.pid), "loky worker")
        proc.send_signal(signal.SIGTERM)
        _, stderr = proc.communicate(timeout=60)
        assert proc.returncode == 143, (proc.returncode, stderr)
        assert "of 32 runs stored in" in _one_interrupted_line(stderr, "SIGTERM")
        left = _gone(proc.pid)
        assert left == [], "\n".join(left)
    finally:
        _kill_group(proc)


def test_a_second_signal_while_stopping_is_ignored_then_quits(monkeypatch):
    """The handler of the command: the first Ctrl-C or SIGTERM raises; another one
    within STOP_GRACE_S is ignored; one after that exits at once."""
    from hammerstudy.app import main as cli

    quits = []
    monkeypatch.setattr(cli, "_quit_now", lambda signum, frame=None: quits.append(signum))

    def does_not_raise(signum: int) -> None:
        try:
            cli._on_stop_signal(signum, None)
        except KeyboardInterrupt as raised:  # not out of the test: pytest would stop
            pytest.fail(f"a signal while stopping raised {type(raised).__name__}")

    monkeypatch.setattr(cli, "_first_stop", None)
    with pytest.raises(cli.Terminated):
        cli._on_stop_signal(signal.SIGTERM, None)
    does_not_raise(signal.SIGINT)
    monkeypatch.setattr(cli, "_first_stop", time.monotonic() - cli.STOP_GRACE_S + 5.0)
    does_not_raise(signal.SIGTERM)
    assert quits == []
    monkeypatch.setattr(cli, "_first_stop", time.monotonic() - cli.STOP_GRACE_S - 0.1)
    does_not_raise(signal.SIGINT)
    assert quits == [signal.SIGINT]
    monkeypatch.setattr(cli, "_first_stop", None)
    with pytest.raises(KeyboardInterrupt) as raised:
        cli._on_stop_signal(signal.SIGINT, None)
    assert type(raised.value) is KeyboardInterrupt


def test_main_called_in_a_process_puts_its_signal_handlers_back(capsys, monkeypatch):
    from hammerstudy.app import main as cli

    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    monkeypatch.setattr(sys, "argv", ["hammerstudy", "study.no_such_key=1"])
    monkeypatch.setattr(cli, "_invoked_as_cli", lambda: False)
    with pytest.raises(SystemExit) as exit_:
        cli.main()
    assert exit_.value.code == 2
    assert {s: signal.getsignal(s) for s in before} == before


def _worker_guard(index: int, row: dict) -> dict:
    """What a loky worker's guard set up (module level: picklable)."""
    import ctypes
    import threading

    pdeathsig = ctypes.c_int(0)
    if sys.platform.startswith("linux"):
        ctypes.CDLL(None).prctl(2, ctypes.byref(pdeathsig), 0, 0, 0)  # PR_GET_PDEATHSIG
    return {"pid": os.getpid(), "ppid": os.getppid(), "pdeathsig": pdeathsig.value,
            "sigint_ignored": signal.getsignal(signal.SIGINT) is signal.SIG_IGN,
            "watching": any(t.name == "hammerstudy-parent-watch" and t.daemon
                            for t in threading.enumerate())}


def test_loky_workers_watch_their_parent_and_the_pool_is_reused():
    """Every loky worker has its parent watch (the poll thread, and SIGKILL on the
    parent's death on Linux) and leaves SIGINT to the parent; a second design reuses
    the same workers (the guard's arguments do not change between designs)."""
    from hammerstudy.study.runner import run_design

    rows = [{"x": float(i)} for i in range(8)]
    first = run_design(rows, _worker_guard, n_jobs=2, batch_size=1, progress=False)
    again = run_design(rows, _worker_guard, n_jobs=2, batch_size=1, progress=False)
    for record in first:
        assert record["status"] == "ok", record
        assert record["ppid"] == os.getpid() and record["watching"]
        assert record["sigint_ignored"]
        if sys.platform.startswith("linux"):
            assert record["pdeathsig"] == signal.SIGKILL
    assert {r["pid"] for r in again} <= {r["pid"] for r in first}
