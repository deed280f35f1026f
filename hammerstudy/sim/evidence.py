"""What an orbit label rests on, and whether it is borderline.

Every orbit label (:data:`hammerstudy.sim.orbit.ORBITS`) is decided by a statistic
against a threshold: the largest Floquet modulus against 1 (``periodic`` or
``unstable``), the measured period's closure against ``3 sim.orbit_tolerance``
(``periodic`` or ``not_converged``), the largest Lyapunov exponent against its
threshold (``chaotic`` or ``quasi_periodic``), the leak balance of a sealed, leak-free
chamber (``neutral``); ``aperiodic`` (no Lyapunov estimate) rests on the search alone:
no stable period, the closest repeat no longer improving. Each statistic is an estimate
with an error, and a label whose statistic lies within its own error of the threshold
is **borderline**: another tolerance or a longer run may give the other label, while
the metrics agree within their intervals (``docs/model.md#labels-and-their-evidence``).
:func:`orbit_evidence` says which statistic decided, its value and error, the
threshold, and whether the row is borderline.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .orbit import NEUTRAL_MODES, RECHECK_SLACK, SteadyState
from .shooting import scaled_norm

__all__ = ["LabelEvidence", "orbit_evidence", "LYAPUNOV_MARGIN", "CLOSURE_MARGIN",
           "HALVING_MARGIN", "MODULUS_MARGIN", "NEAR_ORBIT_FACTOR"]

#: A Lyapunov label is borderline within this many half-widths of its decision boundary
#: (``exponent = threshold + half-width``: chaotic above it).
LYAPUNOV_MARGIN = 1.0
#: A periodic orbit whose measured period closes to within this fraction of its
#: threshold (``3 sim.orbit_tolerance``) is borderline against ``not_converged``.
CLOSURE_MARGIN = 0.5
#: An orbit of period k whose sections d apart (d a proper divisor of k) all lie within
#: this many closure thresholds of each other is borderline against period d (near a
#: doubling).
HALVING_MARGIN = 3.0
#: The smallest error a Floquet modulus is credited with: an estimate from seven
#: iterates cannot tell 0.96 from 1.0, and an orbit that close to losing its stability
#: contracts so slowly (0.95 a map) that the tolerance decides where its search ends.
MODULUS_MARGIN = 0.05
#: A shot at another period (not a divisor or a multiple of the orbit's) whose residual
#: came within this many orbit tolerances of converging passed near that orbit: the
#: basin the transient ends in may then move with the tolerance.
NEAR_ORBIT_FACTOR = 10.0


@dataclass(frozen=True)
class LabelEvidence:
    """Whether a row's orbit label is borderline, and what decided it (one line)."""

    borderline: bool
    text: str


def _modulus_evidence(steady: SteadyState, *, exclude_neutral: bool) -> tuple[bool, str]:
    """The largest Floquet modulus against 1 (and a multiplier near -1, a doubling)."""
    multipliers = np.asarray(steady.floquet_multipliers)
    if exclude_neutral and multipliers.size:  # the sealed family's own multipliers at +1
        at_one = np.argsort(np.abs(multipliers - 1.0))[:NEUTRAL_MODES]
        multipliers = np.delete(multipliers, at_one)
    error = steady.multiplier_error
    if not multipliers.size:
        return False, "no multiplier stands out of the map's noise"
    modulus = float(np.abs(multipliers).max())
    err = error if math.isfinite(error) else 0.0
    side = "<" if modulus < 1.0 else ">="
    text = f"max |mu| {modulus:.3f} ± {err:.2g} {side} 1"
    borderline = abs(modulus - 1.0) <= max(err, MODULUS_MARGIN)
    flip = multipliers[np.argmin(np.abs(multipliers + 1.0))]
    if abs(flip + 1.0) <= max(err, MODULUS_MARGIN):
        borderline = True
        text += f"; a multiplier {flip.real:.3f}{flip.imag:+.3f}j within its error of -1"
    return borderline, text


def _passed_near(steady: SteadyState, orbit_tolerance: float) -> list[str]:
    """What the search saw of other attractors on its way: a shot at another period
    that came close to converging, an unstable orbit, a non-periodic transient, a
    sealed state the leak drift left."""
    seen: list[str] = []
    closest: dict[int, float] = {}  # period -> the closest a failed shot came
    k = steady.period_revs
    for shot in steady.shots:
        # a shot at a divisor or a multiple of the period meets the same orbit (the
        # half-period test above judges a divisor)
        related = k > 0 and (k % shot.period_revs == 0 or shot.period_revs % k == 0)
        if related and steady.orbit != "unstable":
            continue
        if shot.converged and shot.max_modulus >= 1.0 and steady.orbit != "unstable":
            seen.append(f"an unstable period-{shot.period_revs} orbit nearby "
                        f"(|mu| {shot.max_modulus:.2f})")
        elif not shot.converged and shot.residual <= NEAR_ORBIT_FACTOR * orbit_tolerance:
            closest[shot.period_revs] = min(closest.get(shot.period_revs, math.inf),
                                            shot.residual)
    seen += [f"the transient passed within {residual:.2g} of a period-{k} orbit"
             for k, residual in sorted(closest.items())]
    if steady.nonperiodic_transient_revs:
        seen.append(f"reached after a non-periodic transient of "
                    f"{steady.nonperiodic_transient_revs} revolutions")
    selection = steady.sealed_selection
    if selection is not None and selection.cycles:
        seen.append("no sealed member balances the leak: it would cycle through refills")
    return list(dict.fromkeys(seen))


def orbit_evidence(steady: SteadyState, *, orbit_tolerance: float,
                   weights: np.ndarray, lyapunov_threshold_1_s: float) -> LabelEvidence:
    """The evidence for ``steady``'s orbit label (module docstring), and what the search
    saw of other attractors on its way: a row whose attractor may move with the
    tolerance is borderline too.

    ``weights`` are the kernel's norm weights at the orbit (for the half-period
    distance); ``lyapunov_threshold_1_s`` the exponent an interval must clear to count
    as non-zero [1/s]."""
    label = _label_evidence(steady, orbit_tolerance=orbit_tolerance, weights=weights,
                            lyapunov_threshold_1_s=lyapunov_threshold_1_s)
    seen = _passed_near(steady, orbit_tolerance)
    if not seen:
        return label
    return LabelEvidence(True, label.text + "; " + "; ".join(seen))


def _label_evidence(steady: SteadyState, *, orbit_tolerance: float,
                    weights: np.ndarray, lyapunov_threshold_1_s: float) -> LabelEvidence:
    """The label's own statistic against its threshold."""
    orbit = steady.orbit
    if orbit in ("periodic", "neutral"):
        threshold = RECHECK_SLACK * orbit_tolerance
        borderline, text = _modulus_evidence(steady, exclude_neutral=orbit == "neutral")
        text += f"; closes to {steady.residual:.2g} <= {threshold:.2g}"
        if steady.residual > CLOSURE_MARGIN * threshold:
            borderline = True
        k = steady.period_revs
        for d in (d for d in range(1, k) if k % d == 0 and steady.sections.shape[0] > d):
            apart = max(scaled_norm(steady.sections[j + d] - steady.sections[j], weights)
                        for j in range(steady.sections.shape[0] - d))
            if apart <= HALVING_MARGIN * threshold:
                borderline = True
                text += f"; sections {d} apart within {apart:.2g} (near period {d})"
                break
        selection = steady.sealed_selection
        if orbit == "neutral":
            if selection is None:
                return LabelEvidence(True, "sealed family member set by the start; " + text)
            F = selection.drift_per_m2_s
            lead = (f"leak balance: net flows {F[0]:.3g}, {F[1]:.3g} /(s m²) at "
                    f"{selection.air_mass_mg:.3f} mg")
            if not selection.balanced or selection.left_family:
                borderline = True
                lead = "leak balance not reached: " + lead
            return LabelEvidence(borderline, f"{lead}; {text}")
        return LabelEvidence(borderline, text)
    if orbit == "unstable":
        borderline, text = _modulus_evidence(steady, exclude_neutral=False)
        return LabelEvidence(borderline, f"period {steady.period_revs} orbit: {text}")
    if orbit in ("chaotic", "quasi_periodic", "aperiodic"):
        run = steady.long_run
        lyapunov = None if run is None else run.lyapunov
        if orbit == "aperiodic":  # no exponent: what decided is the search's end alone
            borderline, text = False, ("no stable period: the closest repeat stopped "
                                       "improving; chaos or a torus not told apart (no "
                                       "Lyapunov estimate)")
        elif lyapunov is None:
            return LabelEvidence(True, "no Lyapunov estimate")
        else:
            exponent, half = lyapunov.exponent_1_s, lyapunov.half_width_1_s
            boundary = lyapunov_threshold_1_s + half
            side = ">" if exponent > boundary else "<="
            borderline = abs(exponent - boundary) <= LYAPUNOV_MARGIN * half
            text = (f"Lyapunov exponent {exponent:.3g} ± {half:.2g} /s {side} "
                    f"{lyapunov_threshold_1_s:.3g} /s + its half-width")
        selection = steady.sealed_selection
        if selection is not None and not selection.left_family:
            text += "; sealed: " + ("leak balance within its noise" if selection.balanced
                                    else "leak balance not reached")
            borderline = borderline or not selection.balanced
        return LabelEvidence(borderline, text)
    if orbit == "not_converged":
        reason = steady.note.split(";")[0] if steady.note else "not converged"
        return LabelEvidence(True, f"undecided: {reason}")
    return LabelEvidence(True, f"unknown label {orbit!r}")
