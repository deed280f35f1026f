"""What a job runs (config group ``study``): one simulation, a study or the thesis.

Every field is declared once here, with its range; the values shared by every option
are in ``conf/study/_common.yaml`` and the Hydra schema is generated from
this class. Which keys each kind of study reads is declared by the kind
(:mod:`hammerstudy.kinds`).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from ..models.validation import check_declared, declared

__all__ = ["StudySettings", "EXECUTORS"]

#: Where a study's rows run (``hammerstudy.study.runner``; docs/cluster.md).
EXECUTORS = ("loky", "dask", "submitit")


@dataclass(frozen=True)
class StudySettings:
    """The ``study.*`` keys."""

    #: the app checks it: ``single``, ``chapter4`` or a study kind (:mod:`hammerstudy.kinds`)
    kind: str = declared("what the job runs")
    design: str = declared("study file: a name in the package's studies (or "
                           "--config-dir) or a path to a .yaml file")
    name: str = declared("study id; empty: <kind>-<design>-<hash of the study>")
    n: int = declared("Sobol base samples N (study=uncertainty: rows), a power of two",
                      low=2, high=2**20)
    second_order: bool = declared("also sample and analyse second-order Sobol indices")
    levels: int = declared("grid levels per factor (Morris: levels of its grid)", low=2,
                           high=64)
    trajectories: int = declared("Morris trajectories", low=2, high=10000)
    seed: int = declared("seed of the design and the bootstrap", low=0, high=2**32 - 1)
    n_jobs: int = declared("worker processes (-1: all cores)", low=-1, high=256)
    num_resamples: int = declared("bootstrap resamples of the confidence intervals",
                                  low=10, high=100000)
    conf_level: float = declared("confidence level of the intervals", low=0.5, high=1.0,
                                 open_high=True)
    impute: str = declared("what a Sobol or Morris analysis does with failed rows",
                           choices=("none", "mean", "median"))
    store_dir: str = declared("directory of the study stores (relative: to the working "
                              "directory)")
    progress: bool = declared("show a progress bar with rate and ETA")
    executor: str = declared("where the rows run", choices=EXECUTORS)
    dask_address: str = declared("dask scheduler address (empty: a local cluster)")
    trials: int = declared("search trials of study=optimize|calibrate (0: the study "
                           "file's search.trials)", low=0, high=10**6)
    optuna_storage: str = declared("Optuna storage URL of study=optimize (empty: an SQLite "
                                   "database in the study's store directory)")
    submitit_folder: str = declared("study.executor=submitit: submitit's job folder (jobs, "
                                    "results, logs), on a file system the nodes share",
                                    default="outputs/submitit")
    submitit_cluster: str = declared("study.executor=submitit: where its jobs run (auto: "
                                     "SLURM if sbatch is found, else local processes)",
                                     choices=("auto", "slurm", "local"), default="auto")
    slurm_partition: str = declared("study.executor=submitit: the SLURM partition (empty: "
                                    "the cluster's default)", default="")
    timeout_min: int = declared("study.executor=submitit: each job's time limit", unit="min",
                                low=1, high=100000, default=60)
    rows_per_job: int = declared("study.executor=submitit: rows per job (0: the rows "
                                 "divided over study.n_jobs jobs)", low=0, high=10**6,
                                 default=0)
    estimator: str = declared("how study=sobol estimates its indices (one of "
                              "hammerstudy.study.sobol_estimators.ESTIMATORS)",
                              default="jansen")

    def __post_init__(self) -> None:
        check_declared(self, "study")
        if self.n_jobs == 0:
            raise ValueError("study.n_jobs = 0 is out of range: must be >= 1, or -1 for "
                             "every core")
        if self.executor != "submitit" and (self.slurm_partition or self.rows_per_job):
            key = "study.slurm_partition" if self.slurm_partition else "study.rows_per_job"
            raise ValueError(f"{key} has no effect with study.executor={self.executor}: it "
                             "is read by study.executor=submitit only; drop it or choose "
                             "that executor")
        if self.name and not _STUDY_NAME.fullmatch(self.name):
            raise ValueError(
                f"study.name = {self.name!r} is not allowed: must be a plain directory name "
                "(letters, digits, '.', '_', '-'; not starting with '.'), which becomes "
                "<study.store_dir>/<study.name>"
            )


_STUDY_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9._-]{0,199}")
