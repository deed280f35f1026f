# Global sensitivity of the hand vibration and the cutting force to the design and
# operating parameters that Wang (2014) Chapter 4 varies one at a time, over the
# thesis's own ranges. Run it with
#   python -m hammerstudy study=sobol study.design=design_sensitivity study.n=1024
# A factor is `[low, high]` (absolute) or `{relative: [low, high]}` (times the value
# the composed configuration gives it, so nominal values stay in conf/ only).
description: >-
  Design parameters of Chapter 4 (orifice diameter, tool-body, striker, bolt and bit
  masses, workpiece properties, blow rate) over the thesis's ranges; nominal tool,
  6-DOF bent-arm hand at 30 N grip / 75 N push, bare hand.
outputs:
  - handle_acc_hw_rms_m_s2
  - cutting_force_peak_n
  - handle_acc_rms_m_s2
  - bit_acc_rms_m_s2
  - p_uc_max_pa
overrides: []
factors:
  tool.orifice_diameter_m: {relative: [0.6, 1.5]}                # Table 4.6
  tool.mass_body_kg: {relative: [0.75, 1.25]}                    # Table 4.7
  tool.mass_striker_kg: {relative: [0.8, 1.15]}                  # Table 4.8
  tool.mass_bolt_kg: {relative: [0.9, 1.1]}                      # Table 4.9
  tool.mass_bit_kg: {relative: [0.9, 1.1]}                       # Table 4.10
  workpiece.elastic_stiffness_n_per_m: {relative: [0.75, 1.25]}  # Table 4.14
  workpiece.plastic_stiffness_n_per_m: {relative: [0.75, 1.25]}  # Table 4.14
  workpiece.plastic_damping_ns_per_m: {relative: [0.75, 1.25]}   # Table 4.14
  tool.speed_bpm: [1300.0, 2600.0]                               # Table 4.13
