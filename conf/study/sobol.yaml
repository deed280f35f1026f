# Sobol' indices (Saltelli sampling, Jansen estimators, bootstrap confidence intervals)
# over the factors of a study file in studies/ (study.design=...). Runs: N (D + 2),
# N (2D + 2) with study.second_order=true; N = study.n, a power of two.
defaults:
  - _common
  - _self_
kind: sobol
design: design_sensitivity
