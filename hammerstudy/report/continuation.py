"""Bifurcation diagrams of a continuation: CSV and one PNG per metric.

Each plot shows a metric against the continued parameter for both sweeps (up: circles,
down: squares), the points coloured by regime; stable orbits are filled and joined by
solid lines, unstable ones hollow and joined by dashed lines, non-periodic motions
(measured windows) drawn as crosses. Folds, period doublings and tori (a multiplier
leaving the unit circle through +1, -1 or as a complex pair) and jumps of the motion to
another attractor are marked; where the sweeps differ, the diagram shows the hysteresis.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..sim.catalogue import axis_label, metric_info
from ..sim.continuation import BranchPoint
from .common import pyplot, regime_style, save_figure, slug

__all__ = ["write_continuation_report", "DEFAULT_METRICS"]

_MARKS = {"fold": ("v", "fold"), "period_doubling": ("D", "period doubling"),
          "torus": ("*", "torus (Neimark-Sacker)")}
DEFAULT_METRICS = ("handle_acc_hw_rms_m_s2", "cutting_force_peak_n", "p_uc_max_pa",
                   "blow_energy_j")


def _multipliers_text(mu: np.ndarray) -> str:
    return ";".join(f"{m.real:.5g}{m.imag:+.5g}j" for m in mu)


def write_csv(points: Sequence[BranchPoint], key: str, path: Path) -> Path:
    """One row per point: sweep, parameter value, orbit, regime, stability, what
    happened since the previous point, the multipliers and every metric."""
    front = ["direction", "step", key, "period_revs", "orbit", "regime", "stable",
             "bifurcation", "max_floquet_modulus", "floquet_multipliers", "note"]
    # period_revs and max_floquet_modulus are metrics too: one column each
    metrics = sorted({m for p in points for m in p.metrics} - set(front))
    with path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow([*front, *metrics])
        step = 0
        last_direction = None
        for p in points:
            step = step + 1 if p.direction == last_direction else 0
            last_direction = p.direction
            modulus = float(np.abs(p.multipliers).max()) if p.multipliers.size else math.nan
            writer.writerow([p.direction, step, p.value, p.period_revs, p.orbit, p.regime,
                             "" if p.stable is None else p.stable, p.bifurcation,
                             modulus, _multipliers_text(p.multipliers), p.note,
                             *[p.metrics.get(m, math.nan) for m in metrics]])
    return path


def _plot(points: Sequence[BranchPoint], parameter_label: str, metric: str,
          path: Path, title: str) -> Path:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8.0, 5.0))
    handles: dict[str, object] = {}
    for direction, marker in (("up", "o"), ("down", "s")):
        sweep = [p for p in points if p.direction == direction]
        for a, b in zip(sweep, sweep[1:], strict=False):
            if a.orbit in ("periodic", "unstable") and b.orbit in ("periodic", "unstable"):
                style = "-" if (a.stable and b.stable) else "--"
                ax.plot([a.value, b.value], [a.metrics[metric], b.metrics[metric]], style,
                        color=regime_style(b.regime)[0], alpha=0.6, lw=1.2)
        for p in sweep:
            colour = regime_style(p.regime)[0]
            y = p.metrics[metric]
            if p.orbit in ("periodic", "unstable"):
                filled = bool(p.stable)
                ax.plot(p.value, y, marker, color=colour, markersize=6,
                        markerfacecolor=colour if filled else "white")
            else:
                ax.plot(p.value, y, "x", color=colour, markersize=7)
            if p.bifurcation in _MARKS:
                symbol, label = _MARKS[p.bifurcation]
                handles[label] = ax.plot(p.value, y, symbol, color="black", markersize=11,
                                         markerfacecolor="none", mew=1.5)[0]
            elif p.bifurcation == "jump":
                handles["jump to another attractor"] = ax.axvline(
                    p.value, color="0.6", ls=":", lw=1.0)
    for regime in sorted({p.regime for p in points}):
        colour, _, name = regime_style(regime)
        handles[f"regime: {name}"] = ax.plot([], [], "o", color=colour)[0]
    handles["sweep up (o) / down (s)"] = ax.plot([], [], "o", color="black")[0]
    handles["stable orbit (filled, solid)"] = ax.plot([], [], "-", color="black")[0]
    handles["unstable orbit (hollow, dashed)"] = ax.plot([], [], "--", color="black")[0]
    handles["no period: measured window (x)"] = ax.plot([], [], "x", color="black")[0]
    ax.set_xlabel(parameter_label)
    ax.set_ylabel(axis_label(metric))
    ax.set_title(f"{title}\n{metric_info(metric).label} against {parameter_label}")
    ax.grid(True, alpha=0.3)
    ax.legend(list(handles.values()), list(handles), fontsize=7, loc="best")
    return save_figure(fig, path)


def write_continuation_report(
    points: Sequence[BranchPoint],
    key: str,
    out_dir: str | Path,
    *,
    parameter_label: str,
    metrics: Sequence[str] = DEFAULT_METRICS,
    title: str = "Continuation",
) -> list[Path]:
    """``continuation.csv`` and ``continuation_<metric>.png`` in ``out_dir``; returns the
    paths written."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = [write_csv(points, key, out / "continuation.csv")]
    for metric in metrics:
        if all(metric in p.metrics for p in points):
            written.append(_plot(points, parameter_label, metric,
                                 out / f"continuation_{slug(metric)}.png", title))
    return written
