# Propagate distributions (manufacturing tolerances, working conditions) through the
# model: a scrambled Sobol' sample of study.n rows (a power of two) of the study file's
# factors, each a distribution; the report gives the metrics' distributions, the
# probability of exceeding the EU exposure values and of each regime, which factor
# decides an exceedance, and a checked surrogate for small probabilities.
defaults:
  - _common
  - _self_
kind: uncertainty
design: tolerance_exposure
n: 256
