# ISO 10068:1998 four-DOF hand-arm model (z_h axis): serial chain
# handle = m1 -k1,c1- m2 -k2,c2- m3 -k3,c3- m4 -k4,c4- fixed support.
# Source: Wang (2014) Table 2.5, Fig. 2.6b. Parameters independent of hand forces
# (Wang (2014) section 2.6); Ch. 4 applies a 75 N net push to every model.
defaults:
  - serial_chain_schema
  - _self_
kind: serial_chain
source: "ISO 10068:1998; Wang (2014) Table 2.5"
push_n: 75.0   # net push [N], Wang (2014) Ch. 4
grip_n: 0.0    # not part of this model
masses_kg: [0.019, 0.0947, 0.655, 4.290]              # m1..m4, Table 2.5
stiffnesses_n_per_m: [3.00e5, 6.80e4, 1.99e2, 2.04e3] # k1..k4, Table 2.5
dampings_ns_per_m: [591.0, 203.0, 199.0, 239.0]       # c1..c4, Table 2.5
