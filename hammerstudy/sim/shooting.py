"""Fixed points of a Poincaré map: period detection, acceleration, Floquet multipliers.

Small functions on plain arrays that know nothing about the hammer: a map ``G`` (k
crank revolutions of the model) and its iterates, measured in a weighted r.m.s. norm
``||r / w||`` with the kernel's error weights ``w``. :mod:`hammerstudy.sim.orbit` puts
them together.

* :func:`detect_period` — the smallest k at which the Poincaré sequence repeats;
* :func:`anderson` — Anderson acceleration (Walker & Ni 2011) of the fixed-point
  iteration ``x = G(x)``, seeded with the plain iterates the transient already made
  (so its first step is a reduced-rank extrapolation of them, Sidi 2003);
* :func:`dmd_multipliers` — the dominant Floquet multipliers from a sequence of map
  iterates approaching the fixed point: dynamic-mode decomposition (Schmid 2010) of
  their differences, which obey ``d_{j+1} = M d_j`` with ``M`` the monodromy;
* :func:`arnoldi_multipliers` — the same from finite-difference directional
  derivatives of ``G`` at the fixed point (Arnoldi on ``M``), when no iterates exist.

References: Walker, H. F., Ni, P. (2011). Anderson acceleration for fixed-point
iterations. SIAM J. Numer. Anal. 49, 1715-1735. Sidi, A. (2003). *Practical
Extrapolation Methods*, Cambridge. Schmid, P. J. (2010). Dynamic mode decomposition
of numerical and experimental data. J. Fluid Mech. 656, 5-28. Lust, K., Roose, D.,
Spence, A., Champneys, A. R. (1998). An adaptive Newton-Picard algorithm with subspace
iteration for computing periodic solutions. SIAM J. Sci. Comput. 19, 1188-1209.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "scaled_norm",
    "detect_period",
    "newton_picard_known_subspace",
    "FixedPoint",
    "anderson",
    "dmd_multipliers",
    "dmd_estimate",
    "DmdEstimate",
    "arnoldi_multipliers",
]


def scaled_norm(difference: np.ndarray, weights: np.ndarray) -> float:
    """``sqrt(mean((difference / weights)^2))``."""
    q = np.asarray(difference) / weights
    return float(np.sqrt(np.mean(q * q)))


def detect_period(
    sections: np.ndarray, weights: np.ndarray, max_period: int, window: int
) -> tuple[int, np.ndarray]:
    """The smallest period ``k <= max_period`` at which the Poincaré sequence repeats,
    and the repeat distances.

    ``D[k-1]`` is the largest ``||P_j - P_{j-k}||`` over the last ``window`` sections;
    the period is the smallest k with ``D_k <= 3 min D`` (its multiples repeat as well,
    so the factor 3 picks the fundamental). ``sections`` holds at least
    ``window + max_period`` rows.
    """
    n = sections.shape[0]
    if n < window + max_period:
        raise ValueError(f"detect_period needs {window + max_period} sections, got {n}")
    distances = np.empty(max_period)
    recent = sections[n - window:]
    for k in range(1, max_period + 1):
        # every row's scaled norm at once (the same sums as scaled_norm's, row by row)
        q = (recent - sections[n - window - k:n - k]) / weights
        distances[k - 1] = float(np.sqrt(np.mean(q * q, axis=1)).max())
    smallest = float(distances.min())
    period = int(np.argmax(distances <= 3.0 * smallest)) + 1
    return period, distances


@dataclass
class FixedPoint:
    """The result of :func:`anderson`: the best iterate ``x``, ``G(x)``, its residual
    ``||G(x) - x||``, whether it reached the tolerance, the number of ``G`` evaluations
    and the residual after each."""

    x: np.ndarray
    g: np.ndarray
    residual: float
    converged: bool
    evaluations: int
    history: list[float] = field(default_factory=list)


def anderson(
    G: Callable[[np.ndarray], np.ndarray],
    x0: np.ndarray,
    weights: np.ndarray,
    *,
    tol: float,
    max_evaluations: int,
    depth: int = 5,
    seed: Sequence[tuple[np.ndarray, np.ndarray]] = (),
    step_limit: float = 30.0,
) -> FixedPoint:
    """Anderson acceleration AA(``depth``) of ``x = G(x)`` in the scaled coordinates
    ``x / weights``.

    ``seed`` are earlier pairs ``(x_j, G(x_j))`` (oldest first; plain iterates of the
    transient, for which ``x_{j+1} = G(x_j)``), taken into the history without new
    evaluations; ``x0`` is where the iteration starts (``G(x0)`` is evaluated first).
    A step is limited to ``step_limit`` times the current residual, and the history is
    dropped when the residual grows tenfold over the best one.
    """
    w = np.asarray(weights, dtype=float)
    xs: list[np.ndarray] = []
    fs: list[np.ndarray] = []
    gs: list[np.ndarray] = []
    for x_j, g_j in seed:
        xs.append(x_j / w)
        gs.append(g_j / w)
        fs.append(gs[-1] - xs[-1])
    x = np.asarray(x0, dtype=float) / w
    history: list[float] = []
    best: tuple[float, np.ndarray, np.ndarray] | None = None
    evaluations = 0
    while evaluations < max_evaluations:
        g = np.asarray(G(x * w), dtype=float) / w
        evaluations += 1
        f = g - x
        residual = float(np.sqrt(np.mean(f * f)))
        history.append(residual)
        if best is None or residual < best[0]:
            best = (residual, x.copy(), g.copy())
        if residual <= tol:
            break
        if residual > 10.0 * best[0]:  # the extrapolation went astray: restart from the best
            xs, fs, gs = [], [], []
            x = best[2].copy()
            continue
        xs.append(x)
        fs.append(f)
        gs.append(g)
        xs, fs, gs = xs[-(depth + 1):], fs[-(depth + 1):], gs[-(depth + 1):]
        if len(fs) >= 2:
            dF = np.column_stack([fs[i + 1] - fs[i] for i in range(len(fs) - 1)])
            dG = np.column_stack([gs[i + 1] - gs[i] for i in range(len(gs) - 1)])
            gamma, *_ = np.linalg.lstsq(dF, f, rcond=1e-12)
            x_new = g - dG @ gamma
            step = x_new - g
            step_size = float(np.sqrt(np.mean(step * step)))
            if step_size > step_limit * residual:
                x_new = g + step * (step_limit * residual / step_size)
            x = x_new
        else:
            x = g
    assert best is not None
    residual, x_best, g_best = best
    return FixedPoint(x_best * w, g_best * w, residual, residual <= tol, evaluations, history)


def newton_picard_known_subspace(
    G: Callable[[np.ndarray], np.ndarray],
    x0: np.ndarray,
    directions: np.ndarray,
    weights: np.ndarray,
    *,
    tol: float,
    max_evaluations: int,
    step: float = 1e-3,
) -> FixedPoint:
    """The fixed point of ``G`` near ``x0`` where the slow modes lie in a known subspace:
    Newton on it, Picard on the rest (Lust, Roose, Spence & Champneys 1998).

    ``directions`` (p x states) span the slow subspace in state units (e.g. the chamber's
    air density and pressure: the trapped air mass and entropy that a seal leak changes
    only slowly). In the scaled coordinates ``x / weights`` they are orthonormalised to
    ``V``; the reduced Jacobian ``M = Vᵀ J V`` (p x p) is found once by forward
    differences of ``step``; then each step, with ``r = G(x) - x``,
    ``x <- x + V (I - M)⁻¹ Vᵀ r + (I - V Vᵀ) r``: the slow error of a linear map goes in
    one step, the fast one contracts as under plain iteration. It stops when
    ``||r|| <= tol`` or after ``max_evaluations`` maps (the p differences included)."""
    w = np.asarray(weights, dtype=float)
    V, _ = np.linalg.qr((np.asarray(directions, dtype=float) / w).T)  # states x p
    x = np.asarray(x0, dtype=float)
    g = G(x)
    evaluations = 1
    M = np.empty((V.shape[1], V.shape[1]))
    for j in range(V.shape[1]):
        moved = G(x + w * (step * V[:, j]))
        evaluations += 1
        M[:, j] = V.T @ ((moved - g) / w) / step
    history = []
    best = None
    while True:
        r = (g - x) / w
        residual = float(np.sqrt(np.mean(r * r)))
        history.append(residual)
        if best is None or residual < best.residual:
            best = FixedPoint(x, g, residual, residual <= tol, evaluations, list(history))
        if residual <= tol or evaluations >= max_evaluations:
            return best
        slow = V.T @ r
        try:
            newton = np.linalg.solve(np.eye(V.shape[1]) - M, slow)
        except np.linalg.LinAlgError:
            return best
        x = x + w * (V @ newton + (r - V @ slow))
        g = G(x)
        evaluations += 1


@dataclass(frozen=True)
class DmdEstimate:
    """Floquet multipliers from :func:`dmd_estimate`, largest modulus first, and the
    error of the largest modulus (NaN where it cannot be told)."""

    multipliers: np.ndarray
    error: float


def _dmd(iterates: np.ndarray, weights: np.ndarray, noise: float,
         max_modes: int) -> np.ndarray:
    scaled = np.asarray(iterates, dtype=float) / weights
    d = np.diff(scaled, axis=0).T  # states x (m + 1)
    if d.shape[1] < 2:
        return np.array([], dtype=complex)
    X, Y = d[:, :-1], d[:, 1:]
    U, s, Vh = np.linalg.svd(X, full_matrices=False)
    floor = noise * np.sqrt(X.shape[0])
    rank = int(min(max_modes, np.count_nonzero(s > floor)))
    if rank == 0:
        return np.array([], dtype=complex)
    U, s, Vh = U[:, :rank], s[:rank], Vh[:rank]
    mu = np.linalg.eigvals(U.T @ Y @ Vh.T / s)
    return mu[np.argsort(-np.abs(mu))]


def dmd_estimate(iterates: np.ndarray, weights: np.ndarray, *, noise: float,
                 max_modes: int = 6) -> DmdEstimate:
    """Dominant Floquet multipliers from plain iterates ``x_0, x_1, ...`` (rows) of the
    map, oldest first, approaching its fixed point, and the error of the largest
    modulus.

    Their differences obey ``d_{j+1} = M d_j`` near the orbit; the eigenvalues of the
    least-squares ``M`` on the span of the differences (dynamic-mode decomposition, rank
    cut where the singular values fall below ``noise`` times the square root of the
    number of states) are the multipliers of the modes the transient excited, sorted by
    modulus, largest first; empty when no difference stands out of the noise. The error
    is the largest change of the leading modulus when the oldest or the newest iterate is
    left out (a two-point jackknife, from five iterates on): the noise and the
    nonlinearity the transient still carries, which a formula for the noise alone misses.
    """
    mu = _dmd(iterates, weights, noise, max_modes)
    error = math.nan
    if mu.size and len(iterates) >= 5:
        leading = float(np.abs(mu[0]))
        changes = [abs(float(np.abs(other[0])) - leading)
                   for other in (_dmd(iterates[1:], weights, noise, max_modes),
                                 _dmd(iterates[:-1], weights, noise, max_modes))
                   if other.size]
        error = max(changes) if changes else math.nan
    return DmdEstimate(mu, error)


def dmd_multipliers(iterates: np.ndarray, weights: np.ndarray, *, noise: float,
                    max_modes: int = 6) -> np.ndarray:
    """The multipliers of :func:`dmd_estimate` (largest modulus first) without their
    error."""
    return _dmd(iterates, weights, noise, max_modes)


def arnoldi_multipliers(
    G: Callable[[np.ndarray], np.ndarray],
    x: np.ndarray,
    g: np.ndarray,
    weights: np.ndarray,
    *,
    epsilon: float,
    steps: int = 6,
    start: np.ndarray | None = None,
) -> np.ndarray:
    """Dominant Floquet multipliers at the fixed point ``x`` (``g = G(x)``) from
    ``steps`` finite-difference directional derivatives ``(G(x + eps v) - g) / eps`` in
    the scaled coordinates (Arnoldi on the monodromy; ``epsilon`` well above the map's
    noise), sorted by modulus, largest first. Costs ``steps`` evaluations of ``G``."""
    w = np.asarray(weights, dtype=float)
    n = x.size
    rng = np.random.default_rng(0)
    v = rng.standard_normal(n) if start is None else np.asarray(start, dtype=float) / w
    V = np.zeros((n, steps + 1))
    H = np.zeros((steps + 1, steps))
    V[:, 0] = v / np.linalg.norm(v)
    scale = np.sqrt(n)  # the r.m.s. norm of a unit vector is 1 / sqrt(n)
    m = steps
    for j in range(steps):
        perturbed = G(x + epsilon * scale * V[:, j] * w)
        u = (np.asarray(perturbed) - g) / w / (epsilon * scale)
        for i in range(j + 1):
            H[i, j] = V[:, i] @ u
            u -= H[i, j] * V[:, i]
        H[j + 1, j] = np.linalg.norm(u)
        if H[j + 1, j] < 1e-12:
            m = j + 1
            break
        V[:, j + 1] = u / H[j + 1, j]
    mu = np.linalg.eigvals(H[:m, :m])
    return mu[np.argsort(-np.abs(mu))]
