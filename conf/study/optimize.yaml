# Multi-objective design search with Optuna inside this one job, over the factors of a
# study file (its objectives, constraints and search: sampler, trials, seed, batch).
defaults:
  - _common
  - _self_
kind: optimize
design: design_optimization
