# Values shared by every study option; each option's file names this first and then
# sets what is its own.
defaults:
  - study_schema
  - _self_
design: ""             # a study file in studies/ (name or path), for grid/sobol/morris
name: ""               # the study id; empty: <kind>-<design>-<hash of the study>
n: 1024                # Sobol base samples, a power of two
second_order: false
estimator: jansen      # study=sobol: how the indices are estimated (jansen: Saltelli rows, Jansen estimators)
levels: 3              # grid levels per factor (Morris: levels of its grid)
trajectories: 16       # Morris trajectories
seed: 20141
n_jobs: 2              # worker processes (the machine's 2 cores)
num_resamples: 1000    # bootstrap resamples of the confidence intervals
conf_level: 0.95
impute: none           # none | mean | median: failed rows make Sobol analysis refuse unless set
store_dir: outputs/studies
progress: true
executor: loky         # loky (local cores) | dask (study.dask_address, or a LocalCluster) | submitit
dask_address: ""
submitit_folder: outputs/submitit   # executor=submitit: job files, shared with the nodes (not the store)
submitit_cluster: auto # auto (SLURM if sbatch is found, else local) | slurm | local
slurm_partition: ""    # executor=submitit: the partition (empty: the cluster's default)
timeout_min: 60        # executor=submitit: each job's time limit [min]
rows_per_job: 0        # executor=submitit: rows per job (0: the rows divided over study.n_jobs jobs)
trials: 0              # optimize, calibrate: trials (0: the study file's search.trials)
optuna_storage: ""     # study=optimize: an Optuna RDB URL (empty: optuna.db in the store)
