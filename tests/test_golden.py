"""Golden regression: the default settings reproduce a converged run to 0.2 %.

``tests/golden/metrics.json`` holds the metrics of converged runs (sim.rtol=1e-10, orbit
residual 1e-7) with their provenance, written by ``tests/golden/make_golden.py`` — never
by hand. A drift of the model or of the numerics beyond 0.2 % fails here, long before the
thesis's 5 % would notice.

2600 bpm has no periodic orbit (its steady motion is chaotic: quasi_periodic), so its
metrics are statistics of a measured window, which scatter by about 0.5 % with the
window and the tolerance: its r.m.s. values are held to 1 %, its peaks (the extremes of a
chaotic motion) not at all.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

import hammerstudy as hs

GOLDEN = json.loads(Path(__file__).with_name("golden").joinpath("metrics.json").read_text())
PERIODIC_TOLERANCE = 0.002
CHAOTIC_TOLERANCE = 0.01
CHAOTIC_METRICS = {"blow_frequency_hz", "bit_acc_rms_m_s2", "handle_acc_rms_m_s2",
                   "handle_acc_hw_rms_m_s2", "blow_energy_j", "impact_power_w", "a8_m_s2"}


@pytest.fixture(scope="module", params=sorted(GOLDEN["cases"]))
def case(request):
    name = request.param
    golden = GOLDEN["cases"][name]
    return name, golden, hs.simulate(golden["overrides"])


def test_golden_file_was_written_by_its_script():
    assert GOLDEN["generated_by"] == "tests/golden/make_golden.py"
    assert "sim.rtol=1e-10" in GOLDEN["settings"]
    assert GOLDEN["provenance"]["version"]


def test_labels_match_the_converged_run(case):
    name, golden, result = case
    assert (result.regime, result.orbit) == (golden["regime"], golden["orbit"]), name
    assert result.period_revs == golden["period_revs"], name


def test_metrics_match_the_converged_run(case):
    name, golden, result = case
    periodic = golden["orbit"] == "periodic"
    for metric, expected in golden["metrics"].items():
        if not periodic and metric not in CHAOTIC_METRICS:
            continue
        tolerance = PERIODIC_TOLERANCE if periodic else CHAOTIC_TOLERANCE
        assert result.metrics[metric] == pytest.approx(expected, rel=tolerance), (name, metric)
