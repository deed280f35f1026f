# Can a flexible handle (a mass on a spring-damper to the tool body, docs/model.md
# "Flexible handle") bring the model to the laboratory measurements of Wang (2014)
# Tables 4.3-4.5 (1830 bpm, 78 N push: handle r.m.s. 27.19 m/s², a_hw 5.51 m/s²) while
# the thesis's nominal tool values (P_UC, bit acceleration, cutting force) stay?
#   python -m hammerstudy study=calibrate study.design=lab_handle_calibration
# The result is in docs/studies.md, "The laboratory and a flexible handle".
description: >-
  Handle mass, mount stiffness and mount damping fitted to the laboratory handle
  accelerations (Tables 4.3-4.5) and the nominal tool values (Tables 4.6, 4.13).
targets: lab_targets.csv           # written by scripts/make_thesis_targets.py
fit_groups: [lab, tool]
search: {sampler: tpe, trials: 96, batch: 8, polish: 10, seed: 0}
overrides: []
factors:
  tool.handle_mass_kg: [0.05, 1.0]
  tool.handle_stiffness_n_per_m: {low: 1.0e4, high: 1.0e7, scale: log}
  tool.handle_damping_ns_per_m: {low: 1.0, high: 3000.0, scale: log}
