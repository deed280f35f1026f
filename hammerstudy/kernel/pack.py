"""From the model dataclasses to the kernel's flat arrays, and empty output records.

Not compiled: this runs once per run. The parameter vector is derived from the
declarations of :class:`~hammerstudy.models.hammer.ToolParameters` and
:class:`~hammerstudy.models.hammer.WorkpieceParameters` (each field's ``kernel``
entry); the entries the model computes are listed in :data:`DERIVED_ENTRIES`. Both are
checked against :class:`~hammerstudy.kernel.hammer.P` when this module is imported,
so a parameter without a kernel entry or an entry without a source cannot go unnoticed.
"""

from __future__ import annotations

import math

import numpy as np

from ..models.hammer import ToolParameters, WorkpieceParameters, orifice_area_m2
from ..models.hand_arm import HandArmModel
from ..models.validation import quantities
from .hammer import AUX_SIZE, N_TOOL_STATES, Counter, Model, P, Peak, Record

__all__ = ["DERIVED_ENTRIES", "pack_model", "hand_coupling", "new_record", "n_states"]


def n_states(n_hand: int) -> int:
    """Length of the state vector for a hand-arm model with ``n_hand`` coordinates."""
    return N_TOOL_STATES + 2 * n_hand


def new_record(
    n_states_: int,
    *,
    first_sample_s: float,
    sample_step_s: float,
    samples: int,
    count_from_s: float,
    max_onsets: int,
    peak_rows: int = 1,
) -> Record:
    """An empty :class:`Record` for ``samples`` samples of an ``n_states_`` state, its
    extremes kept in ``peak_rows`` equal slices of the counted span."""
    peaks = np.full((peak_rows, Peak.SIZE), np.inf)
    peaks[:, [Peak.BIT_ACC_MAX, Peak.BODY_ACC_MAX, Peak.CUTTING_MAX]] = -np.inf
    return Record(
        float(first_sample_s),
        float(sample_step_s),
        np.empty((n_states_, samples)),
        np.empty((n_states_, samples)),
        np.empty((AUX_SIZE, samples)),
        float(count_from_s),
        np.zeros(max_onsets),
        np.zeros(max_onsets),
        peaks,
        np.zeros(Counter.SIZE),
    )


# ------------------------------------------------------------------ packing
#: Entries of :class:`P` that :func:`pack_model` computes (every other entry is filled
#: from the declared field whose ``kernel`` names it).
DERIVED_ENTRIES = {
    "OMEGA": "crank speed [rad/s] from tool.speed_bpm",
    "CRANK_PHASE": "crank angle at t = 0 [rad]",
    "A_UH": "total orifice area [m^2] = orifice_count * pi D_UH^2 / 4",
    "M_C": "tool-body mass plus the hand's contact (tissue) mass [kg]",
    "BODY_MASS_ONLY": "tool-body mass alone, for its weight [kg]",
    "F_PUSH": "net static push of the hand [N]",
    "HANDLE_REF": "absolute body position where the hand's deviation is zero [m]",
    "PISTON_RUNNING": "1: the crank turns; 0 stops the piston (checks)",
    "N_HAND": "number of internal hand-arm coordinates",
    "SPIN_UP_S": "crank-speed ramp from rest [s] (0 here; set for a spin-up start)",
    "KAPPA": "(gamma - 1)/gamma of the nozzle law [-]",
    "INV_GAMMA": "1/gamma [-]",
    "FLOW_SPEED_FACTOR": "2/kappa of the nozzle law [-]",
    "CRITICAL_RATIO": "pressure ratio of a sonic throat, (2/(gamma + 1))^(1/kappa) [-]",
    "CRITICAL_RATIO_POW_KAPPA": "CRITICAL_RATIO^kappa [-]",
    "CRITICAL_RATIO_POW_INV_GAMMA": "CRITICAL_RATIO^(1/gamma) [-]",
    "INV_M_C": "1/M_C [1/kg]",
    "INV_M_S": "1/M_S [1/kg]",
    "INV_M_B": "1/M_B [1/kg]",
    "INV_M_T": "1/M_T [1/kg]",
    "INV_C_P": "1/C_P [m/(N s)]",
}


def _declared_entries() -> dict[str, tuple[type, str]]:
    """``{P entry: (parameter class, field)}`` of the declared tool and workpiece fields."""
    entries: dict[str, tuple[type, str]] = {}
    for cls in (ToolParameters, WorkpieceParameters):
        for name, quantity in quantities(cls).items():
            if quantity.kernel is not None:
                entries[quantity.kernel] = (cls, name)
    return entries


_DECLARED = _declared_entries()
_missing = {e.name for e in P if e is not P.SIZE} - set(_DECLARED) - set(DERIVED_ENTRIES)
_double = set(_DECLARED) & set(DERIVED_ENTRIES)
_unknown = set(_DECLARED) - {e.name for e in P}
if _missing or _double or _unknown:  # pragma: no cover - a layout error, found at import
    raise ImportError(f"kernel layout: P entries without a source {sorted(_missing)}, "
                      f"filled twice {sorted(_double)}, unknown {sorted(_unknown)}")


def _pack_nozzle_constants(p: np.ndarray) -> None:
    """The constants of the nozzle law (Wang 2014, Eqs. 3.16-3.17) from ``p[P.GAMMA]``,
    each by the expression the kernel used to evaluate on every call (Python floats and
    the C library's ``pow``: the same bits)."""
    gamma = float(p[P.GAMMA])
    kappa = (gamma - 1.0) / gamma
    critical = (2.0 / (gamma + 1.0)) ** (1.0 / kappa)
    p[P.KAPPA] = kappa
    p[P.INV_GAMMA] = 1.0 / gamma
    p[P.FLOW_SPEED_FACTOR] = 2.0 / kappa
    p[P.CRITICAL_RATIO] = critical
    p[P.CRITICAL_RATIO_POW_KAPPA] = critical**kappa
    p[P.CRITICAL_RATIO_POW_INV_GAMMA] = critical ** (1.0 / gamma)


def pack_model(
    tool: ToolParameters,
    workpiece: WorkpieceParameters,
    hand: HandArmModel,
    *,
    handle_reference_m: float,
    crank_phase_rad: float = 0.0,
    piston_running: bool = True,
) -> Model:
    """Flatten the model into a kernel :class:`Model` (C-contiguous float64 arrays).

    Every declared tool and workpiece field with a ``kernel`` entry is copied in; the
    :data:`DERIVED_ENTRIES` are computed here.
    """
    p = np.zeros(P.SIZE)
    groups = {ToolParameters: tool, WorkpieceParameters: workpiece}
    for entry, (cls, name) in _DECLARED.items():
        p[P[entry]] = float(getattr(groups[cls], name))
    p[P.OMEGA] = tool.crank_speed_rad_s
    p[P.CRANK_PHASE] = crank_phase_rad
    p[P.A_UH] = orifice_area_m2(tool)
    # a flexible handle (models/handle.py) takes its mass from the body's
    p[P.M_C] = tool.mass_body_kg - tool.handle_mass_kg + hand.contact_mass_kg
    p[P.BODY_MASS_ONLY] = tool.mass_body_kg
    p[P.F_PUSH] = hand.push_n
    p[P.HANDLE_REF] = handle_reference_m
    p[P.PISTON_RUNNING] = float(piston_running)
    _pack_nozzle_constants(p)
    for inverse, entry in ((P.INV_M_C, P.M_C), (P.INV_M_S, P.M_S), (P.INV_M_B, P.M_B),
                           (P.INV_M_T, P.M_T), (P.INV_C_P, P.C_P)):
        p[inverse] = 1.0 / p[entry]
    n = len(hand.coordinate_names)
    p[P.N_HAND] = n
    return Model(p, hand_coupling(hand))


def hand_coupling(hand: HandArmModel) -> np.ndarray:
    """The kernel's hand-arm coupling (:attr:`~hammerstudy.kernel.hammer.Model.hand_coupling`).

    With ``x = [z_C - z_ref, q]``, ``v = [dz_C/dt, dq/dt]`` and the hand's (n+1)x(n+1)
    stiffness K and damping C (index 0 the handle) and n x n mass matrix M (Ch. 2):
    ``F_dh = -(K[0] . x + C[0] . v)`` and ``M q'' = -(K[1:] . x + C[1:] . v)``, so
    row j of the coupling holds the coefficients of ``x_j`` (rows 0..n) and of ``v_j``
    (rows n+1..2n+1) in ``[F_dh, q'']``. ``M^-1`` is folded in here, once per run, so
    the right-hand side spends one multiply-add per coefficient; the products are
    summed with ``math.fsum`` (correctly rounded, whatever the order).
    """
    n = len(hand.coordinate_names)
    k = np.asarray(hand.stiffness_matrix, dtype=np.float64).reshape(n + 1, n + 1)
    c = np.asarray(hand.damping_matrix, dtype=np.float64).reshape(n + 1, n + 1)
    minv = np.linalg.inv(hand.mass_matrix) if n else np.zeros((0, 0))
    coupling = np.zeros((2 * n + 2, n + 1))
    for j in range(n + 1):
        coupling[j, 0] = -k[0, j]
        coupling[n + 1 + j, 0] = -c[0, j]
        for i in range(n):
            coupling[j, 1 + i] = -math.fsum(minv[i, m] * k[1 + m, j] for m in range(n))
            coupling[n + 1 + j, 1 + i] = -math.fsum(minv[i, m] * c[1 + m, j]
                                                    for m in range(n))
    return coupling
