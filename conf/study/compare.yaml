# Compare two or more variants (each a list of overrides or group options) on the same
# samples of the study file's factors (common random numbers): study.n samples (a power
# of two) of a scrambled Sobol' sample, each run under every variant; the report gives
# the paired differences beside two separate studies', P(A(8) > the EU values) and the
# regimes per variant, and the breakdown by option with the effects that reverse.
defaults:
  - _common
  - _self_
kind: compare
design: glove_push
n: 64
