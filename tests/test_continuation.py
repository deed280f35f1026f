"""Continuation diagrams: the steady state followed through a parameter, up and down."""

from __future__ import annotations

import csv
import subprocess
import sys

import numpy as np
import pytest

import hammerstudy as hs
from hammerstudy.sim.continuation import continue_steady_state

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.mark.slow
def test_report_writes_the_csv_and_one_diagram_per_metric(tmp_path):
    out = tmp_path / "diagram"
    done = subprocess.run(
        [sys.executable, "-m", "hammerstudy.app.reports", "continuation",
         "tool.speed_bpm=1700:1900:3", "hav=iso10068_4dof", "--out", str(out),
         "--metrics", "handle_acc_hw_rms_m_s2,blow_energy_j"],
        cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    with (out / "continuation.csv").open() as handle:
        header = next(csv.reader(handle))
    assert len(header) == len(set(header)), "a column written twice"
    rows = list(csv.DictReader((out / "continuation.csv").open()))
    assert [r["direction"] for r in rows].count("up") >= 3
    assert [r["direction"] for r in rows].count("down") >= 3
    assert {float(r["tool.speed_bpm"]) for r in rows} == {1700.0, 1800.0, 1900.0}
    # the 4-DOF hand at 1700-1900 bpm: one stable period-1 working orbit, followed up
    # and down alike; one blow per revolution, so the blow rate is the crank's
    by_speed: dict[float, list[dict]] = {}
    for row in rows:
        speed = float(row["tool.speed_bpm"])
        assert (row["orbit"], row["regime"], row["period_revs"]) == ("periodic", "working",
                                                                     "1"), row
        assert row["stable"] == "True" and float(row["max_floquet_modulus"]) < 1.0, row
        assert not row["bifurcation"], row
        assert float(row["blow_frequency_hz"]) == pytest.approx(speed / 60.0, rel=1e-9)
        assert float(row["handle_acc_hw_rms_m_s2"]) > 0
        by_speed.setdefault(speed, []).append(row)
    for speed, pair in by_speed.items():
        up, down = (float(r["handle_acc_hw_rms_m_s2"]) for r in pair)
        assert up == pytest.approx(down, rel=1e-3), speed  # no hysteresis here
    for metric in ("handle_acc_hw_rms_m_s2", "blow_energy_j"):
        assert (out / f"continuation_{metric}.png").read_bytes()[:8] == PNG_MAGIC


def test_followed_orbit_is_the_one_a_fresh_run_finds():
    """Where the continuation follows a stable period-1 orbit, its metrics are those of
    the orbit a fresh run converges to at that value (same attractor)."""
    case = hs.default_case(["hav=iso10068_4dof"])
    points = continue_steady_state(case, "tool.speed_bpm", [1700.0, 1800.0])
    followed = next(p for p in points if p.direction == "up" and p.value == 1800.0)
    assert followed.orbit == "periodic" and followed.stable
    fresh = hs.simulate(["hav=iso10068_4dof", "tool.speed_bpm=1800"])
    assert fresh.period_revs == followed.period_revs
    assert followed.metrics["handle_acc_hw_rms_m_s2"] == pytest.approx(
        fresh.metrics["handle_acc_hw_rms_m_s2"], rel=2e-3)
    assert np.abs(followed.multipliers).max() < 1.0


@pytest.mark.slow
def test_sweeps_up_and_down_show_the_history_of_the_sealed_chamber():
    """At low blow rates the leak-free chamber seals; the air it keeps depends on how it
    got there, so the two sweeps end on different sealed orbits: hysteresis."""
    points = continue_steady_state(hs.default_case(["tool.leak_area_m2=0"]),
                                   "tool.speed_bpm", list(np.linspace(1300, 1600, 7)))
    up = {p.value: p for p in points if p.direction == "up"}
    down = {p.value: p for p in points if p.direction == "down"}
    assert up[1300.0].regime == down[1300.0].regime == "sealed"
    mass_up = up[1300.0].metrics["chamber_air_mass_mg"]
    mass_down = down[1300.0].metrics["chamber_air_mass_mg"]
    assert abs(mass_up / mass_down - 1.0) > 0.01
