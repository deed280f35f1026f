# One simulation of the composed configuration.
defaults:
  - study_schema
  - _self_
kind: single
