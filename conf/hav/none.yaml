# No hand-arm dynamics: the hand only applies the static push force (rigid hand).
# Hand forces as the bent-arm nominal case, Wang (2014) Table 2.2 / Chapter 4.
defaults:
  - rigid_schema
  - _self_
kind: rigid
source: "No hand-arm model; static hand forces of Wang (2014) Ch. 4 nominal case"
push_n: 75.0   # net push [N], Wang (2014) Ch. 4 nominal case
grip_n: 30.0   # grip [N], Wang (2014) Table 2.2
