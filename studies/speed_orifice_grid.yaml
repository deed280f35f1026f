# A small grid: blow rate against orifice diameter (Tables 4.6 and 4.13), for
#   python -m hammerstudy study=grid study.design=speed_orifice_grid
description: Blow rate x orifice diameter, nominal tool and 6-DOF hand.
outputs: [handle_acc_hw_rms_m_s2, handle_acc_rms_m_s2, cutting_force_peak_n, p_uc_max_pa]
overrides: []
factors:
  tool.speed_bpm: [1300.0, 2600.0]
  tool.orifice_diameter_m: {relative: [0.6, 1.5]}
