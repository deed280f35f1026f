"""Compiled integrators: adaptive Dormand-Prince 5(4) with dense output and
switch location, and fixed-step classical RK4 as a cross-check.

Both take the flat arrays of :mod:`hammerstudy.kernel.hammer`, write the state, its
derivative and the auxiliary outputs on a fixed sampling grid (channel-major arrays,
``(channels, samples)``, so that reductions read contiguous channels), and return a status
code (:data:`STATUS`). References: Dormand & Prince (1980), *J. Comput. Appl. Math.*
6, 19-26; dense output and step control after Hairer, Nørsett & Wanner, *Solving
Ordinary Differential Equations I*, 2nd ed. (1993), §II.4-II.6 (DOPRI5).
"""

from __future__ import annotations

import math
from enum import IntEnum

import numba as nb
import numpy as np

from .hammer import N_JUMP_SWITCHES, N_SWITCHES, N_TOOL_STATES, A, S, rhs, switches

AUX_SIZE = int(A.SIZE)

__all__ = ["STATUS", "STAT", "PEAK", "integrate_dopri5", "integrate_rk4"]

#: Return codes of the integrators.
STATUS = {
    0: "ok",
    1: "non-physical state (chamber length <= 0 or pressure/density <= 0)",
    2: "state became NaN or infinite",
    3: "step limit reached",
    4: "step size underflow",
}


class STAT(IntEnum):
    """Indices of the integrator statistics array."""

    ACCEPTED = 0
    REJECTED = 1
    RHS_CALLS = 2
    STRIKER_BOLT_ONSETS = 3
    BOLT_BIT_ONSETS = 4
    BOLT_BODY_ONSETS = 5
    T_STOP = 6
    EVENT_RETRIES = 7
    SIZE = 8


class PEAK(IntEnum):
    """Indices of the extrema tracked over the measured window (``peaks`` array)."""

    BIT_ACC_MAX = 0
    BIT_ACC_MIN = 1
    BODY_ACC_MAX = 2
    BODY_ACC_MIN = 3
    CUTTING_MAX = 4
    SIZE = 5


@nb.njit(cache=True, inline="always")
def _track_peaks(dy, aux, peaks):
    a = dy[S.V_BIT]
    if a > peaks[PEAK.BIT_ACC_MAX]:
        peaks[PEAK.BIT_ACC_MAX] = a
    if a < peaks[PEAK.BIT_ACC_MIN]:
        peaks[PEAK.BIT_ACC_MIN] = a
    a = dy[S.V_BODY]
    if a > peaks[PEAK.BODY_ACC_MAX]:
        peaks[PEAK.BODY_ACC_MAX] = a
    if a < peaks[PEAK.BODY_ACC_MIN]:
        peaks[PEAK.BODY_ACC_MIN] = a
    if aux[A.F_CUTTING] > peaks[PEAK.CUTTING_MAX]:
        peaks[PEAK.CUTTING_MAX] = aux[A.F_CUTTING]


# Dormand-Prince 5(4) tableau
C2, C3, C4, C5 = 1.0 / 5.0, 3.0 / 10.0, 4.0 / 5.0, 8.0 / 9.0
A21 = 1.0 / 5.0
A31, A32 = 3.0 / 40.0, 9.0 / 40.0
A41, A42, A43 = 44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0
A51, A52, A53, A54 = 19372.0 / 6561.0, -25360.0 / 2187.0, 64448.0 / 6561.0, -212.0 / 729.0
A61, A62, A63, A64, A65 = (
    9017.0 / 3168.0,
    -355.0 / 33.0,
    46732.0 / 5247.0,
    49.0 / 176.0,
    -5103.0 / 18656.0,
)
A71, A73, A74, A75, A76 = 35.0 / 384.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0, 11.0 / 84.0
E1, E3, E4, E5, E6, E7 = (
    71.0 / 57600.0,
    -71.0 / 16695.0,
    71.0 / 1920.0,
    -17253.0 / 339200.0,
    22.0 / 525.0,
    -1.0 / 40.0,
)
D1, D3, D4, D5, D6, D7 = (
    -12715105075.0 / 11282082432.0,
    87487479700.0 / 32700410799.0,
    -10690763975.0 / 1880347072.0,
    701980252875.0 / 199316789632.0,
    -1453857185.0 / 822651844.0,
    69997945.0 / 29380423.0,
)


@nb.njit(cache=True, inline="always")
def _dense(r1, r2, r3, r4, r5, theta, out):
    t1 = 1.0 - theta
    for i in range(out.shape[0]):
        out[i] = r1[i] + theta * (r2[i] + t1 * (r3[i] + theta * (r4[i] + t1 * r5[i])))


@nb.njit(cache=True, inline="always")
def _count_onsets(sw_old, sw_new, t_new, onset_times, stats):
    if sw_old[0] <= 0.0 < sw_new[0]:
        k = int(stats[STAT.STRIKER_BOLT_ONSETS])
        if k < onset_times.shape[0]:
            onset_times[k] = t_new
        stats[STAT.STRIKER_BOLT_ONSETS] += 1.0
    if sw_old[1] <= 0.0 < sw_new[1]:
        stats[STAT.BOLT_BIT_ONSETS] += 1.0
    if sw_old[2] <= 0.0 < sw_new[2]:
        stats[STAT.BOLT_BODY_ONSETS] += 1.0


@nb.njit(cache=True)
def _sample(t, y, p, minv, hk, hc, j, out_y, out_dy, out_aux, dy, aux, work):
    rhs(t, y, p, minv, hk, hc, dy, aux, work)
    for i in range(y.shape[0]):
        out_y[i, j] = y[i]
        out_dy[i, j] = dy[i]
    for i in range(aux.shape[0]):
        out_aux[i, j] = aux[i]


@nb.njit(cache=True)
def integrate_dopri5(
    y0,
    t0,
    p,
    minv,
    hk,
    hc,
    rtol,
    scale,
    rel_weight,
    h_init,
    h_max,
    h_event_min,
    t_out0,
    dt_out,
    out_y,
    out_dy,
    out_aux,
    t_count0,
    max_steps,
    onset_times,
    peaks,
    stats,
):
    """Integrate from ``t0`` to the last sample time ``t_out0 + (n_out - 1) dt_out``.

    Error control: ``err = rms(e_i / (rtol (scale_i + rel_weight_i max|y_i|)))``.
    A step over which a switching function changes sign is shortened to end just
    before the first change (located on the dense output by Illinois regula falsi),
    which is then crossed by a step of at most ``h_event_min``, so contact onsets and
    releases and the orifice edges are resolved rather than smeared over a long step. Onsets of the
    three contact pairs after ``t_count0`` are counted in ``stats``; the times of the
    striker-bolt onsets go to ``onset_times`` (as many as it holds).
    """
    ns = y0.shape[0]
    n_out = out_y.shape[1]
    t_end = t_out0 + (n_out - 1) * dt_out
    nhand = max(minv.shape[0], 1)
    work = np.empty(nhand)
    aux = np.empty(AUX_SIZE)
    k1 = np.empty(ns)
    k2 = np.empty(ns)
    k3 = np.empty(ns)
    k4 = np.empty(ns)  # noqa: E702
    k5 = np.empty(ns)
    k6 = np.empty(ns)
    k7 = np.empty(ns)  # noqa: E702
    ytmp = np.empty(ns)
    ynew = np.empty(ns)
    yint = np.empty(ns)  # noqa: E702
    r2 = np.empty(ns)
    r3 = np.empty(ns)
    r4 = np.empty(ns)
    r5 = np.empty(ns)  # noqa: E702
    dy = np.empty(ns)
    sw_old = np.empty(N_SWITCHES)
    sw_new = np.empty(N_SWITCHES)
    sw_mid = np.empty(N_SWITCHES)  # noqa: E702,E501

    y = y0.copy()
    t = t0
    rhs(t, y, p, minv, hk, hc, k1, aux, work)
    stats[STAT.RHS_CALLS] += 1
    switches(y, p, sw_old)
    j = 0
    while j < n_out and t_out0 + j * dt_out <= t + 1e-15:
        if abs(t_out0 + j * dt_out - t) <= 1e-15:
            _sample(t, y, p, minv, hk, hc, j, out_y, out_dy, out_aux, dy, aux, work)
        j += 1

    h = min(h_init, h_max)
    h_resume = -1.0  # step proposal saved while a step is cut short at a switch
    last_rejected = False
    err_old = 1e-4
    steps = 0
    while t < t_end:
        if steps >= max_steps:
            stats[STAT.T_STOP] = t
            return 3
        steps += 1
        if t + h > t_end:
            h = t_end - t
        if h < 1e-14:
            stats[STAT.T_STOP] = t
            return 4
        for i in range(ns):
            ytmp[i] = y[i] + h * A21 * k1[i]
        rhs(t + C2 * h, ytmp, p, minv, hk, hc, k2, aux, work)
        for i in range(ns):
            ytmp[i] = y[i] + h * (A31 * k1[i] + A32 * k2[i])
        rhs(t + C3 * h, ytmp, p, minv, hk, hc, k3, aux, work)
        for i in range(ns):
            ytmp[i] = y[i] + h * (A41 * k1[i] + A42 * k2[i] + A43 * k3[i])
        rhs(t + C4 * h, ytmp, p, minv, hk, hc, k4, aux, work)
        for i in range(ns):
            ytmp[i] = y[i] + h * (A51 * k1[i] + A52 * k2[i] + A53 * k3[i] + A54 * k4[i])
        rhs(t + C5 * h, ytmp, p, minv, hk, hc, k5, aux, work)
        for i in range(ns):
            ytmp[i] = y[i] + h * (
                A61 * k1[i] + A62 * k2[i] + A63 * k3[i] + A64 * k4[i] + A65 * k5[i]
            )
        rhs(t + h, ytmp, p, minv, hk, hc, k6, aux, work)
        for i in range(ns):
            ynew[i] = y[i] + h * (
                A71 * k1[i] + A73 * k3[i] + A74 * k4[i] + A75 * k5[i] + A76 * k6[i]
            )
        rhs(t + h, ynew, p, minv, hk, hc, k7, aux, work)
        stats[STAT.RHS_CALLS] += 6
        err = 0.0
        for i in range(ns):
            e = h * (E1 * k1[i] + E3 * k3[i] + E4 * k4[i] + E5 * k5[i] + E6 * k6[i] + E7 * k7[i])
            sc = rtol * (scale[i] + rel_weight[i] * max(abs(y[i]), abs(ynew[i])))
            err += (e / sc) ** 2
        err = math.sqrt(err / ns)
        if not (err == err):  # NaN in the trial step: treat as a failed step
            err = 1e10
        if err > 1.0:
            h *= max(0.2, 0.9 * err**-0.2)
            last_rejected = True
            stats[STAT.REJECTED] += 1
            continue

        # dense-output coefficients (also used to locate switches)
        for i in range(ns):
            r2[i] = ynew[i] - y[i]
            r3[i] = h * k1[i] - r2[i]
            r4[i] = r2[i] - h * k7[i] - r3[i]
            r5[i] = h * (
                D1 * k1[i] + D3 * k3[i] + D4 * k4[i] + D5 * k5[i] + D6 * k6[i] + D7 * k7[i]
            )
        switches(ynew, p, sw_new)
        # Locate the first switch on the dense output (Illinois regula falsi). Where the
        # right-hand side jumps (the first N_JUMP_SWITCHES: a contact releasing under
        # damper tension drops C*v to zero, the seating bushing drops the spring
        # preload) land just *before* it, since a step ending past the jump would see
        # the new branch in its last stages, and cross it with a step of at most
        # h_event_min. At a kink (orifice rims, P_UC = P_a) end just past it.
        before_first = 2.0
        after_first = 2.0
        jump_first = False
        for k in range(N_SWITCHES):
            if (sw_old[k] > 0.0) != (sw_new[k] > 0.0):
                lo, hi = 0.0, 1.0
                f_lo, f_hi = sw_old[k], sw_new[k]
                side = 0
                for _ in range(8):
                    th = (lo * f_hi - hi * f_lo) / (f_hi - f_lo)
                    _dense(y, r2, r3, r4, r5, th, yint)
                    switches(yint, p, sw_mid)
                    f_mid = sw_mid[k]
                    if (f_mid > 0.0) == (f_lo > 0.0):
                        lo, f_lo = th, f_mid
                        if side == -1:
                            f_hi *= 0.5
                        side = -1
                    else:
                        hi, f_hi = th, f_mid
                        if side == 1:
                            f_lo *= 0.5
                        side = 1
                    if (hi - lo) * h < h_event_min:
                        break
                if hi < after_first:
                    after_first = hi
                    before_first = lo
                    jump_first = k < N_JUMP_SWITCHES
        if after_first <= 1.0:
            if jump_first and before_first * h > h_event_min:
                h_cut = before_first * h
            elif jump_first:
                h_cut = after_first * h + h_event_min
            else:  # a kink, not a jump: ending just past it is accurate and cheaper
                h_cut = after_first * h * (1.0 + 1e-3) + h_event_min
            if h_cut < h * (1.0 - 1e-6) and h > 2.0 * h_event_min:
                if h_resume < 0.0:
                    h_resume = h
                h = h_cut
                stats[STAT.EVENT_RETRIES] += 1
                continue

        # accept
        for i in range(ns):
            if not (ynew[i] - ynew[i] == 0.0):
                stats[STAT.T_STOP] = t + h
                return 2
        if aux[A.NONPHYSICAL] > 0.0:  # aux holds the values at (t + h, ynew)
            stats[STAT.T_STOP] = t + h
            return 1
        t_new = t + h
        if t_new > t_count0:
            _count_onsets(sw_old, sw_new, t_new, onset_times, stats)
            # k7 and aux hold the values at the step end: steps land just before the
            # jumps, so this catches the extremes the sampling grid may fall beside
            _track_peaks(k7, aux, peaks)
        while j < n_out and t_out0 + j * dt_out <= t_new * (1.0 + 1e-15):
            tj = t_out0 + j * dt_out
            theta = (tj - t) / h
            _dense(y, r2, r3, r4, r5, theta, yint)
            _sample(tj, yint, p, minv, hk, hc, j, out_y, out_dy, out_aux, dy, aux, work)
            if tj >= t_count0:
                _track_peaks(dy, aux, peaks)
            j += 1
        stats[STAT.ACCEPTED] += 1
        t = t_new
        for i in range(ns):
            y[i] = ynew[i]
            k1[i] = k7[i]
        for k in range(N_SWITCHES):
            sw_old[k] = sw_new[k]
        # PI step-size control (Hairer, Nørsett & Wanner 1993, §IV.2; DOPRI5's beta = 0.04)
        fac = min(10.0, max(0.2, 0.9 * max(err, 1e-10) ** -0.17 * err_old**0.04))
        err_old = max(err, 1e-4)
        if last_rejected:
            fac = min(fac, 1.0)
        last_rejected = False
        h_next = h * fac
        if h_resume > 0.0:
            h_next = max(h_next, h_resume)
            h_resume = -1.0
        h = min(h_next, h_max)
    stats[STAT.T_STOP] = t
    return 0


@nb.njit(cache=True)
def integrate_rk4(
    y0,
    t0,
    p,
    minv,
    hk,
    hc,
    steps_per_sample,
    t_out0,
    dt_out,
    out_y,
    out_dy,
    out_aux,
    t_count0,
    onset_times,
    peaks,
    stats,
):
    """Classical fixed-step RK4 with step ``dt_out / steps_per_sample``.

    ``t_out0 - t0`` must be a whole number of samples. Used as a cross-check of the
    adaptive solver (the thesis integrated with 1e-6 s steps, §3.3.3).
    """
    ns = y0.shape[0]
    n_out = out_y.shape[1]
    h = dt_out / steps_per_sample
    n_lead = int(round((t_out0 - t0) / dt_out)) * steps_per_sample
    n_total = n_lead + (n_out - 1) * steps_per_sample
    nhand = max(minv.shape[0], 1)
    work = np.empty(nhand)
    aux = np.empty(AUX_SIZE)
    k1 = np.empty(ns)
    k2 = np.empty(ns)
    k3 = np.empty(ns)
    k4 = np.empty(ns)  # noqa: E702
    ytmp = np.empty(ns)
    dy = np.empty(ns)
    sw_old = np.empty(N_SWITCHES)
    sw_new = np.empty(N_SWITCHES)  # noqa: E702
    y = y0.copy()
    switches(y, p, sw_old)
    if n_lead == 0:
        _sample(t0, y, p, minv, hk, hc, 0, out_y, out_dy, out_aux, dy, aux, work)
    for step in range(n_total):
        t = t0 + step * h
        rhs(t, y, p, minv, hk, hc, k1, aux, work)
        if t >= t_count0:
            _track_peaks(k1, aux, peaks)
        for i in range(ns):
            ytmp[i] = y[i] + 0.5 * h * k1[i]
        rhs(t + 0.5 * h, ytmp, p, minv, hk, hc, k2, aux, work)
        for i in range(ns):
            ytmp[i] = y[i] + 0.5 * h * k2[i]
        rhs(t + 0.5 * h, ytmp, p, minv, hk, hc, k3, aux, work)
        for i in range(ns):
            ytmp[i] = y[i] + h * k3[i]
        rhs(t + h, ytmp, p, minv, hk, hc, k4, aux, work)
        for i in range(ns):
            y[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
        stats[STAT.RHS_CALLS] += 4
        stats[STAT.ACCEPTED] += 1
        t_new = t0 + (step + 1) * h
        for i in range(ns):
            if not (y[i] - y[i] == 0.0):
                stats[STAT.T_STOP] = t_new
                return 2
        switches(y, p, sw_new)
        if t_new > t_count0:
            _count_onsets(sw_old, sw_new, t_new, onset_times, stats)
        for k in range(N_SWITCHES):
            sw_old[k] = sw_new[k]
        done = step + 1 - n_lead
        if done >= 0 and done % steps_per_sample == 0:
            _sample(
                t_new,
                y,
                p,
                minv,
                hk,
                hc,
                done // steps_per_sample,
                out_y,
                out_dy,
                out_aux,
                dy,
                aux,
                work,
            )
            if aux[A.NONPHYSICAL] > 0.0:
                stats[STAT.T_STOP] = t_new
                return 1
    stats[STAT.T_STOP] = t0 + n_total * h
    return 0


def n_states(n_hand: int) -> int:
    """Length of the state vector for a hand-arm model with ``n_hand`` coordinates."""
    return N_TOOL_STATES + 2 * n_hand


_ = S  # re-exported for callers that index states
