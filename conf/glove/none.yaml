# Bare hand: no anti-vibration glove.
defaults:
  - glove_schema
  - _self_
kind: none
source: "bare hand"
