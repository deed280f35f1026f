"""The Hydra app end to end: composition of every option, single runs, multiruns with
the collect step, design studies, reruns and bad input at the command line."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import hammerstudy as hs
from hammerstudy.app.build import build_case
from hammerstudy.app.compose import available_options, compose

ROOT = Path(__file__).resolve().parents[1]
SHORT = ["sim.duration_s=0.5", "sim.measure_s=0.2"]
BENT_ARM = ("adewusi_6dof_p50", "adewusi_6dof_p75")


def _cli(*args: str, timeout: float = 300.0) -> subprocess.CompletedProcess:
    env = dict(os.environ, HYDRA_FULL_ERROR="0")
    return subprocess.run(
        [sys.executable, "-m", "hammerstudy", *args],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


@pytest.mark.parametrize("hav", available_options("hav"))
@pytest.mark.parametrize("glove", available_options("glove"))
def test_every_hand_and_glove_option_composes(hav, glove):
    overrides = [f"hav={hav}", f"glove={glove}"]
    if glove != "none" and hav not in BENT_ARM:
        with pytest.raises(ValueError, match="glove"):
            build_case(compose(overrides))
        return
    case = build_case(compose(overrides))
    assert case.hand.push_n > 0
    assert case.model_config()["hav"]["kind"] in ("rigid", "one_dof", "serial_chain", "bent_arm")


@pytest.mark.parametrize(
    ("group", "option"),
    [(g, o) for g in ("tool", "workpiece", "solver", "study") for o in available_options(g)],
)
def test_every_other_option_composes(group, option):
    case = build_case(compose([f"{group}={option}"]))
    assert case.config_hash


GOLDEN = json.loads((ROOT / "tests" / "golden" / "metrics.json").read_text())


@pytest.mark.slow
def test_single_run_writes_metrics_store_and_rerun_recording(tmp_path):
    """The nominal run from the command line: the working cycle on the converged golden
    run's stable orbit and period, stored as an ok row, with its a_hw (0.2 %) and the
    A(8) at the default 4 h a day that follows from it (ISO 5349-1 Eq. 2)."""
    done = _cli(*SHORT, "rerun=save", f"hydra.run.dir={tmp_path}")
    assert done.returncode == 0, done.stderr
    assert "handle_acc_hw_rms_m_s2" in done.stdout
    summary = json.loads((tmp_path / "metrics.json").read_text())
    nominal = GOLDEN["cases"]["nominal"]
    assert (summary["regime"], summary["orbit"], summary["period_revs"]) == (
        nominal["regime"], nominal["orbit"], nominal["period_revs"])
    assert (nominal["regime"], nominal["orbit"]) == ("working", "periodic")
    a_hw = summary["metrics"]["handle_acc_hw_rms_m_s2"]
    assert a_hw == pytest.approx(nominal["metrics"]["handle_acc_hw_rms_m_s2"], rel=2e-3)
    assert summary["metrics"]["a8_m_s2"] == pytest.approx(a_hw * (4.0 / 8.0) ** 0.5, rel=1e-12)
    frame = pd.read_parquet(tmp_path / "results.parquet")
    assert len(frame) == 1
    assert (frame["status"][0], frame["regime"][0], frame["orbit"][0]) == (
        "ok", "working", "periodic")
    assert frame["handle_acc_hw_rms_m_s2"][0] == pytest.approx(a_hw, rel=1e-12)
    assert (tmp_path / "run.rrd").stat().st_size > 10_000


@pytest.mark.slow
def test_multirun_collects_every_job_also_a_failed_one(tmp_path):
    """A 2 x 2 sweep where one crank radius drives the piston into the striker: that
    job fails with its reason, the others are stored, the collect step still runs."""
    done = _cli(
        "-m",
        *SHORT,
        "tool.crank_radius_m=0.01608,0.04",
        "hav=iso10068_4dof,adewusi_6dof_p75",
        f"hydra.sweep.dir={tmp_path}",
    )
    assert done.returncode == 0, done.stderr
    frame = pd.read_parquet(tmp_path / "results.parquet").sort_values("sample_index")
    assert len(frame) == 4
    failed = frame[frame["status"] == "failed"]
    assert len(failed) == 2
    assert failed["error"].str.contains("non-physical").all()
    assert set(failed["error_kind"]) == {"diverged"}
    ok = frame[frame["status"] != "failed"]
    assert set(ok["group.hav"]) == {"iso10068_4dof", "adewusi_6dof_p75"}
    assert ok["handle_acc_hw_rms_m_s2"].notna().all()
    assert not list((tmp_path / "parts").glob("*.parquet"))


@pytest.fixture(scope="module")
def small_design(short_design):
    return short_design


def _sobol(design: Path, store: Path, *extra: str) -> pd.DataFrame:
    done = _cli(
        "study=sobol",
        f"study.design={design}",
        "study.n=4",
        "study.name=test",
        f"study.store_dir={store}",
        "study.progress=false",
        f"hydra.run.dir={store}/run",
        *extra,
    )
    assert done.returncode == 0, done.stderr
    return pd.read_parquet(store / "test" / "results.parquet").sort_values("sample_index")


@pytest.mark.slow
def test_sobol_study_end_to_end(small_design, tmp_path):
    """The stored rows are the design's rows (each sample index holds its Saltelli
    row's factor values and that configuration's metrics), and the report's indices
    are the Sobol analysis of exactly those stored rows, in sample order."""
    from hammerstudy.study.design import sobol_design
    from hammerstudy.study.sensitivity import analyze_sobol
    from hammerstudy.study.study_file import design_factors, load_study_file

    frame = _sobol(small_design, tmp_path, "study.seed=7", "study.num_resamples=200")
    assert len(frame) == 4 * (2 + 2)
    assert frame["sample_index"].tolist() == list(range(16))
    assert (frame["status"] != "failed").all()
    # the design, sampled here again: every stored row carries its own factor values
    study_file = load_study_file(str(small_design))
    factors = design_factors(study_file, hs.default_case(list(study_file.overrides)))
    problem, _, rows = sobol_design(factors, 4, seed=7, calc_second_order=False)
    for factor in factors:
        np.testing.assert_allclose(frame[f"cfg.{factor.name}"].to_numpy(),
                                   [row[factor.name] for row in rows], rtol=1e-12)
    # one row simulated again here: the stored metrics are that configuration's
    fresh = hs.simulate([*study_file.overrides,
                         *(f"{f.name}={float(rows[5][f.name])!r}" for f in factors)])
    stored = frame.set_index("sample_index").loc[5]
    for metric in ("handle_acc_hw_rms_m_s2", "cutting_force_peak_n"):
        assert stored[metric] == pytest.approx(fresh.metrics[metric], rel=1e-9), metric
    report = tmp_path / "test" / "report.md"
    text = report.read_text()
    assert "tool.orifice_diameter_m" in text and "handle_acc_hw_rms_m_s2" in text
    assert "| runs | 16 |" in text and "| failed runs | 0 |" in text
    # the report's indices: the analysis of the stored rows, recomputed here
    indices = pd.read_csv(tmp_path / "test" / "sobol_indices.csv")
    for metric in ("handle_acc_hw_rms_m_s2", "cutting_force_peak_n"):
        expected = analyze_sobol(problem, {metric: frame[metric].to_numpy(dtype=float)},
                                 calc_second_order=False, num_resamples=200,
                                 conf_level=0.95, seed=7)[metric].table
        got = indices[indices["metric"] == metric].set_index("factor")
        assert sorted(got.index) == sorted(f.name for f in factors)
        for column in ("S1", "S1_conf", "ST", "ST_conf"):
            np.testing.assert_allclose(got.loc[expected.index, column],
                                       expected[column], rtol=1e-9, atol=1e-12)


@pytest.mark.slow
def test_study_results_do_not_depend_on_n_jobs_and_repeat(small_design, tmp_path):
    metrics = ["handle_acc_hw_rms_m_s2", "cutting_force_peak_n", "p_uc_max_pa"]
    two = _sobol(small_design, tmp_path / "a", "study.n_jobs=2")[metrics].to_numpy()
    one = _sobol(small_design, tmp_path / "b", "study.n_jobs=1")[metrics].to_numpy()
    assert (one == two).all()


def test_bad_input_is_one_line_with_exit_code_2():
    done = _cli("tool.mass_body_kg=-1")
    assert done.returncode == 2
    assert done.stderr.strip() == (
        "hammerstudy: error: tool.mass_body_kg = -1.0 is out of range: must be > 0 kg"
    )


def test_unknown_study_file_lists_the_available_ones():
    done = _cli("study=sobol", "study.design=no_such_study")
    assert done.returncode == 2
    assert "design_sensitivity" in done.stderr
    assert "Traceback" not in done.stderr


def test_help_lists_only_options_a_user_can_choose():
    """--help lists each group's options without the ConfigStore's schema entries
    (which the app refuses), and every option it lists composes."""
    done = _cli("--help", timeout=120.0)
    assert done.returncode == 0, done.stderr
    groups = {}
    for line in done.stdout.split("== Config ==")[0].splitlines():
        group, sep, options = line.partition(": ")
        if sep and group.isidentifier():
            groups[group] = [o.strip() for o in options.split(",")]
    assert {"hav", "glove", "solver", "study", "tool", "workpiece"} <= set(groups)
    listed = [o for options in groups.values() for o in options]
    assert not [o for o in listed if o.endswith("_schema") or o.startswith("_")], listed
    assert "adewusi_6dof_p75" in groups["hav"] and "sobol" in groups["study"]
    for group, options in groups.items():
        for option in options:
            compose([f"{group}={option}"])
