# @package sim
# Adaptive Dormand-Prince 5(4) with switch location; the default solver.
defaults:
  - solver_schema
  - _self_
method: dopri5
duration_s: 2.0          # simulated time; rounded down to whole crank revolutions
measure_s: 0.5           # metrics over the last whole revolutions in this span
rtol: 1.0e-5             # relative tolerance on the scaled state (1e-6 moves metrics < 0.1 %)
max_step_s: 2.0e-4
event_min_step_s: 1.0e-9
rk4_step_s: 1.0e-6       # used by method=rk4 only
sample_rate_hz: 100000.0 # target; made a whole number of samples per revolution
initial_state: static    # static | continuation
record: measured         # series span: measured | full
settle_tolerance: 0.02   # state repeat per revolution, relative to its range
max_steps: 20000000
max_wall_s: 60.0         # per-run wall-time limit; the run is recorded as timed out (0: none)
