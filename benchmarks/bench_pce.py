"""Sobol' indices from a polynomial chaos expansion (``study.estimator=pce``) against
closed forms and against Saltelli's estimators.

    python benchmarks/bench_pce.py ishigami            # the expansions on Ishigami's function
    python benchmarks/bench_pce.py --smoke             # seconds: the same from 32 points
    python benchmarks/bench_pce.py compare --pce STORE --saltelli STORE [--n 256]

``ishigami``: the sparse expansion (:mod:`hammerstudy.study.chaos`, OpenTURNS) against
the one ``study/surrogate.py`` had before it (least squares in probabilists' Hermite
polynomials of the standardised inputs, total degree 1-3 chosen by 5-fold
cross-validation, at most one term per three rows; reproduced below as it was), on
Ishigami's function (a = 7, b = 0.1) from 64, 128 and 256 scrambled Sobol' points: the
R² on 4096 fresh random points, the fit's time, and the largest error of S1/ST against
the exact values (S1 = 0.3139, 0.4424, 0; ST = 0.5576, 0.4424, 0.2437). The sparse
expansion's indices come from its coefficients; the old expansion has none (its
Hermite basis is not orthonormal under uniform inputs), so its indices are Saltelli's
estimators run on it at N = 8192 (their error there is below 0.01).

``compare``: a finished ``study.estimator=pce`` store (its ``sobol_indices.csv``)
against a Saltelli store of the same study file: its rows of the first ``--n`` base
samples (a Saltelli design's first N blocks are the design of N base samples, so a
larger or unfinished store serves), analysed with the study's estimators. Per metric
and factor: both ST, the Saltelli CI, and whether the expansion's ST lies within that
CI widened by 0.05 (the issue's target); per metric the top three factors of each.
Nothing is asserted.
"""

from __future__ import annotations

import _common

_common.pin_threads()

import argparse  # noqa: E402
import itertools  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

#: The issue's target: the expansion's ST within Saltelli's CI widened by this.
TOLERANCE = 0.05
#: The metrics the issue's target names.
TARGET_METRICS = ("handle_acc_hw_rms_m_s2", "p_uc_max_pa", "cutting_force_peak_n",
                  "blow_energy_j")


# ---------------------------------------------------------------- the old expansion
def _old_multi_indices(dimensions: int, degree: int) -> list[tuple[int, ...]]:
    out = []
    for total in range(degree + 1):
        for combo in itertools.combinations_with_replacement(range(dimensions), total):
            exponents = [0] * dimensions
            for j in combo:
                exponents[j] += 1
            out.append(tuple(exponents))
    return out


def _old_basis(z: np.ndarray, terms) -> np.ndarray:
    from numpy.polynomial.hermite_e import hermevander

    degree = max(max(t) for t in terms)
    vander = [hermevander(z[:, j], degree) for j in range(z.shape[1])]
    basis = np.ones((z.shape[0], len(terms)))
    for i, term in enumerate(terms):
        for j, power in enumerate(term):
            if power:
                basis[:, i] *= vander[j][:, power]
    return basis


def old_expansion(X: np.ndarray, y: np.ndarray, seed: int = 0):
    """The expansion study/surrogate.py had before the sparse one: a predictor."""
    mean, sd = X.mean(axis=0), X.std(axis=0)
    z = (X - mean) / sd
    best = None
    for degree in range(1, 4):
        terms = _old_multi_indices(z.shape[1], degree)
        if len(terms) * 3 > len(y):
            break
        cv = np.empty_like(y)
        for test in np.array_split(np.random.default_rng(seed).permutation(len(y)), 5):
            train = np.setdiff1d(np.arange(len(y)), test)
            c, *_ = np.linalg.lstsq(_old_basis(z[train], terms), y[train], rcond=None)
            cv[test] = _old_basis(z[test], terms) @ c
        rmse = float(np.sqrt(np.mean((cv - y) ** 2)))
        if best is None or rmse < best[0]:
            best = (rmse, terms)
    terms = best[1]
    c, *_ = np.linalg.lstsq(_old_basis(z, terms), y, rcond=None)
    return lambda Xn: _old_basis((Xn - mean) / sd, terms) @ c


def _indices_of(predict, factors) -> tuple[np.ndarray, np.ndarray]:
    from hammerstudy.study.design import sobol_design
    from hammerstudy.study.sensitivity import analyze_sobol

    problem, samples, _ = sobol_design(factors, 8192, 1, calc_second_order=False)
    r = analyze_sobol(problem, {"y": predict(samples)}, num_resamples=10)["y"].table
    names = [f.name for f in factors]
    return r.loc[names, "S1"].to_numpy(), r.loc[names, "ST"].to_numpy()


def ishigami_bench(sizes: tuple[int, ...] = (64, 128, 256), test_points: int = 4096) -> None:
    """The old and the sparse expansion on Ishigami's function from ``sizes`` points."""
    from hammerstudy.study.chaos import Marginal, fit_chaos
    from hammerstudy.study.design import Factor, sobol_points_design
    from hammerstudy.study.sensitivity import ISHIGAMI_ANALYTIC, ISHIGAMI_BOUNDS, ishigami

    factors = [Factor(f"x{i}", *ISHIGAMI_BOUNDS) for i in (1, 2, 3)]
    exact = np.array([ISHIGAMI_ANALYTIC["S1"], ISHIGAMI_ANALYTIC["ST"]])
    test = np.random.default_rng(99).uniform(*ISHIGAMI_BOUNDS, size=(test_points, 3))
    y_test = ishigami(test)

    def r2(pred):
        return 1 - np.sum((pred - y_test) ** 2) / np.sum((y_test - y_test.mean()) ** 2)

    print(f"# Ishigami (a = 7, b = 0.1); load average {_common.load_average()}")
    rows = []
    for n in sizes:
        _, X, _ = sobol_points_design(factors, n, 7)
        y = ishigami(X)
        start = time.perf_counter()
        old = old_expansion(X, y)
        t_old = time.perf_counter() - start
        start = time.perf_counter()
        new = fit_chaos(X, y, [Marginal("uniform", *ISHIGAMI_BOUNDS)] * 3)
        t_new = time.perf_counter() - start
        err_old = np.max(np.abs(np.array(_indices_of(old, factors)) - exact))
        err_new = np.max(np.abs(np.array(new.sobol()) - exact))
        rows.append([str(n), "old: Hermite least squares, degree <= 3", f"{r2(old(test)):.4f}",
                     f"{t_old:.3f}", f"{err_old:.3f} (Saltelli on it)"])
        rows.append([str(n), f"sparse (OpenTURNS LARS), degree {new.degree}, "
                     f"{len(new.coefficients)} terms", f"{r2(new.predict(test)):.6f}",
                     f"{t_new:.3f}", f"{err_new:.4f} (coefficients)"])
    _common.table(["points", "expansion", f"R² ({test_points} fresh points)", "fit time [s]",
                   "max |index - exact|"], rows)
    print()
    print(*_common.machine_lines(), sep="\n")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--smoke", action="store_true",
                        help="seconds: the Ishigami comparison from 32 points only")
    sub = parser.add_subparsers(dest="what")
    sub.add_parser("ishigami")
    c = sub.add_parser("compare")
    c.add_argument("--pce", type=Path, required=True, help="a study.estimator=pce store")
    c.add_argument("--saltelli", type=Path, required=True, help="a Saltelli store")
    c.add_argument("--n", type=int, default=1024, help="Saltelli base samples to use")
    c.add_argument("--seed", type=int, default=20141)
    c.add_argument("--design", default="design_sensitivity", help="the stores' study file")
    c.add_argument("--refit", action="store_true",
                   help="fit the expansions again (point estimates) instead of reading the "
                        "report's sobol_indices.csv")
    args = parser.parse_args()
    if args.smoke:
        ishigami_bench(sizes=(32,), test_points=512)
    elif args.what is None:
        parser.error("say what to run: ishigami or compare (or --smoke)")
    elif args.what == "ishigami":
        ishigami_bench()
    else:
        compare(args.pce, args.saltelli, args.n, args.seed, args.design, args.refit)


if __name__ == "__main__":
    main()
