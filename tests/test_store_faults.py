"""A damaged or unwritable store is one line and exit code 2, never a traceback; a
write that fails mid-study ends like an interrupt: what is stored stays valid, and the
line says how to resume.

The faults are real where this machine allows it (a file where a directory belongs, a
file-size limit set with ``setrlimit`` in the study's process). Tests run as root here,
so permissions cannot be taken away by ``chmod``: the "parts/ made unwritable" case is a
:class:`PermissionError` raised by the store's own write, through the same session the
three study kinds use.
"""

from __future__ import annotations

import os
import resource
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import pandas as pd
import pytest
from conftest import run_main

from hammerstudy.study.session import StoreWriteFailed, StudyInterrupted, StudySession
from hammerstudy.study.store import RunStore

ROOT = Path(__file__).resolve().parents[1]


def _command(design: Path, store: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "hammerstudy", "study=sobol", f"study.design={design}",
            "study.n=8", "study.name=s", f"study.store_dir={store}", "study.progress=false",
            f"hydra.run.dir={store.parent}/run", *extra]


def _run(design, store, *extra, limit_bytes: int | None = None):
    def limit() -> None:  # in the child, before it starts: a real EFBIG on a big write
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit_bytes, limit_bytes))

    return subprocess.run(_command(design, store, *extra), cwd=ROOT, capture_output=True,
                          text=True, timeout=300, preexec_fn=limit if limit_bytes else None)


def _one_line_error(done, *words: str) -> str:
    assert done.returncode == 2, (done.returncode, done.stderr[-2000:])
    lines = [line for line in done.stderr.splitlines() if line.strip()]
    errors = [line for line in lines if line.startswith("hammerstudy: error:")]
    assert len(errors) == 1, done.stderr[-2000:]
    assert "Traceback" not in done.stderr
    for word in words:
        assert word in errors[0], errors[0]
    return errors[0]


@pytest.mark.parametrize("damage", ["study-dir-is-a-file", "parts-is-a-file",
                                    "results-is-a-directory"])
def test_a_damaged_store_is_one_line_before_any_run(short_design, tmp_path, damage):
    store = tmp_path / "store"
    store.mkdir()
    if damage == "study-dir-is-a-file":
        (store / "s").write_text("not a directory")
        culprit = store / "s"
    elif damage == "parts-is-a-file":
        (store / "s").mkdir()
        (store / "s" / "parts").write_text("not a directory")
        culprit = store / "s" / "parts"
    else:
        (store / "s" / "results.parquet").mkdir(parents=True)
        culprit = store / "s" / "results.parquet"
    # refused before any run: the app's main in this process (the real exit code of a
    # child is checked by the file-size case below)
    done = run_main("hammerstudy", _command(short_design, store)[3:])
    line = _one_line_error(done, str(culprit), "is not a")
    assert "study.store_dir" in line
    if damage != "study-dir-is-a-file":  # nothing ran, so nothing was stored
        parts = store / "s" / "parts"
        assert not parts.is_dir() or not list(parts.glob("*.parquet"))


@pytest.mark.slow
def test_a_file_size_limit_mid_study_keeps_the_rows_and_says_how_to_resume(
        shared_short_design, short_sobol_store, tmp_path):
    """``ulimit -f`` just below the size of the collected results of a clean run (the
    parts of a few rows fit, the merged file does not): one line with "File too large"
    and "resume", exit 2, the parts that were written readable; without the limit the
    same command resumes without re-running a row and collects all 32."""
    short_design = shared_short_design  # the design of the clean study
    results_bytes = (short_sobol_store / "s" / "results.parquet").stat().st_size
    store = tmp_path / "store"
    done = _run(short_design, store, limit_bytes=results_bytes - 1500)
    line = _one_line_error(done, "File too large", "run the same command to resume")
    assert str(store / "s") in line
    parts = sorted((store / "s" / "parts").glob("*.parquet"))
    assert parts, "the parts written before the failure must stay"
    stored = pd.concat([pd.read_parquet(p) for p in parts])
    assert not list((store / "s").glob(".results-*.tmp")), "no temporary file is left"
    assert len(stored) == 32
    again = _run(short_design, store)
    assert again.returncode == 0, again.stderr[-2000:]
    assert "resuming, 32 of 32 runs already stored" in again.stdout + again.stderr
    frame = pd.read_parquet(store / "s" / "results.parquet")
    assert sorted(frame["sample_index"]) == list(range(32))


def _settings(store: Path) -> SimpleNamespace:
    """What a session reads of :class:`StudySettings`, with the in-process executor
    (not a study setting) so that the store's write can be patched."""
    return SimpleNamespace(n_jobs=1, executor="sequential", progress=False,
                           dask_address="", store_dir=str(store))


def _evaluate(index: int, row: dict) -> dict:
    return {"run_id": f"r{index}", "study_id": "s", "status": "ok", "x": row["x"]}


def test_a_write_failure_mid_run_ends_like_an_interrupt(tmp_path, monkeypatch):
    """``parts/`` made unwritable after the first batch: StoreWriteFailed names the
    store, the reason and the count stored, and the first part is intact."""
    session = StudySession.open(_settings(tmp_path), "s", group_choices={})
    written = []
    real = RunStore.write_part

    def write_part(self, records):
        if written:
            raise PermissionError(13, "Permission denied", str(self.parts_dir))
        written.append(len(records))
        return real(self, records)

    monkeypatch.setattr(RunStore, "write_part", write_part)
    rows = [{"x": float(i)} for i in range(6)]
    with pytest.raises(StoreWriteFailed) as caught:
        with session.guard(total=6, stored=lambda: len(session.frame())):
            session.run(rows, _evaluate, sample_indices=range(6), overrides_of=lambda i: [])
    text = str(caught.value)
    assert "Permission denied" in text and str(tmp_path / "s") in text
    assert f"{written[0]} of 6 runs stored" in text and "resume" in text
    assert len(session.frame()) == written[0] < 6


def test_an_interrupt_inside_the_guard_counts_what_is_stored(tmp_path):
    session = StudySession.open(_settings(tmp_path), "s", group_choices={})
    with pytest.raises(StudyInterrupted) as caught:
        with session.guard(total=9, stored=lambda: 4, unit="trials"):
            raise KeyboardInterrupt
    assert caught.value.line() == (f"interrupted (Ctrl-C): 4 of 9 trials stored in "
                                   f"{tmp_path / 's'}; run the same command to resume")


def test_an_oserror_that_is_not_the_stores_is_not_reported_as_one(tmp_path):
    """Only the store's own writes become StoreWriteFailed."""
    session = StudySession.open(_settings(tmp_path), "s", group_choices={})
    with pytest.raises(FileNotFoundError):
        with session.guard(total=1, stored=lambda: 0):
            raise FileNotFoundError(os.strerror(2))
