# Every case of the thesis's Tables 4.3-4.14, each thesis value beside ours.
defaults:
  - _common
  - _self_
kind: chapter4
