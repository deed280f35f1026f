"""The live dashboard without a browser: its HTTP answers, what it serves and refuses,
that it writes nothing, how it reads a store that grows or is damaged, and the progress
and plan of a study (:mod:`hammerstudy.app.dashboard`, :mod:`hammerstudy.study.watch`,
:mod:`hammerstudy.report.live`). The pages in a real browser: test_dashboard_browser.py."""

from __future__ import annotations

import http.client
import json
import os
import threading
import time
from pathlib import Path
from types import SimpleNamespace

import pandas as pd
import pytest

from hammerstudy.app import dashboard
from hammerstudy.kinds import planned_rows
from hammerstudy.report.live import rows_page
from hammerstudy.study import watch
from hammerstudy.study.store import RunStore, record_failure, record_from_result
from hammerstudy.study.watch import (
    FINISHED,
    QUIET_S,
    RUNNING,
    STOPPED,
    LiveStore,
    study_plan,
    study_progress,
)

SENTINEL = "outside-the-outputs-7f3a"

CONFIG_YAML = """\
tool: {speed_bpm: 1830.0}
study: {kind: sobol, design: design_sensitivity, name: '', 'n': 4, second_order: false,
        levels: 3, trajectories: 16, seed: 1, n_jobs: 2, num_resamples: 100,
        conf_level: 0.95, impute: none, store_dir: outputs/studies, progress: false,
        executor: loky, dask_address: '', trials: 0, optuna_storage: ''}
"""


def _result(speed: float, a_hw: float, regime: str = "working", orbit: str = "periodic"):
    """A stand-in for a SimulationResult: what record_from_result reads."""
    config = {"tool": {"speed_bpm": speed, "mass_striker_kg": 0.2 + speed * 1e-6},
              "hav": {"kind": "none"}}
    return SimpleNamespace(info={"config": config}, regime=regime, orbit=orbit,
                           wall_time_s=0.1, stats={},
                           metrics={"handle_acc_hw_rms_m_s2": a_hw, "a8_m_s2": a_hw * 0.7})


def _records(study_id: str, start: int, count: int, extra=None) -> list[dict]:
    out = []
    for i in range(start, start + count):
        regime = "sealed" if i % 4 == 3 else "working"
        out.append(record_from_result(_result(1300.0 + 10 * i, 5.0 + i, regime),
                                      study_id=study_id, sample_index=i,
                                      overrides=[f"tool.speed_bpm={1300 + 10 * i}"],
                                      extra=extra))
    return out


def _store(root: Path, study_id: str = "s", parts: int = 2, per_part: int = 5,
           config_yaml: str | None = None) -> Path:
    store = RunStore(root, config_yaml=config_yaml)
    for k in range(parts):
        store.write_part(_records(study_id, k * per_part, per_part))
    return root


@pytest.fixture()
def tree(tmp_path):
    """outputs/ with one study store, a store outside it reached by a symbolic link, and
    a file outside it."""
    outputs = tmp_path / "outputs"
    _store(outputs / "studies" / "s")
    outside = tmp_path / "outside"
    _store(outside / "x", study_id=SENTINEL)
    (tmp_path / "secret.txt").write_text(SENTINEL)
    (outputs / "studies" / "link-out").symlink_to(outside / "x", target_is_directory=True)
    (outputs / "studies" / "file-link").symlink_to(tmp_path / "secret.txt")
    return SimpleNamespace(root=tmp_path, outputs=outputs, outside=outside)


@pytest.fixture()
def server(tree):
    srv = dashboard.make_server(tree.outputs, port=0)
    thread = threading.Thread(target=srv.serve_forever, kwargs={"poll_interval": 0.1},
                              daemon=True)
    thread.start()
    yield srv
    srv.shutdown()
    srv.server_close()


def _get(srv, path: str, method: str = "GET") -> tuple[int, bytes]:
    """A raw request: the path goes out exactly as written (no client normalisation)."""
    host, port = srv.server_address[:2]
    conn = http.client.HTTPConnection(host, port, timeout=30)
    conn.putrequest(method, path, skip_accept_encoding=True)
    conn.endheaders()
    response = conn.getresponse()
    body = response.read()
    conn.close()
    return response.status, body


def test_default_bind_is_loopback_only(tree):
    srv = dashboard.make_server(tree.outputs, port=0)
    try:
        assert srv.server_address[0] == "127.0.0.1"
    finally:
        srv.server_close()
    assert dashboard._parser().parse_args([]).host == "127.0.0.1"


def test_the_command_line_serves_on_loopback_and_refuses_bad_input(tree, capsys):
    assert dashboard.main([str(tree.root / "missing")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("hammerstudy dashboard: error: ") and "missing" in err
    assert "\n" not in err
    assert dashboard.main([str(tree.outputs), "--port", "70000"]) == 2
    assert "--port 70000" in capsys.readouterr().err


def test_the_pages_and_the_api_answer(server):
    status, body = _get(server, "/")
    assert status == 200 and b"hammerstudy" in body
    for path in ("/static/app.js", "/static/app.css", "/static/plotly.min.js"):
        assert _get(server, path)[0] == 200, path
    status, body = _get(server, "/api/stores")
    stores = json.loads(body)["stores"]
    assert [s["path"] for s in stores] == ["studies/s"]
    assert stores[0]["stored"] == 10
    status, body = _get(server, "/api/rows?store=studies/s&sort=handle_acc_hw_rms_m_s2&desc=1")
    rows = json.loads(body)["rows"]
    assert status == 200 and rows[0]["handle_acc_hw_rms_m_s2"] == 14.0
    run_id = rows[0]["run_id"]
    status, body = _get(server, f"/api/run?store=studies/s&run={run_id}")
    page = json.loads(body)
    a_hw = next(m for m in page["metrics"] if m["metric"] == "handle_acc_hw_rms_m_s2")
    assert status == 200 and a_hw["value"] == 14.0 and a_hw["text"] == "14"
    other = rows[1]["run_id"]
    status, body = _get(server, f"/api/diff?a_store=studies/s&a={run_id}&b_store=studies/s"
                                f"&b={other}")
    keys = [c["key"] for c in json.loads(body)["config"]]
    assert status == 200 and "tool.speed_bpm" in keys


@pytest.mark.parametrize("path", [
    "/api/overview?store=../outside/x",
    "/api/overview?store=studies/../../outside/x",
    "/api/overview?store=studies/s/../../../outside/x",
    "/api/overview?store=studies/link-out",
    "/api/overview?store=studies/file-link",
    "/api/rows?store=studies/link-out",
    "/api/analysis?store=%2E%2E/outside/x",
    "/api/overview?store={outside}",
    "/api/overview?store={outside}/x",
    "/api/overview?store=/etc",
    "/api/run?store=studies/link-out&run=0",
    "/api/diff?a_store=studies/s&a=x&b_store=../outside/x&b=y",
    "/static/../../secret.txt",
    "/static/%2e%2e/%2e%2e/secret.txt",
    "/../secret.txt",
    "/%2e%2e/secret.txt",
    "//etc/passwd",
    "/studies/s/results.parquet",
    "/studies/link-out/parts",
    "/api/overview",
    "/api/overview?store=",
    "/api/overview?store=.",
])
def test_path_traversal_is_404_and_reads_nothing(server, tree, monkeypatch, path):
    read: list[str] = []
    real = watch.read_parquet_file

    def spy(p, *args):
        read.append(os.path.realpath(p))
        return real(p, *args)

    monkeypatch.setattr(watch, "read_parquet_file", spy)
    status, body = _get(server, path.format(outside=tree.outside))
    assert status == 404
    assert SENTINEL.encode() not in body
    inside = os.path.realpath(tree.outputs) + os.sep
    assert all(p.startswith(inside) for p in read), read


@pytest.mark.parametrize("name, safe", [
    ("studies/s", True), (".", True), ("s", True), ("..", False), ("studies/../x", False),
    ("studies/./s", False), ("/etc", False), ("studies//s", False), ("studies\\s", False),
    ("", False), ("a\x00b", False), ("studies/s/", False)])
def test_a_store_name_is_a_plain_relative_path(name, safe):
    # the first of two guards: a name must also be among the stores found
    assert dashboard.safe_store_name(name) is safe


def test_only_get_and_head_are_answered(server):
    for method in ("POST", "PUT", "DELETE", "PATCH"):
        assert _get(server, "/api/stores", method)[0] == 405
    assert _get(server, "/api/stores", "HEAD")[0] == 200


def _tree_state(root: Path) -> dict[str, tuple]:
    out = {}
    for here, dirs, files in os.walk(root):
        for name in dirs + files:
            path = Path(here) / name
            stat = path.lstat()
            out[str(path)] = (stat.st_size, stat.st_mtime_ns)
    return out


def test_the_dashboard_writes_nothing_into_the_outputs(server, tree):
    before = _tree_state(tree.outputs)
    store = RunStore(tree.outputs / "studies" / "s")
    run_id = store.read()["run_id"].iloc[0]
    for path in ("/", "/api/stores", "/api/overview?store=studies/s",
                 "/api/analysis?store=studies/s", "/api/rows?store=studies/s&sort=regime",
                 f"/api/run?store=studies/s&run={run_id}"):
        assert _get(server, path)[0] == 200, path
    assert _tree_state(tree.outputs) == before


def test_a_damaged_part_is_a_line_not_a_failure(server, tree):
    parts = tree.outputs / "studies" / "s" / "parts"
    (parts / "part-99990101T000000000000-1-deadbeef.parquet").write_bytes(b"PAR1 not parquet")
    status, body = _get(server, "/api/overview?store=studies/s")
    overview = json.loads(body)
    assert status == 200
    assert overview["stored"] == 10  # the rows of the readable parts
    assert len(overview["problems"]) == 1
    assert overview["problems"][0].startswith("parts/part-99990101T000000000000-1-deadbeef"
                                              ".parquet: not a readable Parquet file")
    assert _get(server, "/api/analysis?store=studies/s")[0] == 200
    assert _get(server, "/api/rows?store=studies/s")[0] == 200
    assert json.loads(_get(server, "/api/stores")[1])["stores"][0]["problems"]


# --------------------------------------------------------------------------- watch


def test_a_live_store_reads_what_is_new_and_survives_a_collect(tmp_path, monkeypatch):
    root = _store(tmp_path / "s", parts=2)
    live = LiveStore(root)
    assert live.snapshot().table.num_rows == 10
    read: list[str] = []
    real = watch.read_parquet_file
    monkeypatch.setattr(watch, "read_parquet_file",
                        lambda p, *a: read.append(Path(p).name) or real(p, *a))
    assert live.snapshot().table.num_rows == 10 and read == []  # nothing new: nothing read
    RunStore(root).write_part(_records("s", 10, 5))
    assert live.snapshot().table.num_rows == 15 and len(read) == 1  # only the new part
    RunStore(root).collect()  # the parts merged into results.parquet and removed
    snapshot = live.snapshot()
    assert snapshot.table.num_rows == 15 and snapshot.files == 1
    # a retried run is one row, as RunStore.read has it
    RunStore(root).write_part(_records("s", 0, 1))
    assert live.snapshot().table.num_rows == 15
    assert live.snapshot().frame.equals(live.snapshot().frame)


def _snapshot(root: Path, config_yaml: str | None = CONFIG_YAML):
    return LiveStore(_store(root, parts=2, config_yaml=config_yaml)).snapshot()


def test_the_plan_of_a_sobol_study_is_its_design_size(tmp_path):
    snapshot = _snapshot(tmp_path / "s")
    plan = study_plan(snapshot.config, planned_rows)
    assert plan.kind == "sobol" and len(plan.factors) == 9
    assert plan.planned == 4 * (9 + 2) and plan.block == 11  # N (k + 2), Saltelli
    assert plan.description.startswith("Design parameters of Chapter 4")
    missing = study_plan({"study": {"kind": "sobol", "design": "no_such_study_file"}},
                         planned_rows)
    assert missing.planned is None and "no_such_study_file" in missing.note
    assert study_plan({}).kind == "" and study_plan({}).planned is None


def test_the_plan_of_a_comparison_is_its_samples_times_its_variants():
    """glove_push at study.n=16: 16 samples under each of its 2 variants, in blocks of
    one sample (its variants); its variants read, in the study file's order, with the
    kinds' parsers (without them the file's own field is refused: no plan)."""
    from hammerstudy.kinds import registered

    parsers = {f: parse for k in registered() for f, parse in k.parsers.items()}
    import yaml

    sobol = yaml.safe_load(CONFIG_YAML)["study"]
    config = {"study": {**sobol, "kind": "compare", "design": "glove_push", "n": 16}}
    plan = study_plan(config, planned_rows, parsers)
    assert (plan.kind, plan.planned, plan.block) == ("compare", 32, 2)
    assert [v.name for v in plan.study_file.own["variants"]] == ["bare hand",
                                                                 "air-bladder glove"]
    assert study_plan(config, planned_rows).planned is None


@pytest.mark.parametrize("age, planned, state", [
    (QUIET_S - 5, 44, RUNNING), (QUIET_S + 5, 44, STOPPED), (QUIET_S + 5, None, FINISHED),
    (QUIET_S - 5, 10, FINISHED), (QUIET_S - 5, None, RUNNING)])
def test_a_study_is_running_until_its_rows_stop_coming(tmp_path, age, planned, state):
    snapshot = _snapshot(tmp_path / "s")
    snapshot.gaps = [1.0]  # typical gap of 1 s: the quiet time is QUIET_S
    now = snapshot.newest_write + age
    progress = study_progress(snapshot, planned, now=now)
    assert progress.state == state
    assert progress.stored == 10 and progress.failed == 0
    if state == RUNNING and planned:
        assert progress.eta_s == pytest.approx((planned - 10) / progress.rate_per_s)
    else:
        assert progress.eta_s is None


def test_the_rate_is_over_the_last_rows(tmp_path):
    snapshot = _snapshot(tmp_path / "s")
    frame = snapshot.frame
    start = pd.Timestamp("2026-01-01", tz="UTC")
    frame["finished_at"] = [start + pd.Timedelta(seconds=2 * i) for i in range(len(frame))]
    progress = study_progress(snapshot, 20, now=snapshot.newest_write)
    assert progress.rate_per_s == pytest.approx(0.5)  # 9 gaps of 2 s
    assert progress.eta_s == pytest.approx(10 / 0.5)
    assert progress.started == (start - pd.Timedelta(seconds=0.1)).to_pydatetime()


def test_the_rows_table_filters_sorts_and_pages(tmp_path):
    root = _store(tmp_path / "s", parts=3, per_part=20)
    RunStore(root).write_part([record_failure({"tool": {"speed_bpm": 9.0}}, study_id="s",
                                              sample_index=60, error="boom")])
    snapshot = LiveStore(root).snapshot()
    plan = study_plan(snapshot.config, planned_rows)
    page = rows_page(snapshot, plan, sort="handle_acc_hw_rms_m_s2", descending=True, page=0,
                     size=25)
    assert page["of"] == 61 and page["pages"] == 3
    values = [r["handle_acc_hw_rms_m_s2"] for r in page["rows"]]
    assert values == sorted(values, reverse=True) and values[0] == 5.0 + 59
    assert rows_page(snapshot, plan, filters={"regime": "sealed"})["total"] == 15
    assert rows_page(snapshot, plan, filters={"status": "failed"})["total"] == 1
    assert rows_page(snapshot, plan, filters={"regime": "failed"})["total"] == 1
    assert rows_page(snapshot, plan, sort="no such column; drop")["sort"] is None
    assert rows_page(snapshot, plan, page=99, size=25)["page"] == 2


def test_borderline_rows_are_counted_when_the_column_exists(tmp_path):
    from hammerstudy.report.live import overview

    store = RunStore(tmp_path / "s")
    records = []
    for i in range(6):  # the orbit check's flag and its evidence in words
        result = _result(1300.0 + i, 5.0)
        result.orbit_borderline = i % 3 == 0
        result.orbit_evidence = "residual 2e-3 near the tolerance" if i % 3 == 0 else ""
        records.append(record_from_result(result, study_id="s", sample_index=i))
    store.write_part(records)
    snapshot = LiveStore(store.root).snapshot()
    plan = study_plan(snapshot.config, planned_rows)
    progress = study_progress(snapshot, None, now=time.time())
    shown = overview("s", "study", snapshot, plan, progress)
    assert shown["borderline"]["rows"] == 2
    # a store written before the orbit check had the columns
    old = _snapshot(tmp_path / "t")
    old.table = old.table.drop_columns([c for c in ("orbit_borderline", "orbit_evidence")
                                        if c in old.table.column_names])
    old._frame = None
    assert overview("s", "study", old, plan, progress)["borderline"] is None


TWO_FACTORS = """\
description: two factors
outputs: [handle_acc_hw_rms_m_s2]
factors:
  tool.speed_bpm: [1300.0, 2600.0]
  tool.mass_striker_kg: [0.19, 0.21]
"""


def test_the_study_page_reads_few_columns_and_a_run_page_all(tmp_path):
    design = tmp_path / "two.yaml"
    design.write_text(TWO_FACTORS)
    config = CONFIG_YAML.replace("design: design_sensitivity", f"design: {design}")
    _store(tmp_path / "outputs" / "s", config_yaml=config)
    board = dashboard.Dashboard(tmp_path / "outputs")
    overview = board.overview("s")
    assert overview["planned"] == 4 * (2 + 2)
    frame = board._entries["s"].live.snapshot().frame
    assert "cfg.tool.speed_bpm" in frame.columns and "cfg.hav.kind" not in frame.columns
    run_id = frame["run_id"].iloc[3]
    page = board.run("s", run_id)
    shown = {row[0] for section in page["config"] for row in section["rows"]}
    assert {"speed_bpm", "mass_striker_kg", "kind"} <= shown  # cfg.hav.kind: read whole
    assert page["run_id"] == run_id


def test_exceedance_is_per_variant_when_the_rows_carry_one(tmp_path):
    from hammerstudy.report.live import exceedance_panel

    records = []
    a8 = {"baseline": [1.0, 2.0, 3.0, 6.0], "gloved": [1.0, 1.5, 2.0, 2.6]}
    for k, (variant, values) in enumerate(a8.items()):
        for i, value in enumerate(values):  # the same sample indices in each variant
            records.append(record_from_result(_result(1300.0 + 10 * i + k, value),
                                              study_id="c", sample_index=i))
            records[-1].update(a8_m_s2=value, variant=variant)
    # the variant column as a plain text column of the rows
    import pyarrow as pa

    from hammerstudy.study.store import _records_table, _write_atomic, provenance_metadata

    variants = [r.pop("variant") for r in records]
    table = _records_table(records).append_column("variant", pa.array(variants))
    _write_atomic(table, tmp_path / "c" / "parts" / "part-1.parquet", provenance_metadata())
    snapshot = LiveStore(tmp_path / "c").snapshot()
    plan = study_plan({})
    panel = exceedance_panel(snapshot.frame, plan)
    got = {(e["variant"], e["threshold"]): (e["exceeding"], e["ran"]) for e in panel["events"]}
    # counted by hand from a8 above: > 2.5 and > 5 m/s²
    assert got == {("baseline", 2.5): (2, 4), ("baseline", 5.0): (1, 4),
                   ("gloved", 2.5): (1, 4), ("gloved", 5.0): (0, 4)}
    assert panel["by_variant"] is True
    rows = rows_page(snapshot, plan, filters={"variant": "gloved"})
    assert rows["total"] == 4 and "variant" in [c["column"] for c in rows["columns"]]


def test_a_comparison_shows_the_reports_paired_differences(tmp_path):
    """The comparison panel is the report's pair analysis of the rows stored so far:
    the paired mean difference of A(8) is the mean of the per-sample differences
    (computed here), and the exceedance counts are each variant's."""
    from hammerstudy.report.live import ANALYSES, comparison_panel

    a8 = {"bare hand": [3.0, 4.0, 5.5, 6.0], "glove": [2.5, 4.2, 5.0, 5.1]}
    records = []
    for k, (variant, values) in enumerate(a8.items()):
        for i, value in enumerate(values):
            records.append(record_from_result(_result(1300.0 + 10 * i + k, value),
                                              study_id="c", sample_index=i))
            records[-1].update(a8_m_s2=value, variant=variant)
    RunStore(tmp_path / "c").write_part(records)
    snapshot = LiveStore(tmp_path / "c").snapshot()
    plan = study_plan({})
    panel = comparison_panel(snapshot.frame, plan)
    (a8_row,) = [d for d in panel["differences"] if d["metric"] == "a8_m_s2"]
    assert (a8_row["reference"], a8_row["other"], a8_row["pairs"]) == ("bare hand", "glove", 4)
    expected = sum(g - b for g, b in zip(a8["glove"], a8["bare hand"], strict=True)) / 4
    assert a8_row["paired"]["estimate"] == pytest.approx(expected)
    assert a8_row["share_less"]["p"] == pytest.approx(3 / 4)
    limit = [e for e in panel["events"] if "> 5" in e["event"]][0]
    assert limit["paired"]["estimate"] == pytest.approx(1 / 4 - 2 / 4)
    assert comparison_panel in ANALYSES["compare"]
