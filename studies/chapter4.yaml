# Wang (2014) Chapter 4 as studies. Every case name of the thesis's tables
# (hammerstudy/data/thesis_tables.csv, Tables 4.3-4.14) maps to configuration changes
# here; the values of a factor case are factor x the nominal configuration value.
#   python -m hammerstudy study=chapter4          # runs them all, writes chapter4.md/.csv
tables:
  "4.3": {title: Peak handle acceleration by hand-arm model, cases: hav, nominal: adewusi_6dof_p75}
  "4.4": {title: Peak tool-bit acceleration by hand-arm model, cases: hav, nominal: adewusi_6dof_p75}
  "4.5": {title: Handle r.m.s. acceleration by hand-arm model, cases: hav, nominal: adewusi_6dof_p75}
  "4.6": {title: Orifice diameter, nominal: orifice_diameter_factor=1.00}
  "4.7": {title: Tool-body mass, nominal: body_mass_factor=1.00}
  "4.8": {title: Striker mass, nominal: striker_mass_factor=1.00}
  "4.9": {title: Impact-bolt mass, nominal: bolt_mass_factor=1.00}
  "4.10": {title: Tool-bit mass, nominal: bit_mass_factor=1.00}
  "4.11": {title: "Anti-vibration glove (segment r.m.s., unweighted)", nominal: glove_nominal}
  "4.12": {title: Push force, nominal: push_n=75}
  "4.13": {title: Blow rate, nominal: speed_bpm=1830}
  "4.14": {title: Workpiece properties, nominal: elastic_stiffness_factor=1.00}
# <name>_factor=<x> cases: the key that x multiplies
factor_keys:
  orifice_diameter_factor: tool.orifice_diameter_m        # Table 4.6
  body_mass_factor: tool.mass_body_kg                     # Table 4.7
  striker_mass_factor: tool.mass_striker_kg               # Table 4.8
  bolt_mass_factor: tool.mass_bolt_kg                     # Table 4.9
  bit_mass_factor: tool.mass_bit_kg                       # Table 4.10
  elastic_stiffness_factor: workpiece.elastic_stiffness_n_per_m   # Table 4.14
  plastic_stiffness_factor: workpiece.plastic_stiffness_n_per_m   # Table 4.14
  plastic_damping_factor: workpiece.plastic_damping_ns_per_m      # Table 4.14
# <name>=<value> cases that set a value directly
value_keys:
  speed_bpm: tool.speed_bpm                               # Table 4.13
# push_n=<N> cases: the bent-arm parameters belong to the push force (Table 2.2)
push_options: {"50": adewusi_6dof_p50, "75": adewusi_6dof_p75}   # Table 4.12
# glove cases of Table 4.11: bare / glove_nominal / glove_<variant>x<factor>
glove_option: dong_air_bladder
glove_keys:
  kg1: glove.finger_stiffness_n_per_m
  kg2: glove.palm_stiffness_n_per_m
  cg1: glove.finger_damping_ns_per_m
  cg2: glove.palm_damping_ns_per_m
# rows no reading of the equations reproduces (tables, or text in the case name; see
# docs/model.md, "Where the model and the thesis disagree"), and the laboratory rows
known_disagreements: ["4.9", "4.10", "4.12", "speed_bpm=1300", "lab_"]
