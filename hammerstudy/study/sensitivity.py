"""Variance-based (Sobol') and screening (Morris) sensitivity analysis of design outputs.

:func:`analyze_sobol` wraps :func:`SALib.analyze.sobol.analyze`: first-order ``S1``
and total ``ST`` indices with the Saltelli et al. (2010) estimators (``ST`` is the
Jansen (1999) form), second-order ``S2`` with the Saltelli (2002) estimator, all with
bootstrap confidence intervals, for every chosen output metric. The indices are those
defined by Sobol' (2001). :func:`analyze_morris` does the Morris (1991)
elementary-effects screening (``mu*``, ``sigma``).

Failed rows
-----------
SALib does not check its input: one NaN makes the centred output all-NaN and its
guarded divisions silently return zeros. Here a failed/NaN/inf output row is refused
with a one-line message, unless the caller asks for ``impute="mean"`` (or
``"median"``), in which case the result says how many rows were imputed and how
(:attr:`SobolIndices.notes`). A constant output (no variance) gives NaN indices with a
note rather than SALib's zeros.

Pipeline check
--------------
:func:`ishigami`, :func:`ishigami_evaluate` and :data:`ISHIGAMI_ANALYTIC` (computed
from the closed form, Ishigami & Homma 1990; Sobol' & Levitan 1999) let the test-suite
push a function with known indices through the same design → runner → analysis
path as the model.

References
----------
* Morris, M. D. (1991). Technometrics 33(2), 161-174.
* Sobol', I. M. (2001). Math. Comput. Simul. 55, 271-280.
* Saltelli, A. (2002). Comput. Phys. Commun. 145, 280-297.
* Saltelli, A. et al. (2010). Comput. Phys. Commun. 181, 259-270.
* Jansen, M. J. W. (1999). Comput. Phys. Commun. 117, 35-43.
* Ishigami, T., Homma, T. (1990). An importance quantification technique in
  uncertainty analysis for computer models. ISUMA '90, 398-403.

Given data
----------
The regime drivers and the PAWN indices of any sample live in
:mod:`hammerstudy.study.given_data`. :func:`suggest_n` turns a CI half-width into the
base-sample count at which it would reach a target.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from .design import sobol_block_size

__all__ = [
    "SobolIndices",
    "analyze_sobol",
    "analyze_morris",
    "convergence",
    "outputs_from_records",
    "sobol_report",
    "ishigami",
    "ishigami_evaluate",
    "ishigami_analytic",
    "ISHIGAMI_ANALYTIC",
    "ISHIGAMI_BOUNDS",
    "IMPUTE_METHODS",
    "FailedRowsError",
    "suggest_n",
]

IMPUTE_METHODS = ("mean", "median")


# --------------------------------------------------------------------------------------
# inputs
# --------------------------------------------------------------------------------------
def outputs_from_records(
    records: Sequence[Mapping[str, Any]], metrics: Iterable[str]
) -> dict[str, np.ndarray]:
    """Per-metric output arrays from runner records (in ``sample_index`` order).

    Failed records, missing keys and non-numeric values become NaN, so the analysis
    sees (and refuses, or imputes) them.
    """
    records = sorted(records, key=lambda r: r["sample_index"])
    idx = [r["sample_index"] for r in records]
    if idx != list(range(len(records))):
        raise ValueError("records: sample_index must run 0..n-1 without gaps or repeats")
    out = {}
    for m in metrics:
        col = np.full(len(records), np.nan)
        for k, r in enumerate(records):
            if r.get("status", "ok") != "ok":
                continue
            v = r.get(m)
            if isinstance(v, int | float | np.number) and not isinstance(v, bool):
                col[k] = float(v)
        out[m] = col
    return out


def _salib_seed(seed: int | None) -> int | None:
    # SALib's sobol.analyze tests ``if seed:`` so 0 would mean "unseeded"; derive a
    # non-zero seed deterministically from any integer instead.
    if seed is None:
        return None
    return int(np.random.SeedSequence(int(seed)).generate_state(1)[0]) or 1


def _salib_problem(problem: Mapping[str, Any]) -> dict[str, Any]:
    for key in ("num_vars", "names", "bounds"):
        if key not in problem:
            raise ValueError(f"problem: missing {key!r} (use the problem from sobol_design)")
    out = {k: problem[k] for k in ("num_vars", "names", "bounds", "groups") if k in problem}
    out["names"] = list(out["names"])
    out["bounds"] = [list(b) for b in out["bounds"]]
    return out


class FailedRowsError(ValueError):
    """An output with failed/NaN rows and no imputation asked for. ``fact`` says what
    is wrong; the message adds what a Python caller can do (an application names its
    own remedy beside ``fact``)."""

    def __init__(self, fact: str, remedy: str):
        super().__init__(f"{fact}; {remedy}")
        self.fact = fact


def _clean_output(
    name: str, y: Any, n_rows: int, impute: str | None
) -> tuple[np.ndarray, int, list[str]]:
    y = np.asarray(y, dtype=float).ravel()
    if y.size != n_rows:
        raise ValueError(f"output {name!r} has {y.size} rows, the design has {n_rows}")
    bad = ~np.isfinite(y)
    n_bad = int(bad.sum())
    notes: list[str] = []
    if n_bad:
        if impute is None:
            raise FailedRowsError(f"output {name!r} has {n_bad} failed/NaN rows of {y.size}",
                                  "rerun them or pass impute='mean' (or 'median') to fill "
                                  "them, which the report will state")
        if n_bad == y.size:
            raise ValueError(f"output {name!r}: all {y.size} rows failed/NaN; nothing to impute")
        good = y[~bad]
        fill = float(np.mean(good) if impute == "mean" else np.median(good))
        y = y.copy()
        y[bad] = fill
        notes.append(
            f"imputed {n_bad} failed/NaN rows of {y.size} ({100 * n_bad / y.size:.2g}%) with the "
            f"{impute} of the others ({fill:.6g}); indices are biased toward zero for the "
            "factors that drive the failures"
        )
    return y, n_bad, notes


def _check_impute(impute: str | None) -> None:
    if impute is not None and impute not in IMPUTE_METHODS:
        raise ValueError(f"impute must be None or one of {IMPUTE_METHODS}, got {impute!r}")


def _design_size(
    problem: Mapping[str, Any], n_rows: int, calc_second_order: bool
) -> tuple[int, int]:
    D = int(problem["num_vars"])
    if problem.get("groups"):
        D = len(dict.fromkeys(problem["groups"]))
    block = sobol_block_size(D, calc_second_order)
    if n_rows == 0 or n_rows % block:
        other = sobol_block_size(D, not calc_second_order)
        hint = (
            f"; it fits calc_second_order={not calc_second_order}"
            if n_rows and n_rows % other == 0
            else ""
        )
        raise ValueError(
            f"outputs have {n_rows} rows, not a multiple of the Saltelli block "
            f"{block} for {D} factors with calc_second_order={calc_second_order}{hint}"
        )
    return n_rows // block, block


# --------------------------------------------------------------------------------------
# Sobol'
# --------------------------------------------------------------------------------------
@dataclass
class SobolIndices:
    """Sobol' indices of one output metric.

    ``table`` has one row per factor (ranked by ``ST``, largest first) and columns
    ``S1, S1_conf, ST, ST_conf`` (``*_conf`` = half-width of the bootstrap confidence
    interval at ``conf_level``). ``S2``/``S2_conf`` are factor × factor frames (upper
    triangle) when second-order indices were sampled, else ``None``.
    """

    output: str
    table: pd.DataFrame
    S2: pd.DataFrame | None
    S2_conf: pd.DataFrame | None
    n_base: int
    n_rows: int
    n_failed: int
    imputed: str | None
    conf_level: float
    num_resamples: int
    notes: list[str] = field(default_factory=list)

    def to_long(self) -> pd.DataFrame:
        """Tidy frame: ``output, factor, index (S1/ST/S2), other, value, conf``."""
        recs = []
        for fac, row in self.table.iterrows():
            for ix in ("S1", "ST"):
                recs.append((self.output, fac, ix, None, row[ix], row[f"{ix}_conf"]))
        if self.S2 is not None and self.S2_conf is not None:
            names = list(self.S2.index)
            for i, a in enumerate(names):
                for b in names[i + 1 :]:
                    recs.append(
                        (self.output, a, "S2", b, self.S2.loc[a, b], self.S2_conf.loc[a, b])
                    )
        return pd.DataFrame(recs, columns=["output", "factor", "index", "other", "value", "conf"])


def _sobol_one(
    name: str,
    problem: dict[str, Any],
    y: np.ndarray,
    *,
    calc_second_order: bool,
    num_resamples: int,
    conf_level: float,
    seed: int | None,
    n_base: int,
    n_bad: int,
    impute: str | None,
    notes: list[str],
) -> SobolIndices:
    from SALib.analyze import sobol as sobol_analyze

    names = (
        problem["names"] if not problem.get("groups") else list(dict.fromkeys(problem["groups"]))
    )
    D = len(names)
    if np.ptp(y) <= np.finfo(float).eps * max(1.0, float(np.max(np.abs(y)))):
        notes = [*notes, "output is constant over the design: indices undefined (NaN)"]
        S = {k: np.full(D, np.nan) for k in ("S1", "S1_conf", "ST", "ST_conf")}
        if calc_second_order:
            S["S2"] = np.full((D, D), np.nan)
            S["S2_conf"] = np.full((D, D), np.nan)
    else:
        S = sobol_analyze.analyze(
            problem,
            y,
            calc_second_order=calc_second_order,
            num_resamples=num_resamples,
            conf_level=conf_level,
            print_to_console=False,
            seed=_salib_seed(seed),
        )
    table = pd.DataFrame(
        {k: np.asarray(S[k], dtype=float) for k in ("S1", "S1_conf", "ST", "ST_conf")},
        index=pd.Index(names, name="factor"),
    )
    table = table.sort_values("ST", ascending=False, kind="stable")
    S2 = S2c = None
    if calc_second_order:
        S2 = pd.DataFrame(np.asarray(S["S2"], float), index=names, columns=names)
        S2c = pd.DataFrame(np.asarray(S["S2_conf"], float), index=names, columns=names)
    return SobolIndices(
        output=name,
        table=table,
        S2=S2,
        S2_conf=S2c,
        n_base=n_base,
        n_rows=y.size,
        n_failed=n_bad,
        imputed=impute if n_bad else None,
        conf_level=conf_level,
        num_resamples=num_resamples,
        notes=notes,
    )


def analyze_sobol(
    problem: Mapping[str, Any],
    outputs: Mapping[str, Any],
    *,
    calc_second_order: bool | None = None,
    num_resamples: int = 1000,
    conf_level: float = 0.95,
    seed: int | None = 0,
    impute: str | None = None,
) -> dict[str, SobolIndices]:
    """Sobol' (2001) indices with bootstrap CIs for each output of a Saltelli design.

    ``outputs`` maps a metric name to its values in design-row order (length
    ``N (D + 2)`` or ``N (2D + 2)``). ``calc_second_order`` defaults to the value
    recorded in ``problem`` by :func:`~hammerstudy.study.design.sobol_design`.
    Non-finite values (failed runs) raise ``ValueError`` unless ``impute`` is
    ``"mean"`` or ``"median"``; imputation is recorded in the result's ``imputed``
    and ``notes``. ``seed`` fixes the bootstrap resampling (same seed → same CIs).
    """
    _check_impute(impute)
    if calc_second_order is None:
        calc_second_order = bool(problem.get("calc_second_order", True))
    elif "calc_second_order" in problem and bool(problem["calc_second_order"]) != bool(
        calc_second_order
    ):
        raise ValueError(
            f"calc_second_order={calc_second_order} but the design was sampled with "
            f"calc_second_order={problem['calc_second_order']}"
        )
    if not 0 < conf_level < 1:
        raise ValueError(f"conf_level must be in (0, 1), got {conf_level!r}")
    if isinstance(num_resamples, bool) or not isinstance(num_resamples, int) or num_resamples < 2:
        raise ValueError(f"num_resamples must be an integer >= 2, got {num_resamples!r}")
    salib_problem = _salib_problem(problem)
    items = list(outputs.items())
    if not items:
        raise ValueError("outputs: no output metric given")
    results: dict[str, SobolIndices] = {}
    for name, y in items:
        y = np.asarray(y, dtype=float).ravel()
        n_base, _ = _design_size(salib_problem, y.size, calc_second_order)
        y, n_bad, notes = _clean_output(name, y, y.size, impute)
        results[name] = _sobol_one(
            name,
            salib_problem,
            y,
            calc_second_order=calc_second_order,
            num_resamples=num_resamples,
            conf_level=conf_level,
            seed=seed,
            n_base=n_base,
            n_bad=n_bad,
            impute=impute,
            notes=notes,
        )
    return results


def convergence(
    problem: Mapping[str, Any],
    y: Any,
    ns: Sequence[int] | None = None,
    *,
    calc_second_order: bool | None = None,
    num_resamples: int = 200,
    conf_level: float = 0.95,
    seed: int | None = 0,
    impute: str | None = None,
) -> pd.DataFrame:
    """``S1``/``ST`` estimated from the first ``n`` base samples, for each ``n`` in ``ns``.

    Uses the first ``n`` Saltelli blocks (``n (D + 2)`` or ``n (2D + 2)`` rows), which
    form a complete smaller design built on the first ``n`` points of the same Sobol'
    sequence. ``ns`` defaults to the powers of two from 16 (or ``N``) up to ``N``.
    Returns a long frame with columns ``n, factor, S1, S1_conf, ST, ST_conf``; indices
    that still move by more than their CI between the last two ``n`` call for a
    larger design.
    """
    _check_impute(impute)
    if calc_second_order is None:
        calc_second_order = bool(problem.get("calc_second_order", True))
    salib_problem = _salib_problem(problem)
    y = np.asarray(y, dtype=float).ravel()
    n_total, block = _design_size(salib_problem, y.size, calc_second_order)
    y, _, _ = _clean_output("y", y, y.size, impute)
    if ns is None:
        ns = [2**k for k in range(4, int(math.log2(n_total)) + 1)] or [n_total]
        if ns[-1] != n_total:
            ns.append(n_total)
    frames = []
    for n in ns:
        if isinstance(n, bool) or not isinstance(n, int | np.integer) or not 2 <= n <= n_total:
            raise ValueError(f"ns: each n must be an integer in [2, {n_total}], got {n!r}")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            res = _sobol_one(
                "y",
                salib_problem,
                y[: int(n) * block],
                calc_second_order=calc_second_order,
                num_resamples=num_resamples,
                conf_level=conf_level,
                seed=seed,
                n_base=int(n),
                n_bad=0,
                impute=None,
                notes=[],
            )
        t = res.table.reset_index()
        t.insert(0, "n", int(n))
        frames.append(t)
    return pd.concat(frames, ignore_index=True)


def sobol_report(results: Mapping[str, SobolIndices], digits: int = 3) -> str:
    """Plain-text report: one ranked table per output, with imputation/constant notes."""
    parts = []
    for name, r in results.items():
        head = (
            f"== {name}: N={r.n_base} base samples, {r.n_rows} runs, "
            f"{int(round(100 * r.conf_level))}% bootstrap CI ({r.num_resamples} resamples)"
        )
        lines = [head]
        if r.n_failed:
            lines.append(f"   NOTE: {r.n_failed} failed rows imputed ({r.imputed})")
        lines += [f"   note: {n}" for n in r.notes]
        lines.append(r.table.round(digits).to_string())
        if r.S2 is not None:
            s2 = r.to_long()
            s2 = s2[s2["index"] == "S2"].sort_values("value", ascending=False, key=np.abs)
            if len(s2):
                lines.append("   S2:")
                for _, row in s2.iterrows():
                    lines.append(
                        f"   {row['factor']} x {row['other']}: "
                        f"{row['value']:.{digits}f} ± {row['conf']:.{digits}f}"
                    )
        parts.append("\n".join(lines))
    return "\n\n".join(parts)


# --------------------------------------------------------------------------------------
# Morris
# --------------------------------------------------------------------------------------
def analyze_morris(
    problem: Mapping[str, Any],
    samples: np.ndarray,
    outputs: Mapping[str, Any],
    *,
    num_resamples: int = 1000,
    conf_level: float = 0.95,
    seed: int | None = 0,
    impute: str | None = None,
) -> dict[str, pd.DataFrame]:
    """Morris (1991) screening per output: ``mu, mu_star, sigma, mu_star_conf`` per
    factor, ranked by ``mu_star`` (Campolongo et al. 2007). ``samples`` is the matrix
    from :func:`~hammerstudy.study.design.morris_design`; failed rows are refused or
    imputed as in :func:`analyze_sobol` (``df.attrs["notes"]`` records it)."""
    from SALib.analyze import morris as morris_analyze

    _check_impute(impute)
    salib_problem = _salib_problem(problem)
    X = np.asarray(samples, dtype=float)
    levels = int(problem.get("levels", 4))
    results = {}
    for name, y in outputs.items():
        y, n_bad, notes = _clean_output(name, y, X.shape[0], impute)
        S = morris_analyze.analyze(
            dict(salib_problem),
            X,
            y,
            num_resamples=num_resamples,
            conf_level=conf_level,
            num_levels=levels,
            seed=seed,
        )
        df = pd.DataFrame(
            {k: np.asarray(S[k], dtype=float) for k in ("mu", "mu_star", "sigma", "mu_star_conf")},
            index=pd.Index(list(S["names"]), name="factor"),
        ).sort_values("mu_star", ascending=False, kind="stable")
        df.attrs.update(output=name, n_failed=n_bad, imputed=impute if n_bad else None, notes=notes)
        results[name] = df
    return results


# --------------------------------------------------------------------------------------
# convergence: the N a CI half-width calls for
# --------------------------------------------------------------------------------------
def suggest_n(n: int, half_width: float, target: float = 0.1) -> int:
    """The base-sample count at which a CI half-width of ``half_width`` at ``n`` would
    fall to ``target``, from the ``1/sqrt(N)`` scaling of Monte Carlo errors:
    ``n (half_width / target)^2`` rounded up to a power of two, and at least ``2 n``
    (the next design that adds information)."""
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
        raise ValueError(f"n must be a positive integer, got {n!r}")
    if not target > 0:
        raise ValueError(f"target must be > 0, got {target!r}")
    need = 2.0 * n
    h = abs(float(half_width))
    if math.isfinite(h):
        need = max(need, n * (h / target) ** 2)
    return int(2 ** math.ceil(math.log2(need) - 1e-12))


# --------------------------------------------------------------------------------------
# Ishigami test function
# --------------------------------------------------------------------------------------
ISHIGAMI_BOUNDS = (-math.pi, math.pi)


def ishigami(x: np.ndarray, a: float = 7.0, b: float = 0.1) -> np.ndarray:
    """Ishigami & Homma (1990): ``sin x1 + a sin² x2 + b x3⁴ sin x1``, ``x ∈ [-π, π]³``.

    ``x`` has shape ``(..., 3)``.
    """
    x = np.asarray(x, dtype=float)
    x1, x2, x3 = x[..., 0], x[..., 1], x[..., 2]
    return np.sin(x1) + a * np.sin(x2) ** 2 + b * x3**4 * np.sin(x1)


def ishigami_analytic(a: float = 7.0, b: float = 0.1) -> dict[str, Any]:
    """Closed-form Sobol' indices of :func:`ishigami` for uniform inputs on ``[-π, π]``.

    With ``E[sin² x] = 1/2``, ``E[x⁴] = π⁴/5``, ``E[x⁸] = π⁸/9`` and
    ``Var(sin² x) = 1/8``: ``V1 = (1 + bπ⁴/5)²/2``, ``V2 = a²/8``,
    ``V13 = b²π⁸(1/18 - 1/50) = 8b²π⁸/225``, every other partial variance zero, and
    ``V = V1 + V2 + V13``. Returns ``S1``, ``ST`` (lists over x1..x3), ``S2`` (dict of
    pairs) and ``V``.
    """
    pi4 = math.pi**4
    v1 = 0.5 * (1.0 + b * pi4 / 5.0) ** 2
    v2 = a**2 / 8.0
    v13 = b**2 * math.pi**8 * (1.0 / 18.0 - 1.0 / 50.0)
    v = v1 + v2 + v13
    return {
        "V": v,
        "S1": [v1 / v, v2 / v, 0.0],
        "ST": [(v1 + v13) / v, v2 / v, v13 / v],
        "S2": {("x1", "x2"): 0.0, ("x1", "x3"): v13 / v, ("x2", "x3"): 0.0},
    }


#: Analytic indices for the classic ``a = 7``, ``b = 0.1``:
#: S1 ≈ (0.3139, 0.4424, 0), ST ≈ (0.5576, 0.4424, 0.2437), S13 ≈ 0.2437.
ISHIGAMI_ANALYTIC = ishigami_analytic(7.0, 0.1)


def ishigami_evaluate(
    sample_index: int, row: Mapping[str, float], a: float = 7.0, b: float = 0.1
) -> dict[str, float]:
    """Runner-compatible Ishigami: ``row`` holds ``x1, x2, x3`` (any key prefix, in
    insertion order). Returns ``{"y": value}``. Module level, hence picklable."""
    x = np.array(list(row.values())[:3], dtype=float)
    return {"y": float(ishigami(x, a, b))}
