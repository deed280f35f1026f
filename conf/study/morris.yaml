# Morris elementary-effects screening over the factors of a study file in studies/.
defaults:
  - _common
  - _self_
kind: morris
design: design_sensitivity
levels: 4          # Morris's own grid (Morris 1991; 4 is the usual choice)
