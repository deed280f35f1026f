"""Shared fixtures."""

from __future__ import annotations

import pytest

#: A small design study: two factors around the nominal tool, fixed 0.5 s windows.
SHORT_DESIGN = (
    "description: two factors, short runs\n"
    "outputs: [handle_acc_hw_rms_m_s2, cutting_force_peak_n]\n"
    "overrides: [sim.steady=window, sim.duration_s=0.5, sim.measure_s=0.2]\n"
    "factors:\n"
    "  tool.orifice_diameter_m: {relative: [0.9, 1.1]}\n"
    "  tool.mass_striker_kg: [0.19, 0.21]\n"
)


@pytest.fixture(scope="module")
def short_design(tmp_path_factory):
    """The path of a study file holding :data:`SHORT_DESIGN`."""
    path = tmp_path_factory.mktemp("studies") / "short_design.yaml"
    path.write_text(SHORT_DESIGN)
    return path
