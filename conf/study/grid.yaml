# Full-factorial grid over the factors of a study file in studies/ (study.design=...),
# study.levels levels per factor unless the file gives a factor its own.
defaults:
  - study_schema
  - _self_
kind: grid
design: design_sensitivity
levels: 3
