# hammerstudy top-level configuration. Every group option is a YAML file in the
# group's folder; the values carry their source in a comment.
defaults:
  - config_schema
  - tool: bosch_11313evs
  - hav: adewusi_6dof_p75
  - glove: none
  - workpiece: energy_dissipator
  - solver: dopri5
  - study: single
  - _self_

exposure:
  # Hours a day the operator holds the running tool, for A(8) and the EU verdicts
  # (ISO 5349-1 Eq. 2; Directive 2002/44/EC). A choice, not a thesis value: half an
  # 8 h shift on the trigger; set your own, e.g. exposure.daily_hours=2.
  daily_hours: 4.0
  # a_hv = axis_factor x a_hw: the model gives one axis (along the tool), and ISO 5349-1
  # estimates the vibration total value from the axis of greatest vibration with a factor
  # of 1.0 to 1.7. 1.0 (the axis alone) is the thesis's and the laboratory's quantity
  # (Table 4.5), the one the model is validated against; every verdict also gives the
  # verdict at 1.0 and 1.7 where they differ (docs/model.md, "Exposure and health risk").
  axis_factor: 1.0

rerun: "off"     # off | save (an .rrd in the run directory) | spawn (open the viewer)
resume: true     # skip runs already stored (status ok or weak-regime) in the same store
force: false     # rerun them anyway

hydra:
  run:
    dir: outputs/runs/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: outputs/multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.num}
  job:
    chdir: false
  callbacks:
    collect:
      _target_: hammerstudy.app.callbacks.CollectSweep
