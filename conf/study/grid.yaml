# Full-factorial grid over the factors of a study file in studies/ (study.design=...),
# study.levels levels per factor.
defaults:
  - _common
  - _self_
kind: grid
design: speed_orifice_grid
