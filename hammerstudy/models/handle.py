"""A flexible handle: the handle as a mass on a spring-damper to the tool body.

Beyond the thesis, off by default (``tool.handle_mass_kg = 0``: the hand holds the
rigid tool body, as in Wang (2014)). With a handle mass ``m_h`` [kg], the hand-arm
model no longer couples to the body coordinate ``z_c`` but to a new coordinate, the
handle deviation ``z_h`` [m], which the mount element ``k_h (z_c - z_h)``,
``c_h (zdot_c - zdot_h)`` [N/m, N s/m] joins to the body (docs/model.md, "Flexible
handle"). The tissue mass that moved rigidly with the handle (the model's contact mass)
moves with ``z_h`` now; the body keeps ``M_C - m_h``, so the tool's total mass is
unchanged. The handle's weight stays on the body (it is small against the push and
would only pre-load the mount).

The handle accelerometer of the laboratory (Tables 4.1-4.2) sits on the handle, so with
a flexible handle every ``handle_acc_*`` metric is the acceleration of ``z_h``.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .hand_arm import HandArmModel, SpringDamper, _frozen

__all__ = ["mount_handle", "HANDLE_SEGMENT", "HANDLE_FIELDS"]

#: The segment name of the handle coordinate in :attr:`HandArmModel.segment_index`.
HANDLE_SEGMENT = "handle"
#: The tool fields that describe the handle (a continuation start keeps them: they
#: change the number of coordinates).
HANDLE_FIELDS = ("handle_mass_kg", "handle_stiffness_n_per_m", "handle_damping_ns_per_m")


def mount_handle(model: HandArmModel, mass_kg: float, stiffness_n_per_m: float,
                 damping_ns_per_m: float) -> HandArmModel:
    """``model`` held on a handle of ``mass_kg`` [kg] mounted to the body by
    ``stiffness_n_per_m`` [N/m] and ``damping_ns_per_m`` [N s/m].

    Coordinates become ``[z_h, q]`` (``z_h`` first); every element's incidence moves
    from ``z_c`` to ``z_h`` and the mount element ``z_c - z_h`` is added. Returns a
    model for the time domain (no driving-point couplings or response points, which
    describe the hand at the handle, not at the body).
    """
    if mass_kg <= 0.0:
        raise ValueError(f"handle mass must be > 0 kg, got {mass_kg!r}")
    n1 = model.n_coordinates + 1

    def moved(incidence: np.ndarray) -> np.ndarray:
        out = np.zeros(n1 + 1)
        out[1] = incidence[0]  # what touched z_c touches z_h
        out[2:] = incidence[1:]
        return _frozen(out)

    mount = SpringDamper("handle_mount", float(stiffness_n_per_m), float(damping_ns_per_m),
                         _frozen(np.r_[1.0, -1.0, np.zeros(n1 - 1)]), branch="palm")
    elements = (mount, *(dataclasses.replace(e, incidence=moved(e.incidence))
                         for e in model.elements))
    stiffness = sum(e.stiffness * np.outer(e.incidence, e.incidence) for e in elements)
    damping = sum(e.damping * np.outer(e.incidence, e.incidence) for e in elements)
    inertias = [mass_kg + model.contact_mass_kg, *np.diag(model.mass_matrix)]
    return HandArmModel(
        name=f"{model.name}+handle",
        coordinate_names=("z_h", *model.coordinate_names),
        mass_matrix=_frozen(np.diag(inertias)),
        damping_matrix=_frozen(damping),
        stiffness_matrix=_frozen(stiffness),
        contact_mass_kg=0.0,
        push_n=model.push_n,
        grip_n=model.grip_n,
        segment_index={HANDLE_SEGMENT: 0,
                       **{k: v + 1 for k, v in model.segment_index.items()}},
        coordinate_labels=("handle mass", *model.coordinate_labels),
        elements=elements,
        finger_coordinates=tuple(i + 1 for i in model.finger_coordinates),
    )
