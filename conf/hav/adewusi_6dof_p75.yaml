# Adewusi (2009) six-DOF bent-arm hand-arm model, 30 N grip / 75 N push.
# Source: Wang (2014) Table 2.2 (Adewusi 2009), Eqs. 2.1-2.9.
defaults:
  - bent_arm_schema
  - _self_
kind: bent_arm
source: "Adewusi (2009); Wang (2014) Table 2.2, 75 N push / 30 N grip"
push_n: 75.0   # net push [N], Table 2.2 column
grip_n: 30.0   # grip [N], Table 2.2
finger_tissue_mass_kg: 0.02   # m_tf, Table 2.2
finger_mass_kg: 0.11          # m_f, Table 2.2
palm_tissue_mass_kg: 0.03     # m_tp, Table 2.2
palm_mass_kg: 0.47            # m_p, Table 2.2
forearm_mass_kg: 1.09         # m_fa, Table 2.2
upper_arm_mass_kg: 1.73       # m_ua, Table 2.2
trunk_mass_kg: 29.51          # m_b, Table 2.2 (enters only through J_b)
# J_ua: Table 2.2 prints 0.061 kg m^2; erratum (docs/model.md): Table 2.3's
# upper-arm rotation modes (71.33 / 106.47 Hz) follow from 0.0061. The printed value
# stays selectable: hav.upper_arm_inertia_kg_m2=0.061
upper_arm_inertia_kg_m2: 0.0061   # J_ua, Table 2.2 prints 0.061 (erratum above)
trunk_inertia_kg_m2: 2.6598   # J_b, Table 2.2
elbow_lever_m: 0.1156         # l_ue, Table 2.2 (11.56 cm)
shoulder_lever_m: 0.0894      # l_us, Table 2.2 (8.94 cm)
trunk_height_m: 0.52          # h, Table 2.2 (52.00 cm)
finger_tissue_damping_ns_per_m: 109.1             # c1, Table 2.2
palm_tissue_damping_ns_per_m: 50.48               # c2, Table 2.2
finger_palm_damping_ns_per_m: 1.05                # c3, Table 2.2
wrist_damping_ns_per_m: 217.91                    # cw, Table 2.2
elbow_damping_ns_per_m: 207.25                    # ce, Table 2.2
shoulder_damping_ns_per_m: 13.85                  # cs, Table 2.2
elbow_rotational_damping_nms_per_rad: 3.36        # Ce, Table 2.2
shoulder_rotational_damping_nms_per_rad: 2.52     # Cs, Table 2.2
trunk_rotational_damping_nms_per_rad: 74.59       # Cb, Table 2.2
finger_tissue_stiffness_n_per_m: 96342.0          # k1, Table 2.2
palm_tissue_stiffness_n_per_m: 86729.0            # k2, Table 2.2
finger_palm_stiffness_n_per_m: 3239.0             # k3, Table 2.2
wrist_stiffness_n_per_m: 18566.0                  # kw, Table 2.2
elbow_stiffness_n_per_m: 449.1                    # ke, Table 2.2
shoulder_stiffness_n_per_m: 7804.4                # ks, Table 2.2
elbow_rotational_stiffness_nm_per_rad: 1812.7     # Ke, Table 2.2
shoulder_rotational_stiffness_nm_per_rad: 828.7   # Ks, Table 2.2
trunk_rotational_stiffness_nm_per_rad: 3007.7     # Kb, Table 2.2
