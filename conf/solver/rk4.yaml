# @package sim
# Fixed-step classical RK4 at sim.rk4_step_s (1e-6 s, the thesis's step, §3.3.3): a
# cross-check of the adaptive solver. Every other setting is dopri5's.
defaults:
  - dopri5
  - _self_
method: rk4
