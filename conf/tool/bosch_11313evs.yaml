# BOSCH 11313 EVS electro-pneumatic chipping hammer.
# Source: Wang (2014), Appendix (geometry, masses, air), Table 3.4 (contact pairs),
# §3.3; values marked "not in thesis" were chosen by scans of the model (docs/model.md, "Values the thesis does not give").
defaults:
  - tool_schema
  - _self_
source: "Wang (2014) Appendix, Table 3.4"
speed_bpm: 1830.0                 # nominal blow rate, §4.2 (30.5 Hz)
min_speed_bpm: 1300.0             # tool's speed range, §3.2
max_speed_bpm: 2600.0
allow_speed_outside_range: false
crank_radius_m: 0.01608           # r, Appendix
rod_length_m: 0.06198             # l_rod, Appendix
upper_chamber_area_m2: 8.0174e-4  # A_UC, Appendix
orifice_count: 4                  # A_UH = 4 π D_UH²/4 = 4.9265e-5 m², Appendix
orifice_diameter_m: 0.00396       # D_UH, Appendix
orifice_position_m: 0.10913       # L_UH, Appendix
min_piston_striker_gap_m: 0.0188  # (L_SP)min, Appendix
striker_upper_length_m: 0.00501   # L_SU, Appendix
min_bolt_striker_gap_m: 0.04539   # (L_BS)min, Appendix
min_bolt_body_gap_m: 0.16257      # (L_BC)min, Appendix
min_bit_bolt_gap_m: 0.05885       # (L_TB)min, Appendix
max_bushing_position_m: 0.14642   # (L_CBC)max, Appendix
upper_disk_length_m: 0.0275       # L_UCD, not in thesis (docs/model.md scans)
bushing_length_m: 0.033           # L_CB, not in thesis (docs/model.md scans)
spring_preload_n: 70.0            # (F_S)min, Appendix
spring_rate_n_per_m: 3000.0       # k_S, not in thesis (docs/model.md scans)
mass_body_kg: 4.35                # M_C, Appendix
mass_striker_kg: 0.20262          # M_S, Appendix
mass_bolt_kg: 0.19408             # M_B, Appendix
mass_bit_kg: 0.5455               # M_T, Appendix
striker_friction_ns_per_m: 6.5    # c_FS, Appendix
bit_friction_ns_per_m: 0.5        # c_FT, Appendix
striker_bolt_stiffness_n_per_m: 1.06464e7  # K_SB, Table 3.4
striker_bolt_damping_ns_per_m: 33.9        # C_SB, Table 3.4
bolt_bit_stiffness_n_per_m: 6.8327e6       # K_BT, Table 3.4
bolt_bit_damping_ns_per_m: 32.7            # C_BT, Table 3.4
bolt_body_stiffness_n_per_m: 6.345e5       # K_CB, Table 3.4
bolt_body_damping_ns_per_m: 148.1          # C_CB, Table 3.4
atmospheric_pressure_pa: 1.01e5            # P_a, Appendix
atmospheric_density_kg_m3: 1.293           # ρ_a, Appendix
heat_capacity_ratio: 1.4                   # γ, Appendix
gravity_m_s2: 9.8                          # g, §3.3.4
# Options beyond the thesis (off reproduces the thesis)
choked_flow: false                # sonic limit on orifice flow above P/P_a = 1.89
clip_contact_forces: false        # contact forces never tensile
leak_area_m2: 0.0                 # seal leak of the upper chamber [m²]; 0: the thesis leak-free chamber (default); e.g. 3e-7, an unringed piston in an H7/f7 running fit (docs/model.md#the-seal-leak)
handle_mass_kg: 0.0               # > 0: the handle is a mass on a spring-damper to the body
handle_stiffness_n_per_m: 1.0e6   # its mount (used only with handle_mass_kg > 0)
handle_damping_ns_per_m: 100.0
