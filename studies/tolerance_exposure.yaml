# What share of the tools we build, used the way operators use them, puts a worker above
# the EU action value (A(8) = 2.5 m/s²) or the limit value (5 m/s²), and which tolerance
# should be tightened first? Manufacturing tolerances of the nominal tool, the scatter
# of the workpiece and of the blow-rate setting, two push forces and 2-6 h a day:
#   python -m hammerstudy study=uncertainty study.design=tolerance_exposure
# Each spread is an assumption stated with its reason (docs/studies.md, "Uncertainty
# studies"): a tolerance band of a standard or a maker is read as +-3 sd (a capable
# process, Cp = 1), so sd = band / 3. Relative values are multiples of the nominal.
description: >-
  Manufacturing tolerances (masses, orifice, spring rate), workpiece and blow-rate
  scatter, 50 or 75 N push and 2-6 h of daily use, propagated to the probability of
  exceeding the EU exposure values.
outputs: [handle_acc_hw_rms_m_s2, a8_m_s2, blow_energy_j, cutting_force_peak_n]
overrides: []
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
  # the two push forces of the bent-arm hand (Adewusi et al.), equally likely
  hav: {distribution: discrete, options: {adewusi_6dof_p50: 0.5, adewusi_6dof_p75: 0.5}}
  # hours a day on the trigger: anywhere from a quarter to three quarters of a shift
  exposure.daily_hours: {distribution: uniform, low: 2.0, high: 6.0}
