"""Linear hand-arm models (Wang (2014) Chapter 2) against the thesis and independent methods.

Tolerances: Table 2.3 within 1 % (the thesis prints 4 significant figures and its
J_ua is uncertain, see docs/model.md); Table 2.6 and section 2.6 within 0.5 %; an
independent solution of the same linear equations to 1e-9 relative.
"""

from __future__ import annotations

import dataclasses
import io
from importlib import resources

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hammerstudy.app.build import hand_arm_model
from hammerstudy.app.compose import available_options
from hammerstudy.models.hand_arm import (
    BentArmParameters,
    GloveParameters,
    OneDofParameters,
    RigidParameters,
    SerialChainParameters,
    build_hand_arm,
)

BENT_ARM = ("adewusi_6dof_p50", "adewusi_6dof_p75")
HAV = ("none", "reynolds_soedel_1dof", "iso10068_4dof", *BENT_ARM)
GLOVE = "dong_air_bladder"
FREQUENCIES_HZ = np.geomspace(2.5, 1000.0, 60)


@pytest.fixture(scope="module")
def models():
    """Every hav option bare, and the bent-arm ones gloved: {(hav, glove): model}."""
    out = {(name, "none"): hand_arm_model(name) for name in HAV}
    out |= {(name, GLOVE): hand_arm_model(name, GLOVE) for name in BENT_ARM}
    return out


@pytest.fixture(scope="module")
def thesis():
    text = resources.files("hammerstudy").joinpath("data/thesis_tables.csv").read_text("utf-8")
    table = pd.read_csv(io.StringIO(text), dtype={"table": str})
    return table.drop_duplicates(subset=["table", "case", "quantity"])


def _thesis_rows(thesis, table):
    return [r for r in thesis.itertuples(index=False) if r.table == table]


# --------------------------------------------------------------------------- thesis values
def test_table_2_3_natural_frequencies_and_modes(models, thesis):
    rows = _thesis_rows(thesis, "2.3")
    assert len(rows) == 12
    for row in rows:
        model = models[(row.case, "none")]
        frequencies = dict(zip(model.dominant_modes(), model.natural_frequencies_hz(), strict=True))
        mode = row.quantity.removeprefix("natural_frequency:")
        assert mode in frequencies, (row.case, mode, frequencies)
        assert frequencies[mode] == pytest.approx(row.value, rel=0.01), (row.case, mode)


def test_table_2_3_mode_order(models):
    expected = [
        "trunk rotation",
        "upper arm mass",
        "forearm mass",
        "palm-wrist mass",
        "upper arm rotation",
        "finger mass",
    ]
    for name in BENT_ARM:
        assert models[(name, "none")].dominant_modes() == expected


def test_table_2_6_static_deflections(models, thesis):
    rows = [r for r in _thesis_rows(thesis, "2.6") if r.quantity.startswith("static_")]
    assert len(rows) == 6
    for row in rows:
        push = float(row.quantity.removeprefix("static_deflection_at_").removesuffix("N"))
        ours_mm = 1e3 * models[(row.case, "none")].static_deflection_m(push)
        assert ours_mm == pytest.approx(row.value, rel=0.005), row


def test_section_2_6_segment_deflections(models, thesis):
    """Palm-wrist z_p - z_fa 3.53/4.04 mm, forearm 18.36/167.33 mm (section 2.6 text)."""
    segment_of = {"palm_wrist_deflection": "palm_wrist", "forearm_deflection": "forearm"}
    rows = [r for r in _thesis_rows(thesis, "2.6") if r.quantity in segment_of]
    assert len(rows) == 4
    for row in rows:
        model = models[(row.case, "none")]
        ours_mm = 1e3 * model.static_segment_deflections_m()[segment_of[row.quantity]]
        assert ours_mm == pytest.approx(row.value, rel=0.005), row


def test_one_dof_natural_frequency_and_static_closed_form(models):
    """Table 2.4: sqrt(k1/m1)/(2 pi) ~ 30.0 Hz; static deflection F/k1 = 13.70 mm at
    50 N (Table 2.6)."""
    model = models[("reynolds_soedel_1dof", "none")]
    assert model.natural_frequencies_hz() == pytest.approx([np.sqrt(3.65e3 / 0.103) / 2 / np.pi])
    assert model.natural_frequencies_hz()[0] == pytest.approx(30.0, rel=0.002)
    assert model.static_deflection_m(50.0) == pytest.approx(50.0 / 3.65e3, rel=1e-12)


def test_serial_chain_static_is_series_compliance(models):
    model = models[("iso10068_4dof", "none")]
    compliance = sum(1.0 / k for k in (3.00e5, 6.80e4, 1.99e2, 2.04e3))
    assert model.static_deflection_m(75.0) == pytest.approx(75.0 * compliance, rel=1e-12)


def test_gloved_static_adds_palm_glove_compliance(models):
    """The glove's palm layer k_g2 (Table 2.1) is in series with the bare load path."""
    for name in BENT_ARM:
        bare, gloved = models[(name, "none")], models[(name, GLOVE)]
        expected = bare.static_deflection_m(60.0) + 60.0 / 177.4e3
        assert gloved.static_deflection_m(60.0) == pytest.approx(expected, rel=1e-12)


def test_rigid_hand_has_no_dynamics(models):
    model = models[("none", "none")]
    assert model.coordinate_names == ()
    assert model.natural_frequencies_hz().size == 0
    assert model.static_deflection_m(75.0) == 0.0
    assert np.all(model.dpmi(FREQUENCIES_HZ) == 0.0)
    assert (model.push_n, model.grip_n) == (75.0, 30.0)


def test_upper_arm_inertia_as_printed_is_selectable():
    """J_ua = 0.061 (as Table 2.2 prints it) moves the upper-arm rotation mode far
    from Table 2.3's 71.33 Hz, which is why 0.0061 is the default (docs/model.md, the
    J_ua erratum)."""
    model = hand_arm_model(
        "adewusi_6dof_p50", "none", ["hav.upper_arm_inertia_kg_m2=0.061"]
    )
    index = model.coordinate_names.index("theta_ua")
    assert model.mass_matrix[index, index] == 0.061
    frequencies = dict(zip(model.dominant_modes(), model.natural_frequencies_hz(), strict=True))
    assert abs(frequencies["upper arm rotation"] - 71.33) > 10.0


# --------------------------------------------------------------------------- matrices
@pytest.mark.parametrize("key", [(n, "none") for n in HAV] + [(n, GLOVE) for n in BENT_ARM])
def test_matrices_symmetric_and_definite(models, key):
    model = models[key]
    n = model.n_coordinates
    assert model.mass_matrix.shape == (n, n)
    assert model.stiffness_matrix.shape == model.damping_matrix.shape == (n + 1, n + 1)
    for matrix in (model.mass_matrix, model.stiffness_matrix, model.damping_matrix):
        np.testing.assert_array_equal(matrix, matrix.T)
    tol = 1e-9
    if n:
        assert np.linalg.eigvalsh(model.mass_matrix).min() > 0.0
        stiffness_eigenvalues = np.linalg.eigvalsh(model.stiffness_matrix)
        assert stiffness_eigenvalues.min() > tol * stiffness_eigenvalues.max()
    damping_eigenvalues = np.linalg.eigvalsh(model.damping_matrix)
    assert damping_eigenvalues.min() >= -tol * max(damping_eigenvalues.max(), 1.0)
    assert not model.stiffness_matrix.flags.writeable


@pytest.mark.parametrize("glove", ["none", GLOVE])
def test_finger_and_palm_couplings_sum_to_handle_row(models, glove):
    for name in BENT_ARM:
        model = models[(name, glove)]
        finger, palm = model.finger_coupling, model.palm_coupling
        np.testing.assert_allclose(
            finger.stiffness_row + palm.stiffness_row, model.stiffness_matrix[0], rtol=1e-14
        )
        np.testing.assert_allclose(
            finger.damping_row + palm.damping_row, model.damping_matrix[0], rtol=1e-14
        )
        assert finger.contact_mass_kg + palm.contact_mass_kg == pytest.approx(model.contact_mass_kg)
    assert models[("adewusi_6dof_p75", "none")].contact_mass_kg == pytest.approx(0.05)
    assert models[("adewusi_6dof_p75", GLOVE)].contact_mass_kg == 0.0


# --------------------------------------------------------------------------- independent DPMI
def _direct_bent_arm(p: BentArmParameters, glove: GloveParameters | None, f_hz):
    """Solve Wang (2014) Eqs. 2.1-2.6 (bare) or 2.10-2.15 with 2.3-2.6 (gloved) term by term,
    with complex stiffnesses k + j w c, for Z_c = 1; return (Z_finger, Z_palm, T_w, T_e, T_s)
    from Eqs. 2.28-2.29 (2.16-2.17 gloved) and 2.31-2.33."""
    out = []
    for f in np.atleast_1d(f_hz):
        w = 2 * np.pi * f
        jw = 1j * w

        def kc(k, c, jw=jw):
            return k + jw * c

        k1 = kc(p.finger_tissue_stiffness_n_per_m, p.finger_tissue_damping_ns_per_m)
        k2 = kc(p.palm_tissue_stiffness_n_per_m, p.palm_tissue_damping_ns_per_m)
        k3 = kc(p.finger_palm_stiffness_n_per_m, p.finger_palm_damping_ns_per_m)
        kw = kc(p.wrist_stiffness_n_per_m, p.wrist_damping_ns_per_m)
        ke = kc(p.elbow_stiffness_n_per_m, p.elbow_damping_ns_per_m)
        ks = kc(p.shoulder_stiffness_n_per_m, p.shoulder_damping_ns_per_m)
        Ke = kc(p.elbow_rotational_stiffness_nm_per_rad, p.elbow_rotational_damping_nms_per_rad)
        Ks = kc(
            p.shoulder_rotational_stiffness_nm_per_rad, p.shoulder_rotational_damping_nms_per_rad
        )
        Kb = kc(p.trunk_rotational_stiffness_nm_per_rad, p.trunk_rotational_damping_nms_per_rad)
        lue, lus, h = p.elbow_lever_m, p.shoulder_lever_m, p.trunk_height_m
        # unknowns: [Z_tf, Z_tp,] Z_f, Z_p, Z_fa, Z_ua, Th_ua, Th_b
        g = 2 if glove is not None else 0
        n = 6 + g
        A = np.zeros((n, n), complex)
        b = np.zeros(n, complex)
        f_, p_, fa, ua, th, tb = (g + i for i in range(6))
        if glove is not None:
            kg1 = kc(glove.finger_stiffness_n_per_m, glove.finger_damping_ns_per_m)
            kg2 = kc(glove.palm_stiffness_n_per_m, glove.palm_damping_ns_per_m)
            tf, tp = 0, 1
            m_tfg = p.finger_tissue_mass_kg + glove.finger_mass_kg
            m_tpg = p.palm_tissue_mass_kg + glove.palm_mass_kg
            # Eq. 2.10: m_tfg z_tf'' = k1(z_f - z_tf) + kg1(z_c - z_tf)
            A[tf, tf] = -(w**2) * m_tfg + k1 + kg1
            A[tf, f_] = -k1
            b[tf] = kg1
            # Eq. 2.11
            A[tp, tp] = -(w**2) * m_tpg + k2 + kg2
            A[tp, p_] = -k2
            b[tp] = kg2
            # Eq. 2.14: m_f z_f'' = k1(z_tf - z_f) + k3(z_p - z_f)
            A[f_, f_] = -(w**2) * p.finger_mass_kg + k1 + k3
            A[f_, tf] = -k1
            A[f_, p_] = -k3
            # Eq. 2.15
            A[p_, p_] = -(w**2) * p.palm_mass_kg + k2 + k3 + kw
            A[p_, tp] = -k2
            A[p_, f_] = -k3
            A[p_, fa] = -kw
        else:
            # Eq. 2.1: m_f z_f'' + k1(z_f - z_c) + k3(z_f - z_p) = 0
            A[f_, f_] = -(w**2) * p.finger_mass_kg + k1 + k3
            A[f_, p_] = -k3
            b[f_] = k1
            # Eq. 2.2: m_p z_p'' + k2(z_p - z_c) - k3(z_f - z_p) + kw(z_p - z_fa) = 0
            A[p_, p_] = -(w**2) * p.palm_mass_kg + k2 + k3 + kw
            A[p_, f_] = -k3
            A[p_, fa] = -kw
            b[p_] = k2
        # Eq. 2.3: m_fa z_fa'' - kw(z_p - z_fa) + ke(z_fa - z_ua + l_ue th) = 0
        A[fa, fa] = -(w**2) * p.forearm_mass_kg + kw + ke
        A[fa, p_] = -kw
        A[fa, ua] = -ke
        A[fa, th] = ke * lue
        # Eq. 2.4: m_ua z_ua'' - ke(z_fa - z_ua + l_ue th) + ks(z_ua + l_us th - h tb) = 0
        A[ua, ua] = -(w**2) * p.upper_arm_mass_kg + ke + ks
        A[ua, fa] = -ke
        A[ua, th] = -ke * lue + ks * lus
        A[ua, tb] = -ks * h
        # Eq. 2.5 (corrected): J_ua th'' + Ke th + Ks(th - tb)
        #   + l_ue ke(z_fa - z_ua + l_ue th) + l_us ks(z_ua + l_us th - h tb) = 0
        A[th, th] = -(w**2) * p.upper_arm_inertia_kg_m2 + Ke + Ks + ke * lue**2 + ks * lus**2
        A[th, tb] = -Ks - ks * lus * h
        A[th, fa] = ke * lue
        A[th, ua] = -ke * lue + ks * lus
        # Eq. 2.6: J_b tb'' + Kb tb - Ks(th - tb) - h ks(z_ua + l_us th - h tb) = 0
        A[tb, tb] = -(w**2) * p.trunk_inertia_kg_m2 + Kb + Ks + ks * h**2
        A[tb, th] = -Ks - ks * h * lus
        A[tb, ua] = -ks * h
        z = np.linalg.solve(A, b)
        if glove is not None:
            z_finger = kg1 * (1 - z[tf]) / jw
            z_palm = kg2 * (1 - z[tp]) / jw
        else:
            z_finger = k1 * (1 - z[f_]) / jw + jw * p.finger_tissue_mass_kg  # Eq. 2.28
            z_palm = k2 * (1 - z[p_]) / jw + jw * p.palm_tissue_mass_kg  # Eq. 2.29
        out.append((z_finger, z_palm, z[p_], z[ua], z[ua] + lus * z[th]))
    return np.array(out).T


def _bent_arm_parameters(name: str) -> BentArmParameters:
    from hammerstudy.app.build import default_case

    return default_case([f"hav={name}"]).hand_arm


def _glove_parameters() -> GloveParameters:
    from hammerstudy.app.build import default_case

    return default_case([f"glove={GLOVE}"]).glove


@pytest.mark.parametrize("name", BENT_ARM)
@pytest.mark.parametrize("gloved", [False, True])
def test_bent_arm_responses_equal_direct_solution(models, name, gloved):
    model = models[(name, GLOVE if gloved else "none")]
    direct = _direct_bent_arm(
        _bent_arm_parameters(name), _glove_parameters() if gloved else None, FREQUENCIES_HZ
    )
    parts = model.dpmi_parts(FREQUENCIES_HZ)
    transmissibility = model.transmissibility(FREQUENCIES_HZ)
    ours = (
        parts["finger"],
        parts["palm"],
        transmissibility["wrist"],
        transmissibility["elbow"],
        transmissibility["shoulder"],
    )
    for mine, theirs in zip(ours, direct, strict=True):
        np.testing.assert_allclose(mine, theirs, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(parts["total"], direct[0] + direct[1], rtol=1e-9)
    np.testing.assert_allclose(model.dpmi(FREQUENCIES_HZ), parts["total"], rtol=1e-12)


def test_one_dof_dpmi_closed_form(models):
    model = models[("reynolds_soedel_1dof", "none")]
    jw = 2j * np.pi * FREQUENCIES_HZ
    np.testing.assert_allclose(
        model.dpmi(FREQUENCIES_HZ), 39.5 + 0.103 * jw + 3.65e3 / jw, rtol=1e-12
    )


def _series(a, b):
    return a * b / (a + b)


def test_serial_chain_dpmi_ladder_network(models):
    """Impedance of the chain by the mechanical ladder network: from ground inward,
    mass impedances j w m add in parallel, spring-dampers c + k/(j w) in series."""
    masses = (0.019, 0.0947, 0.655, 4.290)
    springs = (3.00e5, 6.80e4, 1.99e2, 2.04e3)
    dampers = (591.0, 203.0, 199.0, 239.0)
    jw = 2j * np.pi * FREQUENCIES_HZ
    link = [c + k / jw for k, c in zip(springs, dampers, strict=True)]
    impedance = link[3]
    for i in (3, 2, 1):
        impedance = _series(link[i - 1], jw * masses[i] + impedance)
    impedance = jw * masses[0] + impedance
    model = models[("iso10068_4dof", "none")]
    np.testing.assert_allclose(model.dpmi(FREQUENCIES_HZ), impedance, rtol=1e-9)


@pytest.mark.parametrize("name", ["reynolds_soedel_1dof", "iso10068_4dof", *BENT_ARM])
def test_high_frequency_dpmi_is_contact_mass(models, name):
    model = models[(name, "none")]
    omega = 2 * np.pi * 1e5
    ratio = abs(model.dpmi(1e5)[0]) / (omega * model.contact_mass_kg)
    assert ratio == pytest.approx(1.0, abs=0.02)


def test_gloved_high_frequency_dpmi_is_glove_dampers(models):
    """Gloved, no mass moves with the handle: Z -> c_g1 + c_g2 as f -> infinity."""
    model = models[("adewusi_6dof_p50", GLOVE)]
    assert model.dpmi(1e6)[0] == pytest.approx(75.20 + 88.80, rel=0.02)


# --------------------------------------------------------------------------- energy
def _damper_dissipation(model, f_hz, amplitude_m):
    """Independent: sum over dampers of pi w c |stretch amplitude|^2 [J per cycle]."""
    states = np.concatenate([[1.0], model.internal_response(f_hz)[0]]) * amplitude_m
    omega = 2 * np.pi * f_hz
    return sum(np.pi * omega * e.damping * abs(e.incidence @ states) ** 2 for e in model.elements)


@pytest.mark.parametrize("key", [(n, "none") for n in HAV[1:]] + [(n, GLOVE) for n in BENT_ARM])
def test_energy_per_cycle_equals_damper_dissipation(models, key):
    model = models[key]
    for f in (3.0, 30.0, 300.0):
        assert model.energy_dissipated_per_cycle(f, 1e-4) == pytest.approx(
            _damper_dissipation(model, f, 1e-4), rel=1e-9
        )


def _scaled(nominal: BentArmParameters, factors) -> BentArmParameters:
    names = [f.name for f in dataclasses.fields(nominal) if f.name not in ("push_n", "grip_n")]
    values = {n: getattr(nominal, n) * s for n, s in zip(names, factors, strict=True)}
    return dataclasses.replace(nominal, **values)


_N_BENT_ARM_FIELDS = len(dataclasses.fields(BentArmParameters)) - 2
_P75 = None


def _nominal_p75() -> BentArmParameters:
    global _P75
    if _P75 is None:
        _P75 = _bent_arm_parameters("adewusi_6dof_p75")
    return _P75


@settings(max_examples=60, deadline=None)
@given(
    factors=st.lists(
        st.floats(0.1, 10.0), min_size=_N_BENT_ARM_FIELDS, max_size=_N_BENT_ARM_FIELDS
    ),
    gloved=st.booleans(),
    f_hz=st.floats(0.5, 2000.0),
    amplitude_m=st.floats(1e-7, 1e-2),
)
def test_bent_arm_is_passive(factors, gloved, f_hz, amplitude_m):
    """Random positive parameter sets (each value x0.1-x10): E_cycle >= 0, C PSD."""
    glove = GloveParameters(0.02, 327.3e3, 75.2, 0.0673, 177.4e3, 88.8) if gloved else None
    model = build_hand_arm(_scaled(_nominal_p75(), factors), glove)
    energy = model.energy_dissipated_per_cycle(f_hz, amplitude_m)
    assert energy >= 0.0
    assert energy == pytest.approx(_damper_dissipation(model, f_hz, amplitude_m), rel=1e-6)


@settings(max_examples=60, deadline=None)
@given(
    masses=st.lists(st.floats(1e-3, 10.0), min_size=1, max_size=5),
    data=st.data(),
    f_hz=st.floats(0.5, 2000.0),
    amplitude_m=st.floats(1e-7, 1e-2),
)
def test_serial_chain_is_passive(masses, data, f_hz, amplitude_m):
    n = len(masses)
    springs = data.draw(st.lists(st.floats(1.0, 1e6), min_size=n, max_size=n))
    dampers = data.draw(st.lists(st.floats(0.0, 1e3), min_size=n, max_size=n))
    model = build_hand_arm(SerialChainParameters(75.0, 0.0, masses, springs, dampers))
    assert model.energy_dissipated_per_cycle(f_hz, amplitude_m) >= 0.0


def test_energy_vectorises_over_frequency_and_amplitude(models):
    model = models[("adewusi_6dof_p50", "none")]
    f = np.array([5.0, 50.0, 500.0])
    energy = model.energy_dissipated_per_cycle(f, 2e-4)
    assert energy.shape == (3,)
    assert energy[1] == pytest.approx(np.pi * 2 * np.pi * 50.0 * 4e-8 * model.dpmi(50.0)[0].real)


# --------------------------------------------------------------------------- configuration
def test_every_option_is_listed():
    assert set(available_options("hav")) == set(HAV)
    assert set(available_options("glove")) == {"none", GLOVE}


def test_hand_forces_of_the_options(models):
    assert models[("reynolds_soedel_1dof", "none")].push_n == 75.0
    assert models[("iso10068_4dof", "none")].grip_n == 0.0
    assert models[("adewusi_6dof_p50", "none")].push_n == 50.0
    assert models[("adewusi_6dof_p75", GLOVE)].grip_n == 30.0


# --------------------------------------------------------------------------- bad input
def test_unknown_model_name_lists_options():
    with pytest.raises(ValueError, match="unknown hav option 'adewusi_9dof'") as info:
        hand_arm_model("adewusi_9dof")
    for name in HAV:
        assert name in str(info.value)


def test_unknown_glove_name_lists_options():
    with pytest.raises(ValueError, match=f"unknown glove option 'mitten'.*{GLOVE}"):
        hand_arm_model("adewusi_6dof_p50", "mitten")


def test_negative_mass_names_field_and_range():
    nominal = _nominal_p75()
    with pytest.raises(ValueError, match=r"finger_mass_kg = -1 is out of range: must be > 0 kg"):
        dataclasses.replace(nominal, finger_mass_kg=-1)
    with pytest.raises(ValueError, match=r"mass_kg = 0.0 is out of range: must be > 0 kg"):
        OneDofParameters(75.0, 0.0, mass_kg=0.0, stiffness_n_per_m=1.0, damping_ns_per_m=1.0)
    with pytest.raises(ValueError, match=r"masses_kg\[2\] = -0.5 is out of range"):
        SerialChainParameters(75.0, 0.0, (1.0, 1.0, -0.5), (1.0, 1.0, 1.0), (0.0, 0.0, 0.0))
    with pytest.raises(
        ValueError, match=r"elbow_damping_ns_per_m = -2 is out of range: must be >="
    ):
        dataclasses.replace(nominal, elbow_damping_ns_per_m=-2)
    with pytest.raises(ValueError, match=r"push_n = 400 is out of range"):
        RigidParameters(push_n=400, grip_n=0.0)


def test_negative_mass_in_config_is_rejected():
    with pytest.raises(ValueError, match=r"hav\.finger_mass_kg = -1.0 is out of range: must be >"):
        hand_arm_model("adewusi_6dof_p50", None, ["hav.finger_mass_kg=-1"])


def test_serial_chain_lengths_must_match():
    with pytest.raises(ValueError, match="stiffnesses_n_per_m has 1 values"):
        SerialChainParameters(75.0, 0.0, (1.0, 2.0), (1.0,), (0.0, 0.0))


def test_glove_only_with_bent_arm(models):
    glove = _glove_parameters()
    with pytest.raises(ValueError, match="only be combined with the bent-arm model"):
        build_hand_arm(OneDofParameters(75.0, 0.0, 0.103, 3.65e3, 39.5), glove)
    with pytest.raises(ValueError, match="only be combined with the bent-arm model"):
        hand_arm_model("iso10068_4dof", GLOVE)
    with pytest.raises(TypeError, match="params must be one of"):
        build_hand_arm({"mass_kg": 1.0})


def test_split_and_transmissibility_need_bent_arm(models):
    model = models[("iso10068_4dof", "none")]
    with pytest.raises(ValueError, match="single driving point"):
        model.dpmi_parts(FREQUENCIES_HZ)
    with pytest.raises(ValueError, match="bent-arm models only"):
        model.transmissibility(FREQUENCIES_HZ)
