"""Sobol' indices from a polynomial chaos expansion (``study.estimator=pce``) against
closed forms and against Saltelli's estimators.

    python benchmarks/bench_pce.py ishigami            # the expansions on Ishigami's function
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


def ishigami_bench() -> None:
    from hammerstudy.study.chaos import Marginal, fit_chaos
    from hammerstudy.study.design import Factor, sobol_points_design
    from hammerstudy.study.sensitivity import ISHIGAMI_ANALYTIC, ISHIGAMI_BOUNDS, ishigami

    factors = [Factor(f"x{i}", *ISHIGAMI_BOUNDS) for i in (1, 2, 3)]
    exact = np.array([ISHIGAMI_ANALYTIC["S1"], ISHIGAMI_ANALYTIC["ST"]])
    test = np.random.default_rng(99).uniform(*ISHIGAMI_BOUNDS, size=(4096, 3))
    y_test = ishigami(test)

    def r2(pred):
        return 1 - np.sum((pred - y_test) ** 2) / np.sum((y_test - y_test.mean()) ** 2)

    print(f"# Ishigami (a = 7, b = 0.1); load average {_common.load_average()}")
    print("| points | expansion | R² (4096 fresh points) | fit time [s] | max |index - exact| |")
    print("|---|---|---|---|---|")
    for n in (64, 128, 256):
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
        print(f"| {n} | old: Hermite least squares, degree <= 3 | {r2(old(test)):.4f} | "
              f"{t_old:.3f} | {err_old:.3f} (Saltelli on it) |")
        print(f"| {n} | sparse (OpenTURNS LARS), degree {new.degree}, "
              f"{len(new.coefficients)} terms | {r2(new.predict(test)):.6f} | {t_new:.3f} | "
              f"{err_new:.4f} (coefficients) |")
    print()
    print(*_common.machine_lines(), sep="\n")


# ---------------------------------------------------------------- pce vs Saltelli
def _rows(store: Path) -> pd.DataFrame:
    results = store / "results.parquet"
    if results.is_file():
        frame = pd.read_parquet(results)
    else:  # an unfinished study: its streamed parts
        frame = pd.concat([pd.read_parquet(p) for p in sorted((store / "parts").glob("*.parquet"))])
    return frame.drop_duplicates("sample_index", keep="last").sort_values("sample_index")


def _refit(pce_store: Path, design: str) -> pd.DataFrame:
    """The expansion's S1/ST (no intervals) of every metric of the study file and the
    extra outputs, fitted to the store's rows over the study file's factors as the
    estimator fits them."""
    import hammerstudy as hs
    from hammerstudy.study.chaos import fit_chaos
    from hammerstudy.study.chaos_sobol import marginals_of
    from hammerstudy.study.design import problem_from_factors
    from hammerstudy.study.study_file import design_factors, load_study_file

    study_file = load_study_file(design)
    factors = design_factors(study_file, hs.default_case(list(study_file.overrides)))
    problem = problem_from_factors(factors)
    rows = _rows(pce_store)
    X = rows[[f"cfg.{f.name}" for f in factors]].to_numpy(dtype=float)
    X = np.column_stack([np.log10(X[:, i]) if f.scale == "log" else X[:, i]
                         for i, f in enumerate(factors)])
    records = []
    for m in (*study_file.outputs, "blow_energy_j", "impact_power_w"):
        y = rows[m].to_numpy(dtype=float)
        ok = np.isfinite(y)
        first, total = fit_chaos(X[ok], y[ok], marginals_of(problem)).sobol()
        for f, s1, st in zip(factors, first, total, strict=True):
            records.append({"metric": m, "factor": f.name, "S1": s1, "ST": st,
                            "ST_low": np.nan, "ST_high": np.nan})
    return pd.DataFrame(records).set_index(["metric", "factor"])


def compare(pce_store: Path, saltelli_store: Path, n: int, seed: int, design: str,
            refit: bool = False) -> None:
    from hammerstudy.study.sensitivity import analyze_sobol
    from hammerstudy.study.study_file import load_study_file

    if (pce_store / "sobol_indices.csv").is_file() and not refit:
        pce = pd.read_csv(pce_store / "sobol_indices.csv")
        pce = pce[pce["rows"] == "all"].set_index(["metric", "factor"])
    else:  # a store whose report is not written yet: the expansions' point estimates
        pce = _refit(pce_store, design)
    # the Saltelli design's columns come in the study file's order
    names = list(load_study_file(design).factors)
    rows = _rows(saltelli_store)
    need = n * (len(names) + 2)
    if (rows["sample_index"].to_numpy()[:need] != np.arange(need)).any() or len(rows) < need:
        raise SystemExit(f"{saltelli_store}: fewer than the {need} first rows of N = {n}")
    rows = rows.iloc[:need]
    problem = {"num_vars": len(names), "names": names, "bounds": [[0.0, 1.0]] * len(names),
               "calc_second_order": False}
    metrics = list(dict.fromkeys(pce.index.get_level_values("metric")))
    values = {m: rows[m].to_numpy(dtype=float) for m in metrics if m in rows}
    start = time.perf_counter()
    salt = analyze_sobol(problem, values, num_resamples=1000, seed=seed, impute=None)
    print(f"# pce store {pce_store.name} ({len(_rows(pce_store))} runs, "
          f"wall {_rows(pce_store)['wall_time_s'].sum():.0f} run-s) vs Saltelli N = {n} "
          f"({need} runs, wall {rows['wall_time_s'].sum():.0f} run-s; analysis "
          f"{time.perf_counter() - start:.1f} s); load average {_common.load_average()}")
    for m in metrics:
        if m not in salt:
            continue
        s = salt[m].table
        p = pce.loc[m]
        inside = []
        print(f"\n## {m}{' (target metric)' if m in TARGET_METRICS else ''}\n")
        print("| factor | ST pce [CI] | ST Saltelli ± CI | within CI + 0.05 |")
        print("|---|---|---|---|")
        for f in s.sort_values("ST", ascending=False).index:
            ok = abs(p.loc[f, "ST"] - s.loc[f, "ST"]) <= s.loc[f, "ST_conf"] + TOLERANCE
            inside.append(ok)
            print(f"| {f} | {p.loc[f, 'ST']:.3f} [{p.loc[f, 'ST_low']:.3f}, "
                  f"{p.loc[f, 'ST_high']:.3f}] | {s.loc[f, 'ST']:.3f} ± "
                  f"{s.loc[f, 'ST_conf']:.3f} | {'yes' if ok else 'NO'} |")
        top_p = list(p.sort_values("ST", ascending=False).index[:3])
        top_s = list(s.sort_values("ST", ascending=False).index[:3])
        print(f"\nall within: {all(inside)}; top three pce {top_p}, Saltelli {top_s}: "
              f"{'same set' if set(top_p) == set(top_s) else 'DIFFER'}"
              f"{', same order' if top_p == top_s else ''}")
    print()
    print(*_common.machine_lines(), sep="\n")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="what", required=True)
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
    if args.what == "ishigami":
        ishigami_bench()
    else:
        compare(args.pce, args.saltelli, args.n, args.seed, args.design, args.refit)


if __name__ == "__main__":
    main()
