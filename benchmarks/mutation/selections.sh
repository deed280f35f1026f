# The focused test selection run against each mutated module (sourced by run.sh).
# Each: the tests that check that module's answers against independent values, fast
# enough for a few seconds a mutant; -x stops at the first failure (the mutant dies).
PYTEST="python -m pytest -x -q -p no:cacheprovider --no-header -m 'not slow'"
W=tests/test_wrong_answers.py
declare -A SELECTION=(
  [metrics-exposure]="tests/test_metrics.py tests/test_exposure_verdicts.py $W::test_annex_c_closed_form_itself $W::test_blanching_years_follow_a8_not_a_hv $W::test_the_runs_blanching_years_are_annex_c_of_its_a8"
  [metrics-signal]="tests/test_metrics.py $W::test_filter_on_two_periods_gives_the_table_a2_factor"
  [metrics-weighting]="tests/test_metrics.py $W::test_filter_on_two_periods_gives_the_table_a2_factor"
  [metrics-stationarity]="tests/test_stationarity.py"
  [sim-measure]="tests/test_golden.py tests/test_blow_energy.py tests/test_handle.py tests/test_converged_answers.py::test_cycle_frequency_is_the_blow_rate_over_a_whole_number_of_revolutions tests/test_simulation.py::test_nominal_case_matches_thesis"
  [sim-orbit]="$W tests/test_steady_state.py"
  [study-sensitivity]="$W tests/test_design.py -k 'ishigami or imput or nan or convergence or morris or analysis or sobol or suggest'"
  [study-execute]="tests/test_app.py::test_sobol_study_end_to_end $W -k 'end_to_end or resume or ishigami'"
)
declare -A MODULE=(
  [metrics-exposure]=hammerstudy/metrics/exposure.py
  [metrics-signal]=hammerstudy/metrics/signal.py
  [metrics-weighting]=hammerstudy/metrics/weighting.py
  [metrics-stationarity]=hammerstudy/metrics/stationarity.py
  [sim-measure]=hammerstudy/sim/measure.py
  [sim-orbit]=hammerstudy/sim/orbit.py
  [study-sensitivity]=hammerstudy/study/sensitivity.py
  [study-execute]=hammerstudy/study/execute.py
)
# mutants sampled per module (after the operator exclusion of sample.py)
declare -A KEEP=(
  [metrics-exposure]=30 [metrics-signal]=15 [metrics-weighting]=20
  [metrics-stationarity]=15 [sim-measure]=15 [sim-orbit]=20
  [study-sensitivity]=15 [study-execute]=10
)
ORDER="metrics-exposure sim-orbit metrics-weighting study-sensitivity sim-measure metrics-signal metrics-stationarity study-execute"
