# Adewusi (2009) six-DOF bent-arm hand-arm model, 30 N grip / 50 N push.
# Source: Wang (2014) Table 2.2 (Adewusi 2009), Eqs. 2.1-2.9.
defaults:
  - bent_arm_schema
  - _self_
kind: bent_arm
source: "Adewusi (2009); Wang (2014) Table 2.2, 50 N push / 30 N grip"
push_n: 50.0   # net push [N], Table 2.2 column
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
finger_tissue_damping_ns_per_m: 103.14            # c1, Table 2.2
palm_tissue_damping_ns_per_m: 33.68               # c2, Table 2.2
finger_palm_damping_ns_per_m: 2.09                # c3, Table 2.2
wrist_damping_ns_per_m: 147.86                    # cw, Table 2.2
elbow_damping_ns_per_m: 103.99                    # ce, Table 2.2
shoulder_damping_ns_per_m: 28.9                   # cs, Table 2.2
elbow_rotational_damping_nms_per_rad: 2.24        # Ce, Table 2.2
shoulder_rotational_damping_nms_per_rad: 2.52     # Cs, Table 2.2
trunk_rotational_damping_nms_per_rad: 53.49       # Cb, Table 2.2
finger_tissue_stiffness_n_per_m: 94714.0          # k1, Table 2.2
palm_tissue_stiffness_n_per_m: 53750.0            # k2, Table 2.2
finger_palm_stiffness_n_per_m: 6478.0             # k3, Table 2.2
wrist_stiffness_n_per_m: 14155.0                  # kw, Table 2.2
elbow_stiffness_n_per_m: 2763.6                   # ke, Table 2.2
shoulder_stiffness_n_per_m: 4467.0                # ks, Table 2.2
elbow_rotational_stiffness_nm_per_rad: 537.1      # Ke, Table 2.2
shoulder_rotational_stiffness_nm_per_rad: 605.3   # Ks, Table 2.2
trunk_rotational_stiffness_nm_per_rad: 1353.3     # Kb, Table 2.2
