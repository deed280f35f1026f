# The values the thesis does not give, fitted to its own tables: the control-spring
# rate k_S, the upper control disk L_UCD, the bushing length L_CB and a seal leak of
# the upper chamber. Fitted on the nominal case and Tables 4.6-4.8 and 4.13, validated
# on Tables 4.9, 4.10, 4.12 and 4.14 (docs/model.md, "Calibration"):
#   python -m hammerstudy study=calibrate study.design=thesis_calibration
description: >-
  k_S, L_UCD, L_CB and the seal leak fitted to Wang (2014) Tables 4.5-4.8 and 4.13,
  validated on Tables 4.9, 4.10, 4.12 and 4.14.
targets: thesis_targets.csv        # written by scripts/make_thesis_targets.py
fit_groups: [nominal, "4.6", "4.7", "4.8", "4.13"]
change_weight: 3.0     # the tables' changes from their nominal rows count three times a value
# trials: parameter vectors of the global TPE search, `batch` at a time; polish: the
# most least-squares iterations from the best of them
search: {sampler: tpe, trials: 96, batch: 8, polish: 10, seed: 0}
overrides: []
factors:
  tool.spring_rate_n_per_m: [1500.0, 8000.0]            # k_S, Eq. 3.21
  tool.upper_disk_length_m: [0.0260, 0.0290]            # L_UCD, Eq. 3.3
  tool.bushing_length_m: [0.0300, 0.0370]               # L_CB, Eqs. 3.5-3.13
  tool.leak_area_m2: {low: 1.0e-9, high: 1.0e-6, scale: log}   # seal leak (beyond the thesis)
