# Bare hand: no anti-vibration glove.
defaults:
  - none_schema
  - _self_
kind: none
source: "bare hand"
