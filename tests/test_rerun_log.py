"""rerun=save: a run's series written to .rrd and read back with rerun.chunk.RrdReader."""

from __future__ import annotations

import numpy as np
import pytest

rr = pytest.importorskip("rerun")
from rerun.chunk import RrdReader  # noqa: E402

import hammerstudy  # noqa: E402
from hammerstudy.report import rerun_log  # noqa: E402
from hammerstudy.report.rerun_log import ENTITY_MAP, PISTON_ENTITY, TIMELINE, log_series  # noqa: E402

EXPECTED = {
    "/accelerations/body", "/accelerations/striker", "/accelerations/bolt", "/accelerations/bit",
    "/pressure/upper_chamber", "/orifice/open_fraction",
    "/forces/striker_bolt", "/forces/bolt_bit", "/forces/bolt_body", "/forces/spring",
    "/forces/cutting", "/forces/hand_dynamic",
    "/positions/body", "/positions/striker", "/positions/bolt", "/positions/bit",
    "/positions/piston",
}


@pytest.fixture(scope="module")
def series():
    return hammerstudy.simulate(["sim.duration_s=0.5", "sim.measure_s=0.2"]).series


def read_rrd(path):
    """``{entity: (rows, t_min_ns, t_max_ns, values)}`` of the temporal Scalars data."""
    reader = RrdReader(path)
    out: dict[str, list] = {}
    for chunk in reader.stream():
        if chunk.is_static or TIMELINE not in chunk.timeline_names:
            continue
        batch = chunk.to_record_batch()
        t = batch.column(TIMELINE).cast("int64").to_numpy()
        v = np.concatenate(batch.column("Scalars:scalars").to_pylist())
        rows, t0, t1, vals = out.get(chunk.entity_path, (0, t.min(), t.max(), []))
        out[chunk.entity_path] = (rows + chunk.num_rows, min(t0, t.min()), max(t1, t.max()),
                                  [*vals, *zip(t, v, strict=True)])
    return {e: (n, t0, t1, np.array([x for _, x in sorted(vals)]))
            for e, (n, t0, t1, vals) in out.items()}


def test_saved_rrd_has_every_entity_with_all_rows(series, tmp_path):
    path = log_series(series, path=tmp_path / "run.rrd", recording_name="test-run")
    assert path == tmp_path / "run.rrd" and path.stat().st_size > 0

    reader = RrdReader(path)
    [recording] = reader.recordings()
    assert recording.application_id == "hammerstudy"
    assert reader.blueprints(), "the blueprint is saved with the recording"

    data = read_rrd(path)
    hand_acc = {f"/accelerations/hand/{c[5:-4]}" for c in series.columns
                if c.startswith("hand_") and c.endswith("_acc")}
    assert hand_acc, "the default hand-arm model has coordinates"
    assert set(data) == EXPECTED | hand_acc

    n = len(series)
    t0_ns, t1_ns = (round(t * 1e9) for t in (series.index[0], series.index[-1]))
    for entity, (rows, t_min, t_max, _) in data.items():
        assert rows == n, entity
        assert abs(t_min - t0_ns) <= 1 and abs(t_max - t1_ns) <= 1, entity

    np.testing.assert_array_equal(data["/pressure/upper_chamber"][3],
                                  series["upper_chamber_pressure_pa"].to_numpy())
    np.testing.assert_allclose(data[f"/{PISTON_ENTITY}"][3],
                               series["body_pos_m"] + series["piston_pos_rel_m"])


def test_entity_map_documents_the_grouping():
    assert ENTITY_MAP["body_acc_m_s2"] == "accelerations/body"
    assert ENTITY_MAP["upper_chamber_pressure_pa"] == "pressure/upper_chamber"
    assert ENTITY_MAP["orifice_open_fraction"] == "orifice/open_fraction"
    assert ENTITY_MAP["striker_bolt_force_n"] == "forces/striker_bolt"
    groups = {e.split("/")[0] for e in ENTITY_MAP.values()}
    assert groups == {"accelerations", "pressure", "orifice", "forces", "positions"}


def test_max_rows_decimates(series, tmp_path):
    path = log_series(series, path=tmp_path / "sub" / "small.rrd", max_rows=1000)
    data = read_rrd(path)
    rows = {n for n, *_ in data.values()}
    assert len(rows) == 1 and rows.pop() <= 1000
    assert all(t_min == round(series.index[0] * 1e9) for _, t_min, _, _ in data.values())


def test_needs_a_sink(series):
    with pytest.raises(ValueError, match="path"):
        log_series(series, path=None)


def test_spawn_without_viewer_binary_is_a_clear_error(series, tmp_path, monkeypatch):
    monkeypatch.setattr(rerun_log, "_viewer_executable", lambda: None)

    def must_not_spawn(*args, **kwargs):
        raise AssertionError("the viewer must not be spawned")

    monkeypatch.setattr(rr, "spawn", must_not_spawn)
    with pytest.raises(RuntimeError, match="viewer executable"):
        log_series(series, path=tmp_path / "run.rrd", spawn=True)
    assert not (tmp_path / "run.rrd").exists()
