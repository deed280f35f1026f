"""The design runner's executors give the same results: loky (default), dask (a
loopback ``LocalCluster``, or a scheduler address) and, for sweeps, Hydra's submitit
launcher (the local one here; ``submitit_slurm`` on a cluster).

The dask and submitit tests need the ``dask`` and ``slurm`` extras (both in ``dev``)
and are skipped without them.
"""

from __future__ import annotations

import functools
import math
import os
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from hammerstudy.study.design import Factor, sobol_design
from hammerstudy.study.runner import _THREAD_VARS, run_design
from hammerstudy.study.sensitivity import ishigami_evaluate

REPO = Path(__file__).resolve().parents[1]
ISHIGAMI_FACTORS = [Factor(f"x{i}", -math.pi, math.pi) for i in (1, 2, 3)]
#: Record fields that legitimately differ between two runs of the same row.
VOLATILE = ("wall_time_s", "finished_at")


# --- module-level (picklable) evaluate functions ---------------------------------------
def _fails_on_three(index: int, row: dict) -> dict:
    if index == 3:
        raise RuntimeError("boom at row three")
    return {"y": row["x1"] * 2.0}


def _dies_on_two(index: int, row: dict) -> dict:
    if index == 2:
        os._exit(3)  # a segfault/OOM stand-in: the worker process vanishes
    return {"y": 1.0}


def _worker_env(index: int, row: dict) -> dict:
    return {"pid": os.getpid(), **{var: os.environ.get(var) for var in _THREAD_VARS}}


# --- helpers ---------------------------------------------------------------------------
def _distributed():
    return pytest.importorskip("distributed", reason="needs the 'dask' extra")


def _frame(records: list[dict]) -> pd.DataFrame:
    frame = pd.DataFrame(records)
    return frame.drop(columns=[c for c in VOLATILE if c in frame.columns]).reset_index(drop=True)


def _ishigami_rows(n: int = 16) -> list[dict]:
    return sobol_design(ISHIGAMI_FACTORS, n, seed=20240601, calc_second_order=True)[2]


# --- dask --------------------------------------------------------------------------------
@pytest.mark.slow
def test_ishigami_on_dask_local_cluster_matches_loky():
    _distributed()
    rows = _ishigami_rows()
    loky = run_design(rows, ishigami_evaluate, n_jobs=2, batch_size=8, progress=False)
    streamed: list[dict] = []
    dask = run_design(
        rows,
        ishigami_evaluate,
        n_jobs=2,
        batch_size=8,
        progress=False,
        backend="dask",
        on_result=streamed.extend,
    )
    assert dask == loky  # bit-identical, same order (sorted by sample_index)
    assert [r["sample_index"] for r in dask] == list(range(len(rows)))
    assert sorted(r["sample_index"] for r in streamed) == list(range(len(rows)))


@pytest.mark.slow
def test_dask_scheduler_address_matches_loky():
    distributed = _distributed()
    rows = _ishigami_rows(8)
    loky = run_design(rows, ishigami_evaluate, progress=False)
    with distributed.LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
    ) as cluster:
        dask = run_design(
            rows,
            ishigami_evaluate,
            progress=False,
            backend="dask",
            dask_address=cluster.scheduler_address,
        )
    assert dask == loky


@pytest.mark.slow
def test_dask_workers_limit_blas_threads_and_leave_parent_env_alone():
    _distributed()
    before = {var: os.environ.get(var) for var in _THREAD_VARS}
    records = run_design(
        [{}] * 4, _worker_env, n_jobs=2, batch_size=1, progress=False, backend="dask"
    )
    for var in _THREAD_VARS:
        assert {r[var] for r in records} == {"1"}, var
    assert os.getpid() not in {r["pid"] for r in records}
    assert {var: os.environ.get(var) for var in _THREAD_VARS} == before


@pytest.mark.slow
def test_dask_failure_isolated_like_loky():
    _distributed()
    rows = _ishigami_rows(2)[:6]
    loky = run_design(rows, _fails_on_three, batch_size=2, progress=False)
    dask = run_design(rows, _fails_on_three, batch_size=2, progress=False, backend="dask")
    assert dask == loky
    assert dask[3]["status"] == "failed" and dask[3]["kind"] == "RuntimeError"
    assert all(r["status"] == "ok" for i, r in enumerate(dask) if i != 3)


@pytest.mark.slow
def test_dask_lost_worker_fails_its_batch_only():
    _distributed()
    import dask

    streamed: list[dict] = []
    # no retries on other workers (each costs a worker restart): the first death ends it
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        with pytest.warns(RuntimeWarning, match="dask worker died"):
            records = run_design(
                [{}] * 6,
                _dies_on_two,
                n_jobs=2,
                batch_size=1,
                progress=False,
                backend="dask",
                on_result=streamed.extend,
            )
    assert [r["sample_index"] for r in records] == list(range(6))
    assert records[2]["status"] == "failed" and records[2]["kind"] == "WorkerCrash"
    # without retries a batch queued on the dying worker behind row 2 may fail with it
    # (with the default 3 retries it is rerun elsewhere); all other rows finish
    failed = [r for r in records if r["status"] == "failed"]
    assert {r["kind"] for r in failed} == {"WorkerCrash"} and len(failed) <= 2, failed
    assert sum(r["status"] == "ok" and r["y"] == 1.0 for r in records) >= 4
    assert sorted(r["sample_index"] for r in streamed) == list(range(6))


def test_dask_missing_gives_install_hint(monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed fails
    with pytest.raises(ImportError, match=r"pip install -e '\.\[dask\]'"):
        run_design([{}], _worker_env, progress=False, backend="dask")


def test_dask_address_needs_dask_backend():
    with pytest.raises(ValueError, match="dask_address"):
        run_design([{}], _worker_env, progress=False, dask_address="tcp://127.0.0.1:8786")


@pytest.mark.slow
def test_model_design_on_dask_matches_loky():
    _distributed()
    from hammerstudy.app.build import default_case
    from hammerstudy.study.execute import evaluate_row

    factors = [
        Factor("tool.orifice_diameter_m", 0.0036, 0.0044),
        Factor("tool.mass_striker_kg", 0.19, 0.21),
    ]
    _, _, rows = sobol_design(factors, 2, seed=7, calc_second_order=False)
    base = ("sim.duration_s=0.5", "sim.measure_s=0.2")
    evaluate = functools.partial(
        evaluate_row,
        base_case=default_case(list(base)),
        base_overrides=base,
        study_id="exec-test",
        group_choices={},
    )
    loky = run_design(rows, evaluate, n_jobs=2, progress=False)
    dask = run_design(rows, evaluate, n_jobs=2, progress=False, backend="dask")
    assert all(r["status"] != "failed" for r in loky), [r.get("error") for r in loky]
    assert "handle_acc_hw_rms_m_s2" in loky[0]
    pd.testing.assert_frame_equal(_frame(dask), _frame(loky), check_exact=True)


# --- Hydra's submitit launcher -------------------------------------------------------------
def _sweep(sweep_dir: Path, *launcher: str) -> pd.DataFrame:
    env = {**os.environ, **{var: "1" for var in _THREAD_VARS}}  # same BLAS in both sweeps
    cmd = [
        sys.executable,
        "-m",
        "hammerstudy",
        "-m",
        *launcher,
        "sim.duration_s=0.5",
        "sim.measure_s=0.2",
        "tool.speed_bpm=1830,2600",
        f"hydra.sweep.dir={sweep_dir}",
    ]
    proc = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-3000:]
    results = sweep_dir / "results.parquet"
    assert results.is_file(), f"no {results}: {proc.stderr[-3000:]}"
    frame = pd.read_parquet(results)
    return frame.sort_values("cfg.tool.speed_bpm").reset_index(drop=True)


@pytest.mark.slow
def test_submitit_local_sweep_matches_basic_launcher(tmp_path):
    pytest.importorskip("hydra_plugins.hydra_submitit_launcher", reason="needs the 'slurm' extra")
    from hammerstudy.sim.catalogue import METRICS as KNOWN_METRICS

    submitit = _sweep(
        tmp_path / "submitit",
        "hydra/launcher=submitit_local",
        "hydra.launcher.timeout_min=5",
        "hydra.launcher.cpus_per_task=1",
    )
    basic = _sweep(tmp_path / "basic")
    assert list(submitit["cfg.tool.speed_bpm"]) == [1830.0, 2600.0]
    assert (tmp_path / "submitit" / ".submitit").is_dir()  # the jobs did go through submitit
    assert (submitit["status"] != "failed").all(), list(submitit["error"])
    metrics = [m for m in KNOWN_METRICS if m in basic.columns]
    assert "handle_acc_hw_rms_m_s2" in metrics
    columns = ["cfg.tool.speed_bpm", "status", "regime", "run_id", *metrics]
    pd.testing.assert_frame_equal(submitit[columns], basic[columns], check_exact=True)
