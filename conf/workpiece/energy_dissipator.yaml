# Steel-ball energy dissipator (ISO 8662-2 test rig). Source: Wang (2014) Table 3.1,
# Eqs. 3.27-3.29.
defaults:
  - workpiece_schema
  - _self_
source: "Wang (2014) Table 3.1"
elastic_stiffness_n_per_m: 1.05e7   # K_E, Table 3.1
plastic_stiffness_n_per_m: 6.5e5    # K_P, Table 3.1
plastic_damping_ns_per_m: 2500.0    # C_P, Table 3.1
tip_separation: false               # thesis keeps the tip in contact (§3.4)
