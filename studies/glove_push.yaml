# Does the air-bladder anti-vibration glove lower what reaches the operator, and does
# the answer depend on how hard the operator pushes? Every sample of the tolerance
# study's scatter (tolerance_exposure.yaml: the tool's manufacturing tolerances, the
# workpiece, the blow-rate setting, 2-6 h a day; its push force 50 or 75 N) runs with
# the bare hand and with the glove, so the difference is paired:
#   python -m hammerstudy study=compare study.design=glove_push
# The answer, and what it cost, is in docs/studies.md ("Comparison studies").
description: >-
  Bare hand against the air-bladder glove (Dong et al. 2009) on the bent-arm hand at 50
  or 75 N push, every sample of the tolerance study's scatter under both.
outputs: [handle_acc_hw_rms_m_s2, a8_m_s2, palm_acc_rms_m_s2, fingers_acc_rms_m_s2, blow_energy_j,
          cutting_force_peak_n]
overrides: []
variants:
  bare hand: [glove=none]
  air-bladder glove: [glove=dong_air_bladder]
factors:
  # die-cast aluminium housing with motor and gearing: ISO 8062-3 grades the mass
  # tolerance of castings at a few per cent; +-3 % assumed, sd 1 %
  tool.mass_body_kg: {distribution: normal, relative: true, sd: 0.01}
  # turned and ground steel parts: ISO 2768-1 class m (+-0.2-0.3 mm on 30-40 mm) on the
  # length, a ground diameter, and the density scatter of steel: sd 0.5 %
  tool.mass_striker_kg: {distribution: normal, relative: true, sd: 0.005}
  tool.mass_bolt_kg: {distribution: normal, relative: true, sd: 0.005}
  # a forged chisel (EN 10243-1 forging tolerances) that also wears: sd 1.5 %
  tool.mass_bit_kg: {distribution: normal, relative: true, sd: 0.015}
  # a drilled 4 mm orifice: ISO 286 IT11 is 0.075 mm wide at 3-6 mm; +-0.06 mm as
  # +-3 sd (sd 0.02 mm, 0.5 %), cut at the band
  tool.orifice_diameter_m: {distribution: truncnormal, relative: true, sd: 0.005,
                            low: 0.985, high: 1.015}
  # helical compression spring: makers quote the rate to +-10 % (EN 15800 grades the
  # force tolerance); sd 3.3 %, cut at the band
  tool.spring_rate_n_per_m: {distribution: truncnormal, relative: true, sd: 0.033,
                             low: 0.9, high: 1.1}
  # the workpiece's contact: stiffnesses identified from drops scatter from ball to
  # ball and with wear; lognormal with sigma 0.1 (about 10 %), median the nominal
  workpiece.elastic_stiffness_n_per_m: {distribution: lognormal, relative: true, sigma: 0.1}
  workpiece.plastic_stiffness_n_per_m: {distribution: lognormal, relative: true, sigma: 0.1}
  # the electronic speed dial: set by eye to 1830 bpm; +-5 % as +-3 sd, cut there
  tool.speed_bpm: {distribution: truncnormal, relative: true, sd: 0.0167, low: 0.95,
                   high: 1.05}
  # the two push forces of the bent-arm hand (Adewusi et al.), equally likely: the
  # glove's effect is broken down by them in the report
  hav: {distribution: discrete, options: {adewusi_6dof_p50: 0.5, adewusi_6dof_p75: 0.5}}
  # hours a day on the trigger: anywhere from a quarter to three quarters of a shift
  exposure.daily_hours: {distribution: uniform, low: 2.0, high: 6.0}
