"""Design studies inside one Hydra job: ``study=grid``, ``study=sobol``, ``study=morris``.

A design row is not a Hydra job (Hydra costs 0.1-0.5 s a job, more than a run): the
job reads a study file from ``studies/`` (``study.design=design_sensitivity``), samples
the factors, runs the rows on ``study.n_jobs`` worker processes, streams every finished
batch into the run store (``<study.store_dir>/<study id>/``), collects it into
``results.parquet``, analyses it and writes the report beside it.

Study file (YAML)::

    description: ...
    outputs: [handle_acc_hw_rms_m_s2, ...]     # metrics to analyse
    overrides: []                              # applied to every row
    factors:
      tool.orifice_diameter_m: {relative: [0.6, 1.5]}   # x the composed value
      tool.speed_bpm: [1300.0, 2600.0]                  # absolute
"""

from __future__ import annotations

import functools
import hashlib
import json
import logging
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml
from omegaconf import DictConfig, OmegaConf

from .. import __version__
from ..study.design import (
    Factor,
    check_power_of_two,
    factors_from_spec,
    grid_design,
    morris_design,
    row_overrides,
    sobol_design,
)
from ..study.runner import run_design
from ..study.simulate import METRIC_NAMES, SEGMENT_METRICS
from ..study.store import EXECUTION_KEYS, RunStore, record_failure, record_from_result
from .compose import CONF_DIR

__all__ = [
    "StudyFile", "load_study_file", "study_factors", "check_study", "run_study", "evaluate_row",
]

log = logging.getLogger("hammerstudy")

#: Where study files live: ``studies/`` beside ``conf/``.
STUDIES_DIR = CONF_DIR.parent / "studies"

KNOWN_METRICS = tuple(METRIC_NAMES) + tuple(SEGMENT_METRICS.values())


@dataclass(frozen=True)
class StudyFile:
    name: str
    path: Path
    description: str
    outputs: tuple[str, ...]
    overrides: tuple[str, ...]
    factors: dict


def load_study_file(design: str) -> StudyFile:
    """Read ``studies/<design>.yaml`` (or the path ``design``) and check its fields."""
    if not design:
        raise ValueError(
            "study.design is empty: name a study file in studies/ "
            f"(available: {', '.join(available_study_files())})"
        )
    path = Path(design)
    if path.suffix not in (".yaml", ".yml"):
        path = STUDIES_DIR / f"{design}.yaml"
    if not path.is_file():
        raise ValueError(
            f"study.design = {design!r}: no study file {path} "
            f"(available: {', '.join(available_study_files())})"
        )
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as error:
        raise ValueError(f"study file {path} is not valid YAML: {error}") from None
    if not isinstance(data, dict):
        raise ValueError(f"study file {path}: expected a mapping with factors and outputs")
    unknown = set(data) - {"description", "outputs", "overrides", "factors"}
    if unknown:
        raise ValueError(
            f"study file {path}: unknown field(s) {sorted(unknown)}; allowed: "
            "description, outputs, overrides, factors"
        )
    outputs = tuple(data.get("outputs") or ())
    for metric in outputs:
        if metric not in KNOWN_METRICS:
            raise ValueError(
                f"study file {path}: unknown metric {metric!r} in outputs: "
                f"available metrics are {', '.join(KNOWN_METRICS)}"
            )
    if not data.get("factors"):
        raise ValueError(f"study file {path}: no factors")
    return StudyFile(
        path.stem,
        path,
        str(data.get("description", "")),
        outputs,
        tuple(data.get("overrides") or ()),
        dict(data["factors"]),
    )


def available_study_files() -> list[str]:
    return sorted(p.stem for p in STUDIES_DIR.glob("*.yaml"))


def study_factors(study_file: StudyFile, cfg: DictConfig) -> list[Factor]:
    """Factors with absolute bounds: ``relative`` ranges times the composed value."""
    spec = {}
    for name, body in study_file.factors.items():
        if isinstance(body, dict) and "relative" in body:
            nominal = OmegaConf.select(cfg, name, default=None)
            if not isinstance(nominal, int | float) or isinstance(nominal, bool):
                raise ValueError(
                    f"factors.{name}: no numeric config value to scale "
                    f"(study file {study_file.path})"
                )
            low, high = body["relative"]
            rest = {k: v for k, v in body.items() if k != "relative"}
            spec[name] = {"low": float(low) * nominal, "high": float(high) * nominal, **rest}
        else:
            if OmegaConf.select(cfg, name, default=None) is None:
                raise ValueError(
                    f"factors.{name}: not a key of the configuration (study file {study_file.path})"
                )
            spec[name] = body
    return factors_from_spec(spec)


#: Fault injection for testing failure isolation: ``HAMMERSTUDY_FAULTS="raise@2,
#: diverge@7,crash@11"`` makes those sample indices raise, diverge (a crank radius
#: that drives the piston into the striker) or kill their worker process.
FAULTS_ENV = "HAMMERSTUDY_FAULTS"


def _injected_fault(index: int) -> str | None:
    for item in os.environ.get(FAULTS_ENV, "").split(","):
        kind, _, at = item.partition("@")
        if at.strip().isdigit() and int(at) == index:
            return kind.strip()
    return None


def evaluate_row(
    index: int, row: dict, *, base_overrides: tuple[str, ...], study_id: str, group_choices: dict
) -> dict:
    """Run one design row in a worker and return its store record (failures included)."""
    from . import build  # imported in the worker

    overrides = [*base_overrides, *row_overrides(row)]
    fault = _injected_fault(index)
    if fault == "crash":
        os._exit(13)
    if fault == "diverge":
        overrides.append("tool.crank_radius_m=0.04")
    try:
        if fault == "raise":
            raise RuntimeError(f"fault injected at sample {index} ({FAULTS_ENV})")
        result = build.simulate(overrides)
    except Exception as error:  # noqa: BLE001 - every failure becomes a row
        kind = getattr(error, "kind", "exception")
        return record_failure(
            _config_of(overrides),
            study_id=study_id,
            sample_index=index,
            error=error,
            kind=kind,
            group_choices=group_choices,
            overrides=overrides,
        )
    record = record_from_result(
        result,
        study_id=study_id,
        sample_index=index,
        group_choices=group_choices,
        overrides=overrides,
    )
    record.pop("kind", None)
    return record


def _config_of(overrides) -> dict | None:
    """The resolved config of a row (its run id is that of a success), or None when the
    overrides do not even compose."""
    from .compose import compose

    try:
        return OmegaConf.to_container(compose(list(overrides)), resolve=True)
    except Exception:  # noqa: BLE001 - then the run id is the hash of the overrides
        return None


def _normalise(records: list[dict], study_id: str, group_choices: dict, overrides_of) -> list[dict]:
    """Runner failure records (a crashed worker) become store rows too."""
    out = []
    for rec in records:
        if "run_id" in rec:
            out.append({k: v for k, v in rec.items() if k != "kind"})
            continue
        index = int(rec["sample_index"])
        overrides = overrides_of(index)
        out.append(record_failure(_config_of(overrides), study_id=study_id, sample_index=index,
                                  error=rec.get("error") or "worker failed",
                                  kind=rec.get("kind") or "crash",
                                  group_choices=group_choices, overrides=overrides))
    return out


#: Study settings that decide which runs a design holds; the others (workers, executor,
#: progress, store, bootstrap) say how it is run or analysed and leave its id alone.
DESIGN_FIELDS = ("kind", "design", "n", "second_order", "levels", "trajectories", "seed")


def _study_id(kind: str, study_file: StudyFile, cfg: DictConfig, base: tuple[str, ...]) -> str:
    """``<kind>-<design>-<hash>``: the hash of the design settings, the study file, the
    resolved configuration every row starts from and the package version, so that a
    changed value in ``conf/`` or a new version starts a new study."""
    resolved = OmegaConf.to_container(cfg, resolve=True)
    model = {k: v for k, v in resolved.items() if k not in EXECUTION_KEYS}
    text = json.dumps(
        {
            "design": {f: resolved["study"][f] for f in DESIGN_FIELDS},
            "config": model,
            "base": list(base),
            "file": study_file.path.read_text(),
            "version": __version__,
        },
        sort_keys=True,
        default=str,
    )
    return f"{kind}-{study_file.name}-{hashlib.sha256(text.encode()).hexdigest()[:8]}"


def _one_per_sample(frame):
    """The row of each sample index the analysis uses: a successful one if any (a retry
    after a failure), else the latest."""
    if frame.empty:
        return frame
    order = frame.assign(_failed=frame["status"] == "failed").sort_values(
        ["sample_index", "_failed", "finished_at"], ascending=[True, True, False]
    )
    return order.drop_duplicates("sample_index").drop(columns="_failed")


def check_study(cfg: DictConfig) -> None:
    """Validate a design study's file, factors and sample size before anything runs."""
    study_file = load_study_file(cfg.study.design)
    study_factors(study_file, cfg)
    if cfg.study.kind == "sobol":
        check_power_of_two(cfg.study.n, field="study.n")


def run_study(cfg: DictConfig, overrides: list[str], group_choices: dict) -> Path:
    """Run the design study of ``cfg.study`` and write its store and report."""
    study = cfg.study
    study_file = load_study_file(study.design)
    factors = study_factors(study_file, cfg)
    execution = ("study", "rerun", "resume", "force", "hydra")
    base = tuple(o for o in overrides if not o.lstrip("+~").startswith(execution))
    base = (*study_file.overrides, *base)
    problem = samples = None
    if study.kind == "grid":
        rows = grid_design(factors, study.levels)
    elif study.kind == "sobol":
        check_power_of_two(study.n, field="study.n")
        problem, samples, rows = sobol_design(
            factors, study.n, study.seed, calc_second_order=study.second_order
        )
    else:
        problem, samples, rows = morris_design(
            factors, study.trajectories, study.levels, seed=study.seed
        )
    study_id = study.name or _study_id(study.kind, study_file, cfg, base)
    root = Path(study.store_dir) / study_id
    store = RunStore(root, config_yaml=OmegaConf.to_yaml(cfg))
    todo = list(range(len(rows)))
    if cfg.resume and not cfg.force:
        done = _stored_indices(store, study_id)
        todo = [i for i in todo if i not in done]
        if done:
            log.info("study %s: resuming, %d of %d runs already stored", study_id,
                     len(rows) - len(todo), len(rows))
    log.info("study %s: %d runs of %s on %d workers (%s) -> %s", study_id, len(todo),
             study_file.name, study.n_jobs, study.executor, root)
    evaluate = functools.partial(
        evaluate_row, base_overrides=base, study_id=study_id, group_choices=group_choices
    )
    if todo:
        run_design(
            [rows[i] for i in todo],
            evaluate,
            sample_indices=todo,
            n_jobs=study.n_jobs,
            progress=study.progress,
            desc=study_id,
            backend=study.executor,
            dask_address=study.dask_address or None,
            on_result=lambda batch: store.write_part(
                _normalise(batch, study_id, group_choices,
                           lambda i: [*base, *row_overrides(rows[i])])
            ),
        )
    store.collect()
    summary = failure_summary(_one_per_sample(store.read(study_id)))
    log.info("study %s: %d rows stored; %s", study_id, len(rows), summary or "no failures")
    _analyse(study, study_file, factors, problem, samples, store, study_id, root, summary)
    return root


def _stored_indices(store: RunStore, study_id: str) -> set[int]:
    """Sample indices already stored with status ok or weak-regime (what resume skips)."""
    if not store.files():
        return set()
    frame = store.read(study_id)
    if frame.empty:
        return set()
    ok = frame["status"].isin(("ok", "weak-regime"))
    return {int(i) for i in frame.loc[ok, "sample_index"]}


def failure_summary(frame) -> str:
    """``"3 failed: diverged 2, timeout 1"``, or ``""`` when no row failed."""
    if frame.empty or "status" not in frame:
        return ""
    failed = frame[frame["status"] == "failed"]
    if failed.empty:
        return ""
    kinds = failed["error_kind"].fillna("unknown").value_counts()
    return f"{len(failed)} failed: " + ", ".join(f"{k} {v}" for k, v in kinds.items())


def _analyse(study, study_file, factors, problem, samples, store, study_id, root: Path,
             summary: str) -> None:
    from ..study import report as report_module
    from ..study.sensitivity import analyze_morris, analyze_sobol, convergence

    frame = _one_per_sample(store.read(study_id))
    outputs = list(study_file.outputs) or ["handle_acc_hw_rms_m_s2"]
    report_module.check_metrics(outputs, [c for c in frame.columns if c in KNOWN_METRICS])
    failed = int((frame["status"] == "failed").sum())
    weak = frame.loc[frame["status"] == "weak-regime", "regime"].value_counts().to_dict()
    extra = [f"**Failed runs:** {summary}."] if summary else []
    if weak:
        extra.append(
            f"**{sum(weak.values())} of {len(frame)} runs did not reach a settled working "
            "cycle** (" + ", ".join(f"{k}: {v}" for k, v in weak.items()) + "). They are "
            "kept in the analysis: the indices describe the tool as it behaves from the "
            "chosen initial state, regime changes included. `sim.initial_state="
            "continuation` starts every run from the settled nominal cycle instead."
        )
    if study.kind == "grid":
        report_module.write_grid_report(
            root,
            frame,
            factors=[f"cfg.{f.name}" for f in factors],
            metrics=outputs,
            variant=None,
            title=f"Grid study {study_id}",
            study_id=study_id,
            extra_lines=extra,
        )
        return
    values = {
        m: frame[m].to_numpy(dtype=float) if m in frame else np.full(len(frame), np.nan)
        for m in outputs
    }
    if study.kind == "morris":
        impute = None if study.impute == "none" else study.impute
        try:
            results = analyze_morris(problem, samples, values, seed=study.seed, impute=impute,
                                     num_resamples=study.num_resamples,
                                     conf_level=study.conf_level)
        except ValueError as error:
            raise ValueError(
                f"Morris analysis of {study_id} refused: {str(error).splitlines()[0]} "
                f"({summary}); run the study again to retry the failed rows, or set "
                "study.impute=mean|median"
            ) from error
        report_module.write_morris_report(
            root, results, title=f"Morris screening {study_id}", study_id=study_id,
            trajectories=study.trajectories, levels=study.levels, seed=study.seed,
            n_runs=len(frame), n_failed=failed, factors=factors, extra_lines=extra,
        )
        return
    impute = None if study.impute == "none" else study.impute
    try:
        results = analyze_sobol(
            problem,
            values,
            calc_second_order=study.second_order,
            num_resamples=study.num_resamples,
            conf_level=study.conf_level,
            seed=study.seed,
            impute=impute,
        )
    except ValueError as error:
        raise ValueError(
            f"Sobol analysis of {study_id} refused: {str(error).splitlines()[0]} "
            f"({summary}); run the study again to retry the failed rows (resume keeps "
            "the others), or set study.impute=mean|median; the rows are in "
            f"{store.results_path}"
        ) from error
    curves = {}
    if study.n >= 32:
        ns = [2**k for k in range(4, int(math.log2(study.n)) + 1)]
        for metric, y in values.items():
            if np.isfinite(y).all():
                curves[metric] = convergence(
                    problem, y, ns, seed=study.seed, calc_second_order=study.second_order
                )
    report_module.write_sobol_report(
        root,
        results,
        convergence=curves,
        title=f"Sobol' indices: {study_file.description}",
        study_id=study_id,
        n_base=study.n,
        seed=study.seed,
        n_failed=failed,
        factors=factors,
        extra_lines=extra,
    )
