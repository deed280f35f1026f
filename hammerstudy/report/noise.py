"""How much of an output's variance is measurement noise: :func:`noise_share`.

A periodic run is measured over exactly one period, so its metrics are exact up to the
solver's tolerance. A non-periodic run (a chaotic or quasi-periodic motion) has no
period to measure over: each averaged metric ``<m>`` is a long-run mean over many
revolutions, with the half-width ``<m>_ci95`` of its 95 % batch-means confidence
interval in the same unit (0 for periodic rows; the column is absent in stores written
before the intervals were recorded). Such a value carries an error of standard
deviation about ``<m>_ci95 / 1.96``, independent from run to run.

The **noise share** of a metric over the rows of a design is the part of the output's
variance that is this measurement noise::

    share = mean over the rows of (ci95 / 1.96)²  /  Var(metric over the rows, ddof=1)

A variance-based (Sobol') or elementary-effect (Morris) estimator cannot tell that
noise from the factors' effect: it attributes it to the factors, and since the noise
of one run is unrelated to that of the next, mostly to their interactions. With a
noise share η, every Sobol' total index moves towards 1 (``ST ≈ (1 − η) ST_true +
η``), every first-order index shrinks (``S1 ≈ (1 − η) S1_true``) and the interaction
share ``1 − ΣS1`` grows by up to η; every Morris elementary effect gets a random part,
which raises ``sigma`` (the factor looks nonlinear or interacting) and gives a factor
without influence a ``mu*`` above 0. Raising the number of design rows does not remove
it; a longer measurement of the non-periodic runs does.

A metric is flagged (*noisy*) when its share exceeds :data:`NOISE_SHARE_FLAG`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

__all__ = [
    "NOISE_SHARE_FLAG",
    "Z95",
    "CI_SUFFIX",
    "NOISY",
    "NoiseShare",
    "ci_column",
    "noise_share",
    "noise_shares",
    "fmt_share",
    "noise_cell",
    "noise_line",
    "noise_legend",
    "noise_guide",
    "missing_ci_line",
]

#: A metric whose noise share exceeds this is flagged *noisy* in the reports.
NOISE_SHARE_FLAG = 0.05
#: The normal quantile of a two-sided 95 % interval: ``ci95 / Z95`` is the noise's
#: standard deviation.
Z95 = 1.96
#: A metric's confidence half-width column is ``<metric>`` + this.
CI_SUFFIX = "_ci95"
#: The flag's word in the report tables.
NOISY = "noisy"

# an output whose standard deviation is below this fraction of its magnitude is constant
_CONSTANT_RTOL = 1e-12


@dataclass(frozen=True)
class NoiseShare:
    """The noise share of one metric over the rows of a frame.

    ``share`` is the mean of ``(ci95 / 1.96)²`` over the rows divided by the sample
    variance of the metric (a fraction, not a percentage; ``nan`` when the metric
    does not vary or has fewer than two values, ``inf`` when a row's CI is unbounded);
    ``flagged`` is ``share > NOISE_SHARE_FLAG``. ``rows_with_ci`` counts the rows with
    a recorded (non-NaN) ``<metric>_ci95``, zeros of periodic rows included;
    ``rows`` the rows with a finite metric value (those used), ``rows_noisy`` the rows
    whose CI is above 0 (the ones that carry noise). ``has_ci_column`` is False for a
    frame without the ``_ci95`` column (a store written before the CIs were recorded),
    and ``note`` says in words why the share is undefined or unbounded, or that the
    column is missing (empty otherwise).
    """

    share: float
    flagged: bool
    rows_with_ci: int
    rows: int = 0
    rows_noisy: int = 0
    has_ci_column: bool = True
    note: str = ""

    @property
    def percent(self) -> float:
        """The share in per cent."""
        return 100.0 * self.share


def ci_column(metric: str) -> str:
    """``"handle_acc_hw_rms_m_s2"`` → ``"handle_acc_hw_rms_m_s2_ci95"``."""
    return f"{metric}{CI_SUFFIX}"


def noise_share(frame: pd.DataFrame, metric: str) -> NoiseShare:
    """The noise share of ``metric`` over the rows of ``frame`` (see the module doc).

    The rows used are those with a finite value of ``metric`` (failed rows have none).
    A row without a ``<metric>_ci95`` value (no such column, or NaN) counts as 0
    noise; a negative half-width is read by its magnitude. The variance is the sample
    variance (``ddof=1``) of the metric over the rows used. A metric that does not
    vary over them (or has fewer than two values) has no variance to split: the share
    is ``nan``, not flagged, and ``note`` says why. An infinite half-width (a series
    too short for batch means) makes the share ``inf``: flagged, as its noise is not
    bounded.

    Raises ``ValueError`` (one line) when ``metric`` is not a column of ``frame``.
    """
    if metric not in frame.columns:
        raise ValueError(f"noise_share: no column {metric!r} in the rows")
    y = pd.to_numeric(frame[metric], errors="coerce").to_numpy(dtype=float)
    keep = np.isfinite(y)
    y = y[keep]
    n = int(y.size)
    col = ci_column(metric)
    has_col = col in frame.columns
    if has_col:
        ci = pd.to_numeric(frame[col], errors="coerce").to_numpy(dtype=float)[keep]
    else:
        ci = np.full(n, np.nan)
    recorded = ~np.isnan(ci)
    ci = np.abs(np.where(recorded, ci, 0.0))
    rows_with_ci = int(recorded.sum())
    rows_noisy = int((ci > 0).sum())
    missing = ("" if has_col else
               f"no `{col}` column in the rows (a store written before the CIs of the "
               "non-periodic runs were recorded): their noise counts as 0")

    def out(share: float, note: str) -> NoiseShare:
        flagged = bool(share > NOISE_SHARE_FLAG) if not math.isnan(share) else False
        note = "; ".join(t for t in (note, missing) if t)
        return NoiseShare(share, flagged, rows_with_ci, n, rows_noisy, has_col, note)

    if n < 2:
        return out(math.nan, f"{n} run{'' if n == 1 else 's'} with a value: no variance to "
                             "split, so no noise share")
    variance = float(np.var(y, ddof=1))
    scale = float(np.max(np.abs(y)))
    if not variance > (_CONSTANT_RTOL * scale) ** 2:
        return out(math.nan, f"the metric does not vary over the {n} runs (zero variance): "
                             "there is no variance to split, so no noise share")
    with np.errstate(over="ignore", invalid="ignore"):
        noise = float(np.mean((ci / Z95) ** 2))
    if math.isinf(noise):
        bad = int(np.isinf(ci).sum())
        return out(math.inf, f"{bad} run{'' if bad == 1 else 's'} with an unbounded CI (a "
                             "series too short for batch means): the noise is not bounded")
    return out(noise / variance, "")


def noise_shares(frame: pd.DataFrame | None,
                 metrics: list[str]) -> dict[str, NoiseShare | None]:
    """:func:`noise_share` of every metric of ``metrics`` that is a column of ``frame``
    (None for the others, for a CI column itself, and for all without a frame)."""
    return {m: noise_share(frame, m) if frame is not None and m in frame.columns
            and not str(m).endswith(CI_SUFFIX) else None for m in metrics}


# --------------------------------------------------------------------------------------
# words for the reports
# --------------------------------------------------------------------------------------
def fmt_share(ns: NoiseShare | None) -> str:
    """The share as a percentage: ``"12.3 %"``, ``"0 %"``, ``"< 0.1 %"``, ``"unbounded"``,
    ``"n/a"`` (undefined, or not computed)."""
    if ns is None or math.isnan(ns.share):
        return "n/a"
    if math.isinf(ns.share):
        return "unbounded"
    if ns.share == 0.0:
        return "0 %"
    if ns.percent < 0.1:
        return "< 0.1 %"
    return f"{ns.percent:.1f} %"


def noise_cell(ns: NoiseShare | None) -> str:
    """The table cell: the percentage, with ``(noisy)`` when flagged, or ``(no CIs)``
    when the rows have no CI column for the metric."""
    text = fmt_share(ns)
    if ns is not None and ns.flagged:
        return f"{text} ({NOISY})"
    if ns is not None and not ns.has_ci_column:
        return f"{text} (no CIs)"
    return text


def noise_line(ns: NoiseShare | None, method: str = "sobol") -> str:
    """The sentence of a metric's section (``method`` ``"sobol"`` or ``"morris"``): how
    much of its variance is noise, from how many runs; empty when not computed."""
    if ns is None:
        return ""
    if math.isnan(ns.share):
        return f"Noise share: n/a ({ns.note})."
    runs = (f"{ns.rows_noisy} of the {ns.rows} runs carry a CI above 0" if ns.rows_noisy
            else f"none of the {ns.rows} runs carries a CI above 0")
    if math.isinf(ns.share):
        text = ("Noise share: unbounded: the measurement noise of the non-periodic runs "
                f"has no bound ({runs})")
    else:
        text = (f"Noise share: {fmt_share(ns)} of the metric's variance over the runs is "
                f"measurement noise of the non-periodic runs ({runs})")
    if ns.flagged:
        what = ("part of what the indices below split is noise" if method == "sobol"
                else "part of every elementary effect below is noise")
        text += (f"; **{NOISY}** (above {100 * NOISE_SHARE_FLAG:g} %): {what}, not the "
                 "factors' effect")
    if ns.note:
        text += f"; {ns.note}"
    return text + "."


def noise_legend(method: str) -> str:
    """The legend of the *noisy* flag, for ``method`` ``"sobol"`` or ``"morris"``."""
    if method == "sobol":
        effect = ("the Sobol' estimators attribute it to the factors, mostly as "
                  "interaction: every ST is pulled towards 1 by about that share, every S1 "
                  "shrinks in proportion, and 1 − ΣS1 grows by up to it")
    else:
        effect = ("it adds a random part to every elementary effect: sigma grows (a "
                  "factor looks nonlinear or interacting) and a factor without influence "
                  "gets a mu* above 0")
    return (f"*{NOISY}*: more than {100 * NOISE_SHARE_FLAG:g} % of the metric's variance "
            "over the runs is measurement noise of the non-periodic (chaotic or "
            "quasi-periodic) runs, whose values are long-run means known to ± their 95 % "
            f"CI; {effect}. More design rows do not remove it; a longer measurement of the "
            "non-periodic runs does.")


def noise_guide(method: str) -> str:
    """The how-to-read sentence on the noise share (``"sobol"`` or ``"morris"``)."""
    where = "the Verdicts table" if method == "sobol" else "the Outputs table"
    blamed = ("the factors and their interactions (higher ST, lower S1)" if method == "sobol"
              else "the factors (higher sigma and mu*)")
    return (f" The **noise share** ({where}) is the part of a metric's variance that is "
            "measurement noise: a chaotic or quasi-periodic run has no period to measure "
            "over, so its value is a long-run mean known to ± its 95 % batch-means CI "
            "(`<metric>_ci95`), and the share is the mean of (CI/1.96)² over the runs over "
            f"the metric's variance. The estimators attribute that noise to {blamed}; above "
            f"{100 * NOISE_SHARE_FLAG:g} % the metric is flagged *{NOISY}*.")


def missing_ci_line(metrics: list[str], frame: pd.DataFrame) -> str:
    """The line that says the rows have no CI columns for ``metrics`` (an older store),
    naming how many rows are not periodic; empty when ``metrics`` is empty."""
    if not metrics:
        return ""
    keys = ", ".join(f"`{ci_column(m)}`" for m in metrics)
    text = (f"No CI column ({keys}) in the rows: a store written before the CIs of the "
            "non-periodic runs were recorded, so their noise counts as 0")
    if "orbit" in frame.columns:
        orbit = frame["orbit"].astype(object)
        k = int(orbit.isin(("quasi_periodic", "chaotic", "aperiodic")).sum())
        if k:
            text += (f", which understates the noise share: {k} of the {len(frame)} runs "
                     "are quasi-periodic, chaotic or aperiodic")
    return text + "."
