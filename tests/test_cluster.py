"""Beyond one machine, with real processes: a dask cluster of separate ``dask
scheduler`` / ``dask worker`` processes on loopback, and submitit job arrays (its local
executor: every job a process of its own, as a SLURM job would be).

Every study here is the small design of ``conftest.SHORT_DESIGN`` (2 factors, Sobol N = 4:
16 rows of 0.5 s simulated) and must give the rows of the same study on the local loky
executor bit for bit, also after its faults:

* a worker killed with SIGKILL mid-study (nanny and worker: a lost node): the study
  completes, every row written once (a batch the dead worker held runs again, once);
* the scheduler killed: the client ends with one line (what happened, what is stored,
  how to resume; exit code 2, like a store that failed mid-study), and a resume against
  a new scheduler completes the study exactly;
* a worker running another version of hammerstudy: one line naming the worker and both
  versions, before any row runs;
* workers never touch the store: an audit hook in every worker (``cluster_audit.py``)
  records every path it opens or lists under the store directory; there must be none;
* a submitit job killed mid-array (SIGKILL: submitted again by the client) and one
  pre-empted (SIGUSR2: requeued by submitit itself): every row once.

The processes of a test are killed (SIGKILL to each one's process group) when it ends,
whatever its outcome.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
from cluster_processes import THREAD_ENV, LoopbackCluster
from conftest import wait_for

pytest.importorskip("distributed", reason="needs the 'dask' extra (in dev)")

ROOT = Path(__file__).resolve().parents[1]
AUDIT = Path(__file__).with_name("cluster_audit.py")
#: Record fields that legitimately differ between two runs of the same row.
VOLATILE = ("wall_time_s", "finished_at")
ROWS = 16  # Sobol N = 4 over 2 factors
SLOW = {"HAMMERSTUDY_FAULTS": "slow@*"}  # every row 0.1 s longer: time to kill mid-study


@pytest.fixture(scope="module")
def design(short_design):
    return short_design


def _overrides(design: Path, store: Path, *extra: str) -> list[str]:
    return ["study=sobol", f"study.design={design}", "study.n=4", "study.name=s",
            f"study.store_dir={store}", "study.progress=false", *extra]


def _command(design: Path, store: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "hammerstudy", *_overrides(design, store, *extra),
            f"hydra.run.dir={store}/run"]


class Writes:
    """Every record the study writes into its store (``StudySession.write``, the one
    place rows are stored), by sample index; ``after_first`` runs once, after the first
    part is written (to kill something mid-study)."""

    def __init__(self, after_first=None) -> None:
        self.indices: list[int] = []
        self.after_first = after_first

    def install(self, monkeypatch) -> None:
        from hammerstudy.study.session import StudySession

        original = StudySession.write

        def write(session, records):
            original(session, records)
            self.indices.extend(int(r["sample_index"]) for r in records)
            if self.after_first is not None:
                action, self.after_first = self.after_first, None
                action()

        monkeypatch.setattr(StudySession, "write", write)


def _run_in_process(design: Path, store: Path, *extra: str) -> pd.DataFrame:
    """The study run by this process as ``python -m hammerstudy`` would (compose, run,
    report); its rows."""
    from hammerstudy.app.compose import compose
    from hammerstudy.app.studies import run_study

    overrides = _overrides(design, store, *extra)
    root = run_study(compose(overrides), overrides, {"study": "sobol"})
    assert (root / "report.md").is_file()
    return _rows(store)


def _rows(store: Path) -> pd.DataFrame:
    """The stored rows, without what differs between two runs of the same rows (their
    times) and the command's group choices (``group.*``: a command line records Hydra's,
    a study run in this process only ``study``)."""
    frame = pd.read_parquet(store / "s" / "results.parquet")
    frame = frame.sort_values("sample_index").reset_index(drop=True)
    return frame.drop(columns=[c for c in frame.columns
                               if c in VOLATILE or c.startswith("group.")])


def _assert_same_rows(rows: pd.DataFrame, loky: pd.DataFrame) -> None:
    assert rows["sample_index"].tolist() == list(range(ROWS))
    assert (rows["status"] != "failed").all(), rows.loc[rows["status"] == "failed", "error"]
    pd.testing.assert_frame_equal(rows, loky, check_exact=True)


@pytest.fixture(scope="module")
def loky_rows(design, tmp_path_factory) -> pd.DataFrame:
    """The reference: the study on the local loky executor (2 worker processes)."""
    return _run_in_process(design, tmp_path_factory.mktemp("loky"), "study.executor=loky")


@pytest.fixture
def cluster(tmp_path):
    """A :class:`LoopbackCluster` factory; every process it started is killed at the
    end of the test, whatever its outcome."""
    made: list[LoopbackCluster] = []

    def make(name: str = "cluster") -> LoopbackCluster:
        c = LoopbackCluster(tmp_path / f"{name}-home", tmp_path / f"{name}-logs")
        made.append(c)
        return c

    yield make
    for c in made:
        c.close()


def _two_workers(make, *extra: str, env: dict | None = None, name: str = "cluster"):
    c = make(name)
    c.start_scheduler()
    for worker in ("a", "b"):
        c.start_worker(worker, *extra, env=env)
    c.wait_for_workers(2)
    return c


def _on_workers(address: str, function) -> dict:
    """``client.run(function)`` on every worker (``function`` pickled by value)."""
    from distributed import Client

    with Client(address, timeout=10, set_as_default=False) as client:
        return client.run(function)


# --- dask ------------------------------------------------------------------------------
@pytest.mark.slow
def test_dask_cluster_matches_loky_and_never_touches_the_store(
        design, loky_rows, cluster, tmp_path, monkeypatch):
    """Scheduler and two workers, each its own process with its own command line (the
    workers' working directory elsewhere): the rows equal the loky run's bit for bit,
    each written once, by this process; no worker opened or listed anything under the
    store (and the audit does see it when one does: the control at the end)."""
    store = tmp_path / "store"
    store.mkdir()
    c = _two_workers(cluster, "--preload", str(AUDIT),
                     env={"HAMMERSTUDY_WATCH_DIR": str(store)})
    writes = Writes()
    writes.install(monkeypatch)
    rows = _run_in_process(design, store, "study.executor=dask",
                           f"study.dask_address={c.address}")
    _assert_same_rows(rows, loky_rows)
    assert sorted(writes.indices) == list(range(ROWS))

    def touches(dask_worker):
        return list(dask_worker.hammerstudy_touches)

    seen = _on_workers(c.address, touches)
    assert len(seen) == 2 and all(v == [] for v in seen.values()), seen

    def list_the_store(dask_worker):  # the control: what a worker reading it would do
        from hammerstudy.study.store import RunStore

        RunStore(os.environ["HAMMERSTUDY_WATCH_DIR"] + "/s").part_paths()
        return list(dask_worker.hammerstudy_touches)

    assert all(v for v in _on_workers(c.address, list_the_store).values())


@pytest.mark.slow
def test_the_pages_shutdown_ends_every_process_cleanly(design, cluster, tmp_path):
    """docs/cluster.md's loopback cluster after a study, stopped as the page says (the
    workers first, then the scheduler): every process has ended within seconds (no
    nanny waits out its timeout to SIGKILL its worker) and no log holds a traceback
    (a worker that finds the scheduler gone while it closes logs CommClosedError)."""
    c = _two_workers(cluster)
    _run_in_process(design, tmp_path / "store", "study.executor=dask",
                    f"study.dask_address={c.address}")
    took = c.stop()
    assert all(p.poll() is not None for p in c.processes)
    assert took < 8.0, f"the shutdown took {took:.1f} s: {c.logs()}"
    logs = c.logs()
    assert "Traceback" not in logs and "CommClosedError" not in logs, logs


@pytest.mark.slow
def test_a_worker_killed_mid_study_loses_no_row_and_duplicates_none(
        design, loky_rows, cluster, tmp_path, monkeypatch):
    """SIGKILL to one worker's process group (nanny and worker: its node is lost) after
    the first part is stored, while both run rows: the study completes on the other, the
    batches the dead one held run again, and every row is written exactly once."""
    c = _two_workers(cluster, env=SLOW)
    victim = c.workers[1]
    writes = Writes(after_first=lambda: c.kill(victim))
    writes.install(monkeypatch)
    rows = _run_in_process(design, tmp_path / "store", "study.executor=dask",
                           f"study.dask_address={c.address}")
    assert victim.poll() is not None  # it did die mid-study
    assert sorted(writes.indices) == list(range(ROWS)), writes.indices
    _assert_same_rows(rows, loky_rows)


@pytest.mark.slow
def test_a_lost_scheduler_is_one_line_and_a_new_one_resumes_exactly(
        design, loky_rows, cluster, tmp_path, monkeypatch):
    """``python -m hammerstudy ... study.executor=dask study.dask_address=...``; the
    scheduler killed (SIGKILL) after the first part is stored: one line on stderr naming
    the scheduler, what is stored and how to resume, exit code 2; the same study against
    a new scheduler (a new worker) runs exactly the rows that were not stored, and ends
    with the loky run's rows."""
    store = tmp_path / "store"
    first = _two_workers(cluster, env=SLOW, name="first")
    proc = subprocess.Popen(
        _command(design, store, "study.executor=dask", f"study.dask_address={first.address}"),
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        start_new_session=True)
    try:
        wait_for(proc, lambda: any((store / "s" / "parts").glob("part-*.parquet")),
                  "a stored part")
        first.kill(first.scheduler)
        _, stderr = proc.communicate(timeout=120)
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
    lines = stderr.strip().splitlines()
    assert len(lines) == 1, stderr
    assert proc.returncode == 2, (proc.returncode, stderr)
    assert f"lost the dask scheduler at {first.address}" in lines[0], lines[0]
    assert f"of {ROWS} runs stored in {store / 's'}" in lines[0], lines[0]
    assert "run the same command with study.dask_address=" in lines[0], lines[0]
    first.close()

    stored = set(pd.read_parquet(store / "s" / "parts")["sample_index"])
    assert 0 < len(stored) < ROWS
    assert f"{len(stored)} of {ROWS} runs stored" in lines[0]

    second = cluster("second")  # one worker is enough to finish it
    second.start_scheduler()
    second.start_worker("c")
    second.wait_for_workers(1)
    writes = Writes()
    writes.install(monkeypatch)
    rows = _run_in_process(design, store, "study.executor=dask",
                           f"study.dask_address={second.address}")
    assert sorted(writes.indices) == sorted(set(range(ROWS)) - stored)
    _assert_same_rows(rows, loky_rows)


def _package_of_another_version(where: Path, version: str) -> Path:
    """A copy of the installed package whose ``_version.py`` says ``version`` (a node
    that has not been updated), for ``PYTHONPATH``."""
    import hammerstudy

    source = Path(hammerstudy.__file__).parent
    target = where / "hammerstudy"
    shutil.copytree(source, target, ignore=shutil.ignore_patterns("__pycache__"))
    (target / "_version.py").write_text(f'__version__ = "{version}"\n')
    return where


@pytest.mark.slow
def test_a_worker_of_another_version_or_none_is_refused_before_any_row(design, cluster, tmp_path):
    """One worker imports another hammerstudy (a copy saying 0.1.99 on its PYTHONPATH):
    the command ends with one line naming that worker and both versions, exit code 2;
    no row is stored and no worker ran a task (the check is made at connect). Then a
    worker without hammerstudy at all: one line saying so."""
    import hammerstudy

    old = _package_of_another_version(tmp_path / "old-node", "0.1.99")
    c = cluster()
    c.start_scheduler()
    c.start_worker("current")
    stale = c.start_worker("stale", env={"PYTHONPATH": str(old)})
    c.wait_for_workers(2)

    def worker_versions(dask_worker):
        import hammerstudy._version as v

        return dask_worker.name, v.__version__

    versions = dict(_on_workers(c.address, worker_versions).values())
    assert versions == {"current": hammerstudy.__version__, "stale": "0.1.99"}, versions
    store = tmp_path / "store"
    done = subprocess.run(
        _command(design, store, "study.executor=dask", f"study.dask_address={c.address}"),
        cwd=ROOT, capture_output=True, text=True, timeout=300)
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 2 and len(lines) == 1, (done.returncode, done.stderr)
    assert "dask worker tcp://127.0.0.1:" in lines[0], lines[0]
    assert "runs hammerstudy 0.1.99" in lines[0], lines[0]
    assert f"this client hammerstudy {hammerstudy.__version__}" in lines[0], lines[0]
    assert not list(store.glob("s/parts/*.parquet")) and not (store / "s" / "results.parquet"
                                                              ).exists()
    assert stale.poll() is None  # refused, not crashed

    def tasks_run(dask_worker):
        return dask_worker.state.executed_count

    assert set(_on_workers(c.address, tasks_run).values()) == {0}  # checked at connect

    # a node where hammerstudy is not installed: the editable install's import hooks
    # removed at the worker's start (sitecustomize runs after site-packages' .pth files)
    c.kill(stale)
    bare = tmp_path / "bare-node"
    bare.mkdir()
    (bare / "sitecustomize.py").write_text(
        "import sys\n"
        "sys.meta_path[:] = [f for f in sys.meta_path\n"
        "                    if 'hammerstudy' not in getattr(f, '__module__', '')]\n"
        "sys.path[:] = [p for p in sys.path if 'hammerstudy' not in p]\n"
        "sys.path_hooks[:] = [h for h in sys.path_hooks\n"
        "                     if 'hammerstudy' not in getattr(h, '__module__', '')]\n"
        "sys.path_importer_cache.clear()\n")
    c.start_worker("bare", env={"PYTHONPATH": str(bare)})
    c.wait_for_names({"current", "bare"})

    def can_import(dask_worker):
        import importlib.util

        return dask_worker.name, importlib.util.find_spec("hammerstudy") is not None

    assert dict(_on_workers(c.address, can_import).values()) == {"current": True,
                                                                 "bare": False}
    from hammerstudy.study.runner import WorkerMismatch

    with pytest.raises(WorkerMismatch, match=r"^dask worker tcp://127\.0\.0\.1:\d+ cannot "
                       r"import hammerstudy \(ModuleNotFoundError") as refused:
        _run_in_process(design, store, "study.executor=dask", f"study.dask_address={c.address}")
    assert "\n" not in str(refused.value)
    assert not list(store.glob("s/parts/*.parquet"))


# --- submitit --------------------------------------------------------------------------
def _job_tasks() -> list:
    """The submitit job processes (``python -m submitit.core._submit``) under this one."""
    import psutil

    tasks = []
    for proc in psutil.Process().children(recursive=True):
        with contextlib.suppress(psutil.Error):
            if "submitit.core._submit" in " ".join(proc.cmdline()):
                tasks.append(proc)
    return sorted(tasks, key=lambda p: p.pid)


def _parent(proc) -> int | None:
    import psutil

    try:
        return proc.ppid()
    except psutil.Error:  # gone meanwhile
        return None


def _handles_sigusr2(pid: int) -> bool:
    """Whether the process catches SIGUSR2: submitit installs its pre-emption handler
    once the job's pickle is loaded, right before its rows run."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    caught = int(next(line.split()[1] for line in status.splitlines()
                      if line.startswith("SigCgt:")), 16)
    return bool(caught >> (signal.SIGUSR2 - 1) & 1)


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="reads /proc")
def test_submitit_job_array_killed_and_preempted_gives_every_row_once(
        design, loky_rows, tmp_path, monkeypatch):
    """``study.executor=submitit study.submitit_cluster=local``: a job array of two jobs
    of 8 rows. The first job seen running its rows is killed (SIGKILL: the client
    submits its batch again), the next one pre-empted (SIGUSR2, as SLURM signals before a
    pre-emption or the time limit: submitit requeues it). The rows equal the loky run's,
    each written once; the jobs' files are in study.submitit_folder, not the store."""
    pytest.importorskip("submitit", reason="needs the 'slurm' extra (in dev)")
    for var, value in {**THREAD_ENV, **SLOW}.items():
        monkeypatch.setenv(var, value)  # the jobs' environment (submitit copies it)
    store, jobs = tmp_path / "store", tmp_path / "jobs"
    interfered: dict[str, int] = {}

    def kill_one_preempt_other() -> None:
        """SIGKILL to the first job seen running its rows, SIGUSR2 to the next one (the
        other job of the array, or the killed one's resubmission: there is always one),
        then wait for the pre-empted one's requeue (a new task of the same job)."""
        deadline = time.monotonic() + 120

        def next_running(exclude: set[int]):
            while time.monotonic() < deadline:
                for task in _job_tasks():
                    if task.pid not in exclude and _handles_sigusr2(task.pid):
                        return task
                time.sleep(0.02)
            return None

        killed = next_running(set())
        if killed is None:
            return
        os.kill(killed.pid, signal.SIGKILL)
        interfered["killed"] = killed.pid
        preempted = next_running({killed.pid})
        if preempted is None:
            return
        controller = _parent(preempted)  # submitit's local job controller
        os.kill(preempted.pid, signal.SIGUSR2)
        interfered["preempted"] = preempted.pid
        while time.monotonic() < deadline:  # requeued: a new task, same job
            again = [t for t in _job_tasks()
                     if t.pid != preempted.pid and _parent(t) == controller]
            if again:
                interfered["requeued"] = again[0].pid
                return
            time.sleep(0.02)

    import threading

    watcher = threading.Thread(target=kill_one_preempt_other, daemon=True)
    watcher.start()
    writes = Writes()
    writes.install(monkeypatch)
    with pytest.warns(RuntimeWarning, match="ended without a result"):
        rows = _run_in_process(design, store, "study.executor=submitit",
                               "study.submitit_cluster=local", f"study.submitit_folder={jobs}",
                               "study.rows_per_job=8")
    watcher.join(timeout=5)
    assert set(interfered) == {"killed", "preempted", "requeued"}, interfered
    assert sorted(writes.indices) == list(range(ROWS)), writes.indices
    _assert_same_rows(rows, loky_rows)
    logs = "".join(p.read_text(errors="replace") for p in jobs.rglob("*.err"))
    assert "this job is preempted" in logs, logs[-3000:]
    assert not any(p.name.endswith(".pkl") for p in store.rglob("*"))


# --- bad input -------------------------------------------------------------------------
@pytest.mark.parametrize("override, named", [
    ("study.executor=slurm", "study.executor"),
    ("study.submitit_cluster=pbs", "study.submitit_cluster"),
    ("study.timeout_min=0", "study.timeout_min"),
    ("study.rows_per_job=-1", "study.rows_per_job"),
    ("study.slurm_partition=gpu", "study.slurm_partition has no effect with "
                                  "study.executor=loky"),
])
def test_executor_keys_are_checked_before_any_run(design, override, named):
    """A wrong executor key is one line naming it and what is allowed, before any run
    (what ``python -m hammerstudy`` prints with exit code 2)."""
    from hammerstudy.app.errors import one_line
    from hammerstudy.app.precheck import precheck

    with pytest.raises(ValueError) as caught:
        precheck(["study=sobol", f"study.design={design}", "study.n=4", override])
    line = one_line(caught.value)
    assert named in line and "\n" not in line, line


def test_the_submitit_folder_may_not_be_inside_the_store(tmp_path):
    """Jobs write their results into study.submitit_folder: never into the store."""
    from types import SimpleNamespace

    from hammerstudy.study.session import StudySession

    settings = SimpleNamespace(executor="submitit", submitit_folder=str(tmp_path / "st"),
                               submitit_cluster="local", slurm_partition="",
                               timeout_min=60, rows_per_job=0, store_dir=str(tmp_path))
    session = StudySession.open(settings, "st", group_choices={})
    with pytest.raises(ValueError, match="study.submitit_folder .* is inside the study store"):
        session.submitit_options()
    ok = SimpleNamespace(**{**vars(settings), "submitit_folder": str(tmp_path / "jobs")})
    assert StudySession.open(ok, "st", group_choices={}).submitit_options().folder == str(
        tmp_path / "jobs" / "st")
