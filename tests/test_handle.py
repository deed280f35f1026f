"""The flexible handle (``tool.handle_mass_kg > 0``): a mass on a spring-damper between
the tool body and the hand.

Checked against closed forms: the handle's response to the body's motion on the
periodic orbit against the transmissibility ``(k + jwc) / (k - w^2 m + jwc + jw Z(w))``
with ``Z`` the hand's own driving-point impedance (the frequency-domain model, checked
against the thesis elsewhere); the static deflection of springs in series; the tool's
total mass.
"""

from __future__ import annotations

import numpy as np
import pytest

import hammerstudy as hs
from hammerstudy.kernel.hammer import P
from hammerstudy.kernel.pack import pack_model
from hammerstudy.models.handle import HANDLE_SEGMENT, mount_handle

MASS_KG, STIFFNESS_N_PER_M, DAMPING_NS_PER_M = 0.4, 2.0e5, 30.0
HANDLE = [f"tool.handle_mass_kg={MASS_KG}", f"tool.handle_stiffness_n_per_m={STIFFNESS_N_PER_M}",
          f"tool.handle_damping_ns_per_m={DAMPING_NS_PER_M}"]


def test_handle_follows_the_body_as_the_mount_and_hand_impedance_say():
    result = hs.simulate([*HANDLE, "sim.rtol=1e-8"])
    assert result.orbit == "periodic" and result.regime == "working"
    series = result.series
    t = series.index.to_numpy()
    # one whole period of the orbit: the FFT bins are its harmonics, without leakage
    body = np.fft.rfft(series["body_acc_m_s2"].to_numpy())
    handle = np.fft.rfft(series["hand_z_h_acc"].to_numpy())
    f_hz = np.arange(body.size) / (t.size * (t[1] - t[0]))
    hand = hs.hand_arm_model("adewusi_6dof_p75")
    strongest = np.argsort(np.abs(body[1:200]))[::-1][:6] + 1
    for i in strongest:
        w = 2.0 * np.pi * f_hz[i]
        z = hand.dpmi(f_hz[i])[0]
        expected = (STIFFNESS_N_PER_M + 1j * w * DAMPING_NS_PER_M) / (
            STIFFNESS_N_PER_M - w**2 * MASS_KG + 1j * w * DAMPING_NS_PER_M + 1j * w * z)
        measured = handle[i] / body[i]
        assert abs(measured) == pytest.approx(abs(expected), rel=0.01), f_hz[i]
        assert np.angle(measured) == pytest.approx(np.angle(expected), abs=0.01), f_hz[i]
    # the handle metrics are the handle's, not the body's
    a_handle = series["hand_z_h_acc"].to_numpy()
    assert result.metrics["handle_acc_rms_m_s2"] == pytest.approx(
        float(np.sqrt(np.mean(a_handle**2))), rel=1e-9)


def test_mount_is_a_spring_in_series_statically():
    hand = hs.hand_arm_model("adewusi_6dof_p75")
    mounted = mount_handle(hand, MASS_KG, STIFFNESS_N_PER_M, DAMPING_NS_PER_M)
    assert mounted.segment_index[HANDLE_SEGMENT] == 0
    assert mounted.contact_mass_kg == 0.0
    assert mounted.mass_matrix[0, 0] == pytest.approx(MASS_KG + hand.contact_mass_kg)
    push = 75.0
    assert mounted.static_deflection_m(push) == pytest.approx(
        hand.static_deflection_m(push) + push / STIFFNESS_N_PER_M, rel=1e-12)


def test_handle_mass_comes_out_of_the_body_mass():
    case = hs.default_case(HANDLE)
    rigid = hs.default_case()
    model = pack_model(case.tool, case.workpiece, case.hand, handle_reference_m=0.0)
    body_kg = model.parameters[P.M_C]
    handle_kg = case.hand.mass_matrix[0, 0]
    rigid_model = pack_model(rigid.tool, rigid.workpiece, rigid.hand, handle_reference_m=0.0)
    # the body keeps M_C - m_h, the handle coordinate m_h plus the hand's contact mass
    assert body_kg + handle_kg == pytest.approx(rigid_model.parameters[P.M_C], rel=1e-12)
    assert body_kg == pytest.approx(rigid.tool.mass_body_kg - MASS_KG, rel=1e-12)


def test_the_handle_is_off_by_default_and_a_continuation_start_keeps_it():
    assert hs.default_case().tool.handle_mass_kg == 0.0
    assert HANDLE_SEGMENT not in hs.default_case().hand.segment_index
    result = hs.simulate([*HANDLE, "sim.starts=[continuation]"])
    assert result.regime == "working"


def test_a_handle_heavier_than_the_body_is_refused():
    with pytest.raises(ValueError, match="tool.handle_mass_kg .* must be below "
                                         "tool.mass_body_kg"):
        hs.default_case(["tool.handle_mass_kg=10"])
