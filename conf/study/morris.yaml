# Morris elementary-effects screening over the factors of a study file in studies/.
defaults:
  - study_schema
  - _self_
kind: morris
design: design_sensitivity
trajectories: 16
levels: 4
seed: 20141
