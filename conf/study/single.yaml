# One simulation of the composed configuration.
defaults:
  - _common
  - _self_
kind: single
