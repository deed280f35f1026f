"""Two behaviours of the steady-state search that only show in how a run gets there
(the mutation run's gaps, ``benchmarks/mutation/README.md``): the transient's length for
a given ``sim.transient_s``, and the Newton–Picard refinement of a leaking chamber's
sealed orbit (docs/model.md, "Regimes and steady states").
"""

from __future__ import annotations

import math

import pytest

import hammerstudy as hs
from hammerstudy.sim.orbit import STRETCH_REVOLUTIONS

#: One crank revolution at the nominal blow rate [s].
REVOLUTION_S = 60.0 / 1830.0
#: The leaking seal docs/model.md argues from the piston's clearance [m^2] (the default
#: may be the leak-free chamber).
LEAKING = "tool.leak_area_m2=3e-7"


@pytest.mark.parametrize("revolutions, scale, expected", [
    (40, 1.0, 40),      # exactly five stretches: five
    (40, 1.001, 48),    # a little more: a sixth stretch
    (33, 1.0, 40),      # between four and five: five
    (56, 1.0, 56),      # seven
])
def test_the_transient_is_sim_transient_s_rounded_up_to_whole_stretches(
        revolutions, scale, expected):
    """``sim.transient_s`` runs as the fewest whole stretches of STRETCH_REVOLUTIONS (8)
    revolutions that cover it (the forward sequence of sections is the same whatever
    the transient; only where the detection starts moves). With the leaking seal the
    nominal cycle is period 1 and its shooting converges at the first detection, so the
    run's transient is exactly that many revolutions: ``8 ceil(t / (8 T))``, computed
    here, T = 60 / 1830 s. Above the detection's own floor (12 + 8 sections), so the
    floor does not hide it.

    The leak is given explicitly: the leak-free default's nominal cycle is period 4,
    whose first detection at 40 revolutions tries k = 1, fails, and integrates one more
    stretch before k = 4 converges (48): the transient there also counts the stretches
    a failed attempt costs, which is the search's behaviour, not the rounding's."""
    transient_s = revolutions * REVOLUTION_S * scale
    by_hand = STRETCH_REVOLUTIONS * math.ceil(transient_s / REVOLUTION_S / STRETCH_REVOLUTIONS
                                              - 1e-9)
    assert by_hand == expected
    result = hs.simulate([f"sim.transient_s={transient_s!r}", LEAKING])
    assert result.orbit == "periodic" and result.period_revs == 1
    assert result.starts[0]["attempts"][0].startswith("k=1: converged"), \
        result.starts[0]["attempts"]
    assert result.stats["transient_revs"] == expected


#: Table 4.13's slowest blow rate with a leaking seal (the value docs/model.md argues
#: from the piston's clearance; given explicitly: the default may be the leak-free
#: chamber): the chamber seals, a period-3 orbit.
SEALED_LEAKING = ("tool.speed_bpm=1300", LEAKING)


@pytest.mark.parametrize("tolerance", [1e-3, 3e-4])
def test_a_leaking_sealed_orbit_is_refined_to_a_tenth_of_the_tolerance(tolerance):
    """A sealed orbit of a leaking chamber relaxes its trapped air only through the
    leak, a slow mode a residual test stops short of; the Newton–Picard step on the
    chamber's density and pressure converges it to 0.1 x sim.orbit_tolerance, the
    tolerance ``_refine_sealed`` asks for (the shooting alone stops between 0.1 tol and
    tol). Switched off, the orbit keeps the shooting's residual."""
    result = hs.simulate([*SEALED_LEAKING, f"sim.orbit_tolerance={tolerance!r}"])
    assert result.regime == "sealed" and result.orbit == "periodic"
    attempts = [a for start in result.starts for a in start["attempts"]]
    assert any("sealed, Newton-Picard on the trapped air" in a for a in attempts), attempts
    assert result.residual <= 0.1 * tolerance
