# Reynolds & Soedel (1972) single-DOF hand-arm model (z_h axis).
# Source: Wang (2014) Table 2.4, Fig. 2.6a. The parameters are not related to the hand
# forces (Wang (2014) section 2.6); Ch. 4 applies a 75 N net push to every model.
defaults:
  - one_dof_schema
  - _self_
kind: one_dof
source: "Reynolds & Soedel (1972); Wang (2014) Table 2.4"
push_n: 75.0                # net push [N], Wang (2014) Ch. 4
grip_n: 0.0                 # not part of this model
mass_kg: 0.103              # m1, Table 2.4
stiffness_n_per_m: 3.65e3   # k1, Table 2.4
damping_ns_per_m: 39.5      # c1, Table 2.4
