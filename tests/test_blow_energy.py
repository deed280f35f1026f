"""Blow energy and impact power against a hand computation from the time series.

``blow_energy_j`` is the mean 1/2 M_S v^2 of the striker at the first contact of each
blow with the impact bolt, from the velocities the integrator records at the located
contact onsets. Here the same quantity is computed from the sampled series alone: a
blow starts at the first sample with a striker-bolt force after a sample without (and
contacts within 0.1 revolution of the previous one belong to the same blow); the
striker's velocity is the one at the sample before. The two differ by the velocity
change over less than one sample interval (about 10 us of free flight), well below
0.3 %.
"""

from __future__ import annotations

import numpy as np
import pytest

import hammerstudy as hs


@pytest.mark.parametrize("overrides", [[], ["tool.mass_striker_kg=0.18"],
                                       ["tool.speed_bpm=1600"]],
                         ids=["nominal", "light-striker", "1600bpm"])
def test_blow_energy_and_impact_power_match_the_series(overrides):
    result = hs.simulate(overrides)
    case = hs.default_case(overrides)
    series = result.series
    t = series.index.to_numpy()
    force = series["striker_bolt_force_n"].to_numpy()
    velocity = series["striker_vel_m_s"].to_numpy()
    onsets = np.flatnonzero((force[1:] != 0.0) & (force[:-1] == 0.0)) + 1
    assert onsets.size, "no striker-bolt contact in the series"
    revolution_s = 60.0 / case.tool.speed_bpm
    blows = [onsets[0]] + [j for i, j in zip(onsets[:-1], onsets[1:], strict=True)
                           if t[j] - t[i] > 0.1 * revolution_s]
    energy_j = 0.5 * case.tool.mass_striker_kg * velocity[np.array(blows) - 1] ** 2
    assert result.metrics["blow_energy_j"] == pytest.approx(energy_j.mean(), rel=3e-3)
    span_s = t.size * (t[1] - t[0])  # whole revolutions: the measured period or window
    assert result.metrics["impact_power_w"] == pytest.approx(
        energy_j.mean() * len(blows) / span_s, rel=3e-3)
