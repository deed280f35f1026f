# @package sim
# Adaptive Dormand-Prince 5(4) with switch location; the default solver.
defaults:
  - solver_schema
  - _self_
method: dopri5
steady: orbit            # orbit: converge the periodic orbit | window: last measure_s of duration_s
starts: [static]         # static | continuation | spin_up; the first gives the metrics
transient_s: 0.5         # integrated before the period is detected
max_period_revs: 8       # longest period looked for [revolutions]
orbit_tolerance: 1.0e-3  # residual of a converged orbit (scaled norm; the map's noise at rtol 1e-5 is ~1e-4)
max_settle_s: 8.0        # transient + shooting before falling back to a measured window
mean_tolerance: 0.1      # non-periodic rows: measured until every 95 % half-width <= 10 % of its mean
max_measure_s: 2.0       # ... or until this much stationary motion is measured (a Sobol study's noise share stays < 1 %: docs/model.md)
spin_up_s: 0.3           # crank-speed ramp of the spin_up start
duration_s: 2.0          # steady=window: simulated time, rounded down to whole revolutions
measure_s: 0.5           # steady=window, and the fallback window: metrics over this span
rtol: 1.0e-5             # relative tolerance on the scaled state (1e-6 moves metrics < 0.1 %)
max_step_s: 2.0e-4
rk4_step_s: 1.0e-6       # used by method=rk4 only
sample_rate_hz: 100000.0 # target; made a whole number of samples per revolution
record: measured         # steady=window series span: measured | full
max_steps: 20000000
max_wall_s: 60.0         # per-run wall-time limit; the run is recorded as timed out (0: none)
