# Which design lowers the operator's exposure without losing blow energy? A
# multi-objective search (NSGA-II) over the design parameters Chapter 4 varies one at a
# time (Tables 4.6-4.10), over the thesis's ranges, at the nominal operating point
# (1830 bpm, 6-DOF bent-arm hand at 30 N grip / 75 N push, energy dissipator):
#   python -m hammerstudy study=optimize study.design=design_optimization
# The first trial is the nominal design; the report marks it on the Pareto front.
description: >-
  Minimise the weighted handle vibration and maximise the blow energy over the orifice
  diameter and the body, striker, bolt and bit masses, keeping the working cycle and the
  thesis's nominal cutting force.
objectives:
  - {metric: handle_acc_hw_rms_m_s2, direction: minimize}
  - {metric: blow_energy_j, direction: maximize}
constraints:
  - regime == working
  - cutting_force_peak_n >= 3756   # the thesis's nominal peak (Table 4.12): keep the breaking force
search: {sampler: nsga2, trials: 160, seed: 1, batch: 16, population: 16}
outputs: [handle_acc_hw_rms_m_s2, blow_energy_j, cutting_force_peak_n]
overrides: []
factors:
  tool.orifice_diameter_m: {relative: [0.6, 1.5]}   # Table 4.6
  tool.mass_body_kg: {relative: [0.75, 1.25]}       # Table 4.7
  tool.mass_striker_kg: {relative: [0.8, 1.15]}     # Table 4.8
  tool.mass_bolt_kg: {relative: [0.9, 1.1]}         # Table 4.9
  tool.mass_bit_kg: {relative: [0.9, 1.1]}          # Table 4.10
