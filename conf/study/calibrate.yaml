# Fit named parameters (a study file's factors, with their bounds) to target values by
# weighted least squares: the study file's targets CSV, fitted on its fit_groups and
# validated on the rest (search.trials: parameter vectors of a global
# Optuna search; search.polish: the most least-squares iterations after it).
defaults:
  - _common
  - _self_
kind: calibrate
design: thesis_calibration
