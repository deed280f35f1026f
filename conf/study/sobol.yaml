# Sobol' indices (Saltelli sampling, Jansen estimators, bootstrap confidence intervals)
# over the factors of a study file in studies/ (study.design=...).
defaults:
  - study_schema
  - _self_
kind: sobol
design: design_sensitivity
n: 1024            # base samples, a power of two: N (D + 2) runs, N (2D + 2) with second order
second_order: false
seed: 20141
