# Air-bladder anti-vibration glove, Dong et al. (2009), two-point model
# (finger- and palm-side layers). Source: Wang (2014) Table 2.1, Eqs. 2.10-2.18.
# Only valid with the bent-arm hand-arm models (hav=adewusi_6dof_*).
defaults:
  - two_point_schema
  - _self_
kind: two_point
source: "Dong et al. (2009); Wang (2014) Table 2.1"
finger_mass_kg: 0.02               # m_g1, Table 2.1
finger_stiffness_n_per_m: 327.3e3  # k_g1, Table 2.1 (327.3 kN/m)
finger_damping_ns_per_m: 75.20     # c_g1, Table 2.1
palm_mass_kg: 0.0673               # m_g2, Table 2.1
palm_stiffness_n_per_m: 177.4e3    # k_g2, Table 2.1 (177.4 kN/m)
palm_damping_ns_per_m: 88.80       # c_g2, Table 2.1
