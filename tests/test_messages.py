"""What a new user tripped on (issue 24, item 4), each said in words:

* an uncertainty study file run by a study that varies ranges, and a config group as a
  factor of a grid: one line that names the study that reads them (study=uncertainty);
* a shared search's second store does not call a trial it does not hold the nominal
  design;
* a speed far beyond the tool's range (allowed by ``tool.allow_speed_outside_range``)
  runs: the long-run measurement waits for the W_h filter's warm-up instead of judging
  an empty series ("zero-size array to reduction operation").
"""

from __future__ import annotations

import pytest
from conftest import run_main

SHORT = "overrides: [sim.steady=window, sim.duration_s=0.3, sim.measure_s=0.1]\n"


def _refused(done) -> str:
    assert done.returncode == 2, done.stdout + done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("hammerstudy: error: "), done.stderr
    return lines[0]


@pytest.mark.parametrize("kind", ["sobol", "grid", "morris", "optimize"])
def test_an_uncertainty_study_file_in_a_range_study_says_run_it_with_study_uncertainty(
        tmp_path, kind):
    line = _refused(run_main("hammerstudy", [
        f"study={kind}", "study.design=tolerance_exposure", f"study.store_dir={tmp_path}",
        f"hydra.run.dir={tmp_path / 'run'}"]))
    assert "tolerance_exposure.yaml" in line and "factors.tool.mass_body_kg" in line, line
    assert "uncertainty study file" in line and "study=uncertainty" in line, line
    assert "got True" not in line, line


@pytest.mark.parametrize("body", [
    "{distribution: discrete, options: {adewusi_6dof_p50: 0.5, adewusi_6dof_p75: 0.5}}",
    "[adewusi_6dof_p50, adewusi_6dof_p75]",
], ids=["drawn", "listed"])
def test_a_group_factor_in_a_grid_says_its_options_are_drawn_only_in_uncertainty(
        tmp_path, body):
    study = tmp_path / "options.yaml"
    study.write_text("description: two hands\n" + SHORT + "factors:\n"
                     "  tool.mass_striker_kg: [0.19, 0.21]\n"
                     f"  hav: {body}\n")
    line = _refused(run_main("hammerstudy", [
        "study=grid", f"study.design={study}", f"study.store_dir={tmp_path}",
        f"hydra.run.dir={tmp_path / 'run'}"]))
    assert "factors.hav" in line and "config group" in line, line
    assert "drawn only in study=uncertainty" in line and "hav=NAME" in line, line


# ------------------------------------------------------------------ a shared search
SEARCH = ("description: shared\n" + SHORT +
          "objectives:\n"
          "  - {metric: handle_acc_hw_rms_m_s2, direction: minimize}\n"
          "  - {metric: blow_energy_j, direction: maximize}\n"
          "search: {sampler: random, trials: 2, batch: 2, seed: 1}\n"
          "factors:\n  tool.mass_striker_kg: [0.19, 0.21]\n")


@pytest.mark.slow
def test_the_second_store_of_a_shared_search_does_not_claim_the_nominal_trial(tmp_path):
    """Two stores share one Optuna storage (as two machines do, docs/studies.md): the
    first runs trials 0-1, trial 0 the nominal design; the second, given a larger
    budget, runs trials 2-3. Its report does not call trial 0, a row it does not hold,
    the nominal design; the first's does."""
    study = tmp_path / "shared.yaml"
    study.write_text(SEARCH)
    storage = f"sqlite:///{tmp_path / 'shared.db'}"

    def machine(name: str, trials: int):
        done = run_main("hammerstudy", [
            "study=optimize", f"study.design={study}", "study.name=shared",
            f"study.optuna_storage={storage}", f"study.trials={trials}",
            f"study.store_dir={tmp_path / name}", "study.n_jobs=1", "study.progress=false",
            f"hydra.run.dir={tmp_path / name / 'run'}"])
        assert done.returncode == 0, done.stderr
        return (tmp_path / name / "shared" / "report.md").read_text()

    first = machine("a", 2)
    assert "The nominal design: trial 0." in first
    second = machine("b", 4)
    assert "trial 0" not in second, second
    assert "the nominal design is not in the store" in second


# ------------------------------------------------------------------ a very fast crank
def test_the_long_run_waits_for_the_filter_warm_up_before_judging_stationarity():
    """At 3400 bpm and above the first check's 16 revolutions are shorter than the W_h
    filter's warm-up (0.3 s): nothing is past it yet, so nothing is judged (it was a
    reduction over an empty series)."""
    from hammerstudy.sim.long_run import STATIONARITY_KEYS, _truncation

    constant = [dict.fromkeys(STATIONARITY_KEYS, 1.0) for _ in range(16)]
    assert _truncation(constant, 17) == (17, False)  # nothing past the warm-up yet
    assert _truncation(constant, 16) == (16, False)
    # past it, a constant series (one blow every revolution) has no transient to drop
    assert _truncation(constant, 8) == (8, True)


@pytest.mark.slow
def test_a_crank_beyond_the_tools_range_runs_when_allowed():
    """``tool.allow_speed_outside_range=true tool.speed_bpm=3400``: a motion without a
    stable period, measured as long-run means (it ended in "zero-size array to
    reduction operation maximum"), with its W_h filter warm-up (0.3 s, 17 revolutions)
    dropped."""
    import hammerstudy as hs

    result = hs.simulate(["tool.allow_speed_outside_range=true", "tool.speed_bpm=3400"])
    assert result.metrics["handle_acc_hw_rms_m_s2"] > 0.0
    assert result.orbit != "periodic" or result.period_revs >= 1
