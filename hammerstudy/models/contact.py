"""Linear spring–damper contact pairs: identification from duration and restitution.

Wang (2014), §3.5 and §3.7.1, Eqs. 3.30–3.38 and 3.45–3.52, after Rajalingham &
Rakheja (2000). Two rigid bodies A (approaching at ``V_app``) and B meet through a
Kelvin–Voigt element ``F = K x + C ẋ``; the deformation ``x = x_A − x_B`` obeys
``m ẍ + C ẋ + K x = 0`` with the equivalent mass ``m = m_A m_B / (m_A + m_B)``
(Eq. 3.32), ``x(0) = 0``, ``ẋ(0) = V_app``.

When does the impact end? Two definitions are offered (``contact_end``):

``"force_zero"`` (default)
    The contact force ``K x + C ẋ`` (equivalently ``ẍ``) returns to zero: a
    unilateral contact cannot pull, so the bodies separate there, with ``x > 0``
    still. This is the thesis's identification (Eq. 3.36, "the acceleration …
    diminishes to zero at the end of the impact"). With ``ζ = cos α`` (under-damped):
    ``τ = 2α / (ω_n sin α)`` (Eq. 3.36), ``ε = exp(−2α / tan α)`` (Eq. 3.38);
    over-damped (``ζ = cosh α``): ``τ = 2α / (ω_n sinh α)``, ``ε = exp(−2α / tanh α)``.
    It reproduces Table 3.4 (K_SB 10646.4 kN/m, C_SB 33.9 N·s/m, …) from Tables
    3.3 and 3.5.
``"deformation_zero"``
    The deformation returns to zero (the gate of Eqs. 3.42–3.44 used in the hammer
    model, under which the element pulls briefly at the end): ``τ = π/ω_d``,
    ``ε = exp(−π / tan α)``; under-damped only. The thesis's *simulated* durations of
    Table 3.5 for the two metal pairs (3.03e-4, 4.55e-4 s) are this time; for the
    bolt–body pair it gives 1.74 ms against the printed 1.59 ms, which neither
    definition reproduces.

In both, ``K = m ω_n²`` (Eq. 3.47) and ``C = 2 m ω_n ζ = −2 m ln ε / τ`` (Eq. 3.46).
The thesis's error minimisation (Eqs. 3.49–3.52) is replaced by a bracketed root
find for ``α`` (``brentq``); the closed form is solved exactly instead.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from .validation import check_range

__all__ = [
    "CONTACT_ENDS",
    "FreeImpactResult",
    "equivalent_mass",
    "identify_contact",
    "contact_response",
    "simulate_free_impact",
]

CONTACT_ENDS = ("force_zero", "deformation_zero")
"""Accepted values of ``contact_end``; see the module docstring."""

_SMALL_ALPHA = 1e-6  # below it, use series for α/tan α, α/sin α (critical damping)


# --------------------------------------------------------------------------- validation
def _positive(value, name: str) -> float:
    return check_range(name, value, low=0.0)


def _non_negative(value, name: str) -> float:
    return check_range(name, value, low=0.0, open_low=False)


def _restitution(value) -> float:
    number = float(value)
    if not (math.isfinite(number) and 0.0 < number < 1.0):
        raise ValueError(f"restitution = {value!r} is out of range: must be in (0, 1)")
    return number


def _contact_end(value: str) -> str:
    if value not in CONTACT_ENDS:
        raise ValueError(f"contact_end = {value!r} is not supported: must be one of {CONTACT_ENDS}")
    return value


def equivalent_mass(m_a_kg: float, m_b_kg: float) -> float:
    """Equivalent mass ``m = m_A m_B / (m_A + m_B)`` [kg], Wang (2014) Eq. 3.32.

    Parameters
    ----------
    m_a_kg, m_b_kg : float
        Masses of the two bodies [kg], > 0.

    Returns
    -------
    float
        Equivalent mass [kg].
    """
    mass_a = _positive(m_a_kg, "m_a_kg")
    mass_b = _positive(m_b_kg, "m_b_kg")
    return mass_a * mass_b / (mass_a + mass_b)


# --------------------------------------------------------------------------- closed form
def _alpha_over_tan(alpha: float, overdamped: bool) -> float:
    """α/tan α (under-damped) or α/tanh α (over-damped), with the α → 0 series."""
    if alpha < _SMALL_ALPHA:
        return 1.0 + alpha * alpha / 3.0 if overdamped else 1.0 - alpha * alpha / 3.0
    return alpha / math.tanh(alpha) if overdamped else alpha / math.tan(alpha)


def _alpha_over_sin(alpha: float, overdamped: bool) -> float:
    """α/sin α (under-damped) or α/sinh α (over-damped), with the α → 0 series."""
    if alpha < _SMALL_ALPHA:
        return 1.0 - alpha * alpha / 6.0 if overdamped else 1.0 + alpha * alpha / 6.0
    return alpha / math.sinh(alpha) if overdamped else alpha / math.sin(alpha)


def identify_contact(
    tau_s: float,
    restitution: float,
    m_a_kg: float,
    m_b_kg: float,
    contact_end: str = "force_zero",
) -> tuple[float, float]:
    """Stiffness and damping of a contact pair from its duration and restitution.

    Wang (2014), Eqs. 3.45–3.48 (solved by a bracketed root find instead of the
    error minimisation of Eqs. 3.49–3.52). For ``contact_end="force_zero"``, ``α``
    solves ``2α / tan α = −ln ε`` on (0, π/2) when ``ε > e^-2`` (under-damped), or
    ``2α / tanh α = −ln ε`` when ``ε < e^-2`` (over-damped); then
    ``ω_n = 2α / (τ sin α)`` (resp. ``sinh``), ``K = m ω_n²``, ``C = −2 m ln ε / τ``.
    For ``"deformation_zero"``: ``tan α = −π / ln ε``, ``ω_n = π / (τ sin α)``.

    Parameters
    ----------
    tau_s : float
        Impact duration τ [s], > 0.
    restitution : float
        Coefficient of restitution ε (separation / approach speed), in (0, 1).
    m_a_kg, m_b_kg : float
        Masses of the two bodies [kg], > 0.
    contact_end : {"force_zero", "deformation_zero"}
        Definition of the end of the impact (module docstring).

    Returns
    -------
    stiffness_n_per_m : float
        Contact stiffness K [N/m].
    damping_ns_per_m : float
        Contact damping C [N·s/m].
    """
    tau = _positive(tau_s, "tau_s")
    epsilon = _restitution(restitution)
    mass = equivalent_mass(m_a_kg, m_b_kg)
    _contact_end(contact_end)
    log_restitution = math.log(epsilon)  # < 0

    if contact_end == "deformation_zero":
        alpha = math.atan2(math.pi, -log_restitution)
        natural_frequency = math.pi / (tau * math.sin(alpha))
    else:
        target = -0.5 * log_restitution  # α / tan α (or α / tanh α) must equal this
        if target == 1.0:  # critical damping
            alpha, overdamped = 0.0, False
        else:
            overdamped = target > 1.0
            upper = max(2.0, target + 1.0) if overdamped else 0.5 * math.pi
            alpha = brentq(
                lambda a: _alpha_over_tan(a, overdamped) - target,
                0.0,
                upper,
                xtol=1e-15,
                rtol=4.0 * np.finfo(float).eps,
                maxiter=200,
            )
        natural_frequency = 2.0 * _alpha_over_sin(alpha, overdamped) / tau
    stiffness = mass * natural_frequency**2
    damping = -2.0 * mass * log_restitution / tau
    return stiffness, damping


def contact_response(
    stiffness_n_per_m: float,
    damping_ns_per_m: float,
    m_a_kg: float,
    m_b_kg: float,
    contact_end: str = "force_zero",
) -> tuple[float, float]:
    """Impact duration and restitution of a linear contact pair (closed form).

    Wang (2014), Eqs. 3.36 and 3.38 (``"force_zero"``; the inverse of
    :func:`identify_contact`), or the deformation-zero end (module docstring).

    Parameters
    ----------
    stiffness_n_per_m : float
        Contact stiffness K [N/m], > 0.
    damping_ns_per_m : float
        Contact damping C [N·s/m], >= 0 (for ``"deformation_zero"``, below critical).
    m_a_kg, m_b_kg : float
        Masses of the two bodies [kg], > 0.
    contact_end : {"force_zero", "deformation_zero"}
        Definition of the end of the impact.

    Returns
    -------
    tau_s : float
        Impact duration τ [s].
    restitution : float
        Coefficient of restitution ε.
    """
    stiffness = _positive(stiffness_n_per_m, "stiffness_n_per_m")
    damping = _non_negative(damping_ns_per_m, "damping_ns_per_m")
    mass = equivalent_mass(m_a_kg, m_b_kg)
    _contact_end(contact_end)
    natural_frequency = math.sqrt(stiffness / mass)
    critical = 2.0 * math.sqrt(stiffness * mass)
    zeta = damping / critical
    overdamped = zeta > 1.0
    if overdamped:
        alpha = math.acosh(zeta)
    else:
        # α = arccos ζ, from sin α = sqrt(1 − ζ²) for accuracy near ζ = 0
        alpha = math.atan2(math.sqrt(max(0.0, (1.0 - zeta) * (1.0 + zeta))), zeta)

    if contact_end == "deformation_zero":
        if zeta >= 1.0:
            raise ValueError(
                f"damping_ns_per_m = {damping_ns_per_m!r} is out of range for "
                f"contact_end='deformation_zero': must be < critical damping "
                f"2·sqrt(K m) = {critical!r} N·s/m (the deformation never returns to zero)"
            )
        sin_alpha = math.sin(alpha)
        tau = math.pi / (natural_frequency * sin_alpha)
        return tau, math.exp(-math.pi * zeta / sin_alpha)

    tau = 2.0 * _alpha_over_sin(alpha, overdamped) / natural_frequency
    restitution = math.exp(-2.0 * _alpha_over_tan(alpha, overdamped))
    return tau, restitution


# --------------------------------------------------------------------------- simulation
@dataclass(frozen=True, eq=False)
class FreeImpactResult:
    """Numerically integrated free impact of two bodies through a linear contact.

    Attributes
    ----------
    duration_s : float
        Contact duration τ [s] (end as set by ``compression_only``).
    peak_deformation_m : float
        Largest deformation x = x_A − x_B [m].
    separation_speed_m_s : float
        Relative separation speed −ẋ(τ) [m/s].
    restitution : float
        ``separation_speed_m_s / approach_speed_m_s``.
    approach_speed_m_s : float
        Initial relative (approach) speed [m/s]; body A moves, B is at rest.
    time_s : numpy.ndarray
        Time from first contact [s].
    deformation_m : numpy.ndarray
        Deformation x [m].
    deformation_rate_m_s : numpy.ndarray
        ẋ [m/s].
    velocity_a_m_s, velocity_b_m_s : numpy.ndarray
        Absolute velocities of bodies A and B [m/s] (positive toward B).
    contact_force_n : numpy.ndarray
        Contact force on B (compression positive) [N].
    """

    duration_s: float
    peak_deformation_m: float
    separation_speed_m_s: float
    restitution: float
    approach_speed_m_s: float
    time_s: np.ndarray
    deformation_m: np.ndarray
    deformation_rate_m_s: np.ndarray
    velocity_a_m_s: np.ndarray
    velocity_b_m_s: np.ndarray
    contact_force_n: np.ndarray


def simulate_free_impact(
    stiffness_n_per_m: float,
    damping_ns_per_m: float,
    m_a_kg: float,
    m_b_kg: float,
    approach_speed_m_s: float = 5.0,
    compression_only: bool = True,
) -> FreeImpactResult:
    """Integrate the free impact of bodies A and B numerically (Wang 2014, §3.7.2).

    The two-body equations ``m_A ẍ_A = −F``, ``m_B ẍ_B = F`` are integrated with
    ``scipy.integrate.solve_ivp`` (DOP853, rtol 1e-12) and event location — an
    independent check of the closed form of :func:`contact_response`.

    Parameters
    ----------
    stiffness_n_per_m : float
        Contact stiffness K [N/m], > 0.
    damping_ns_per_m : float
        Contact damping C [N·s/m], >= 0.
    m_a_kg, m_b_kg : float
        Masses [kg], > 0; A approaches B, which is at rest.
    approach_speed_m_s : float
        Initial speed of A toward B [m/s], > 0 (thesis: 5 m/s).
    compression_only : bool
        True: the contact force cannot pull, ``F = max(0, K x + C ẋ)``; the impact
        ends when it returns to zero (separation) — the ``"force_zero"`` end used to
        identify Table 3.4. False: ``F = K x + C ẋ`` while ``x > 0`` (the gate of
        Eqs. 3.42–3.44), which may pull near the end; the impact ends when ``x``
        returns to zero (``"deformation_zero"``).

    Returns
    -------
    FreeImpactResult
    """
    stiffness = _positive(stiffness_n_per_m, "stiffness_n_per_m")
    damping = _non_negative(damping_ns_per_m, "damping_ns_per_m")
    mass_a = _positive(m_a_kg, "m_a_kg")
    mass_b = _positive(m_b_kg, "m_b_kg")
    speed = _positive(approach_speed_m_s, "approach_speed_m_s")
    mass = mass_a * mass_b / (mass_a + mass_b)
    if not compression_only and damping >= 2.0 * math.sqrt(stiffness * mass):
        raise ValueError(
            f"damping_ns_per_m = {damping_ns_per_m!r} is out of range for "
            "compression_only=False: must be below critical damping 2·sqrt(K m) "
            f"= {2.0 * math.sqrt(stiffness * mass)!r} N·s/m"
        )

    def contact_force(state):
        deformation = state[0] - state[2]
        rate = state[1] - state[3]
        force = stiffness * deformation + damping * rate
        return max(force, 0.0) if compression_only else force

    def rhs(_t, state):
        # K x + C xdot unclipped even where the force cannot pull: the integration ends
        # at its first zero (compression_only), and it is positive until then. Clipped,
        # the step that crosses the end integrates past the kink of max(0, .) and the
        # end, located on that step's interpolant, misses by up to ~1e-7 in the
        # restitution (e = 0.456, masses 2 and 1 kg: 1.3e-7; unclipped ~1e-13)
        force = stiffness * (state[0] - state[2]) + damping * (state[1] - state[3])
        return [state[1], -force / mass_a, state[3], force / mass_b]

    def end_of_contact(_t, state):
        if compression_only:
            return stiffness * (state[0] - state[2]) + damping * (state[1] - state[3])
        return state[0] - state[2]

    end_of_contact.terminal = True
    end_of_contact.direction = -1.0

    def peak_of_deformation(_t, state):
        return state[1] - state[3]

    peak_of_deformation.direction = -1.0

    period_scale_s = math.pi * math.sqrt(mass / stiffness)
    time_end_s = 50.0 * (period_scale_s + damping / stiffness)
    length_scale_m = speed * period_scale_s
    solution = solve_ivp(
        rhs,
        (0.0, time_end_s),
        [0.0, speed, 0.0, 0.0],
        method="DOP853",
        rtol=1e-12,
        atol=[1e-12 * length_scale_m, 1e-12 * speed] * 2,
        max_step=period_scale_s / 400.0,
        events=(end_of_contact, peak_of_deformation),
    )
    if solution.status != 1 or solution.t_events[0].size == 0:
        raise RuntimeError(
            f"free impact did not end within {time_end_s:.3g} s ({solution.message})"
        )
    end_state = solution.y_events[0][0]
    peak_states = solution.y_events[1]
    deformation = solution.y[0] - solution.y[2]
    peak_deformation = (
        float(np.max(peak_states[:, 0] - peak_states[:, 2]))
        if peak_states.size
        else float(np.max(deformation))
    )
    separation_speed = float(end_state[3] - end_state[1])
    forces = np.array([contact_force(state) for state in solution.y.T])
    return FreeImpactResult(
        duration_s=float(solution.t_events[0][0]),
        peak_deformation_m=peak_deformation,
        separation_speed_m_s=separation_speed,
        restitution=separation_speed / speed,
        approach_speed_m_s=speed,
        time_s=solution.t,
        deformation_m=deformation,
        deformation_rate_m_s=solution.y[1] - solution.y[3],
        velocity_a_m_s=solution.y[1],
        velocity_b_m_s=solution.y[3],
        contact_force_n=forces,
    )
