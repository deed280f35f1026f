"""study=compare: every sample under every variant, each stored row keyed by its variant
and sample index so that none merges with another (two variants that give a sample the
same configuration included), a failed row resumed alone; the report's figures are the
stored rows'."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from hammerstudy.study.session import one_per_sample
from hammerstudy.study.store import RunStore

TINY = """\
description: two variants that compose the same model, to test the keys
outputs: [handle_acc_hw_rms_m_s2]
overrides: [sim.steady=window, sim.duration_s=0.3, sim.measure_s=0.1]
factors:
  tool.mass_striker_kg: {distribution: normal, relative: true, sd: 0.02}
  exposure.daily_hours: {distribution: uniform, low: 2, high: 6}
"""

# The study layer's run, on a plan composed here (the app's composition), so that a
# fault can be injected into the worker through its environment.
SCRIPT = textwrap.dedent("""\
    import json, sys
    from hammerstudy.app.build import build_case, compose_checked, reference_overrides
    from hammerstudy.study.compare import (ComparisonPlan, ComparisonVariant,
                                           run_comparison_study)
    from hammerstudy.study.settings import StudySettings
    from hammerstudy.study.study_file import load_study_file
    from hammerstudy.study.uncertainty import Variant, uncertain_factors
    from hammerstudy.report.compare import write_comparison_report

    design, store, variants = sys.argv[1], sys.argv[2], json.loads(sys.argv[3])
    study_file = load_study_file(design)
    base = list(study_file.overrides)

    def case(overrides):
        return build_case(compose_checked(overrides),
                          reference_cfg=compose_checked(reference_overrides(overrides)))

    nominal = case(base)
    factors = uncertain_factors(study_file, nominal, group_nominals={})
    chosen = tuple(ComparisonVariant(name, tuple(o)) for name, o in variants.items())
    cases = {v.name: {(): Variant(case([*base, *v.overrides]), (*base, *v.overrides), {})}
             for v in chosen}
    settings = StudySettings(kind="uncertainty", design=design, name="", n=2,
        second_order=False, levels=3, trajectories=4, seed=7, n_jobs=1,
        num_resamples=50, conf_level=0.95, impute="none", store_dir=store, progress=False,
        executor="loky", dask_address="", trials=0, optuna_storage="")
    run = run_comparison_study(nominal, ComparisonPlan(factors, chosen, cases), settings,
                               study_file, base_overrides=base, group_choices={},
                               resume=True, force=False)
    write_comparison_report(run)
    print(run.root)
""")


def _run(tmp_path: Path, variants: dict, faults: str = "") -> Path:
    design = tmp_path / "tiny.yaml"
    design.write_text(TINY)
    env = {k: v for k, v in os.environ.items() if k != "HAMMERSTUDY_FAULTS"}
    if faults:
        env["HAMMERSTUDY_FAULTS"] = faults
    done = subprocess.run([sys.executable, "-c", SCRIPT, str(design), str(tmp_path / "store"),
                           json.dumps(variants)], capture_output=True, text=True, timeout=600,
                          env=env)
    assert done.returncode == 0, done.stderr[-3000:]
    return Path(done.stdout.strip().splitlines()[-1])


@pytest.mark.slow
def test_rows_of_variants_with_one_configuration_keep_a_row_each_and_resume(tmp_path):
    """Variants `as is` and `1830 bpm` (the nominal blow rate): every sample gives both
    the same configuration, hence the same run id. The store keeps all four rows, and
    the row that failed (design row 3: sample 1 under the second variant) is the only
    one the resume runs."""
    variants = {"as is": [], "1830 bpm": ["tool.speed_bpm=1830"]}
    root = _run(tmp_path, variants, faults="raise@3")
    rows = RunStore(root).read()
    assert len(rows) == 4
    assert sorted(zip(rows["variant"], rows["sample_index"], strict=True)) == [
        ("1830 bpm", 0), ("1830 bpm", 1), ("as is", 0), ("as is", 1)]
    failed = rows[rows["status"] == "failed"]
    assert failed[["variant", "sample_index"]].values.tolist() == [["1830 bpm", 1]]
    ok = rows[rows["status"] != "failed"].set_index(["variant", "sample_index"])
    assert ok.loc[("as is", 0), "run_id"] == ok.loc[("1830 bpm", 0), "run_id"]
    first = ok["finished_at"].copy()

    root = _run(tmp_path, variants)
    every = RunStore(root).read(dedup=False)
    assert len(every) == 5  # the four, and one retry
    # (the failed row's run id is its overrides' hash, as the fault struck before the
    # case was built: the store keeps it beside the retry, the analysis the retry)
    rows = one_per_sample(RunStore(root).read()).set_index(["variant", "sample_index"])
    assert len(rows) == 4 and (rows["status"] != "failed").all()
    for key, when in first.items():  # the stored rows did not run again
        assert rows.loc[key, "finished_at"] == when
    # the same configuration, the same metrics: the pairs' differences are 0
    a, b = rows.xs("as is"), rows.xs("1830 bpm")
    np.testing.assert_array_equal(a["a8_m_s2"].to_numpy(), b["a8_m_s2"].to_numpy())
    differences = pd.read_csv(root / "reports" / "differences.csv")
    assert (differences.loc[differences.statistic == "mean", "paired"] == 0).all()


@pytest.mark.slow
def test_report_figures_are_the_stored_rows(tmp_path):
    """Two variants that differ (the orifice): the report's paired difference is the
    mean of the stored rows' per-sample differences, its exceedance counts the rows'."""
    variants = {"nominal orifice": [], "wider orifice": ["tool.orifice_diameter_m=0.0041"]}
    root = _run(tmp_path, variants)
    rows = RunStore(root).read()
    pivot = rows.pivot(index="sample_index", columns="variant", values="a8_m_s2")
    d = (pivot["wider orifice"] - pivot["nominal orifice"]).to_numpy()
    table = pd.read_csv(root / "reports" / "differences.csv")
    mean = table[(table.metric == "a8_m_s2") & (table.statistic == "mean")].iloc[0]
    assert (mean.reference, mean.other) == ("nominal orifice", "wider orifice")
    assert mean.paired == pytest.approx(d.mean())
    exceed = pd.read_csv(root / "reports" / "exceedance.csv").set_index(["variant", "event"])
    for name in variants:
        k = int((rows.loc[rows.variant == name, "a8_m_s2"] > 5.0).sum())
        assert exceed.loc[(name, "a8>5"), "exceeding"] == k
    assert (root / "pairs_nominal_orifice_wider_orifice.png").stat().st_size > 10_000
    report = (root / "report.md").read_text()
    assert "two separate studies" in report and "## Regimes and orbits per variant" in report


def test_store_keys_rows_by_variant_too(tmp_path):
    """Two rows with one study, sample index and run id are one run tried twice, unless
    their variants differ: then both are kept (and a row without a variant column is
    keyed as before)."""
    from hammerstudy.study.store import record_failure

    def row(variant, error):
        record = record_failure(None, study_id="s", sample_index=0, error=error,
                                run_id_="same")
        if variant is not None:
            record["variant"] = variant
        return record

    store = RunStore(tmp_path / "a")
    store.write_part([row("bare", "one"), row("glove", "two")])
    store.write_part([row("glove", "three")])
    store.collect()
    rows = store.read()
    assert sorted(zip(rows["variant"], rows["error"], strict=True)) == [
        ("bare", "one"), ("glove", "three")]
    plain = RunStore(tmp_path / "b")
    plain.write_part([row(None, "one")])
    plain.write_part([row(None, "two")])
    assert plain.read()["error"].tolist() == ["two"]


# ------------------------------------------------------------------ bad input
_BAD_BASE = """\
description: a comparison that must be refused
outputs: [handle_acc_hw_rms_m_s2]
overrides: [sim.steady=window, sim.duration_s=0.3, sim.measure_s=0.1]
"""
_FACTORS = """\
factors:
  tool.mass_striker_kg: {distribution: normal, relative: true, sd: 0.02}
"""


@pytest.mark.parametrize("text, needles", [
    pytest.param("variants:\n  bare hand: [glove=none]\n" + _FACTORS,
                 ("variants", "two or more variants", "'bare hand'"), id="one variant"),
    pytest.param(_FACTORS, ("variants is missing",), id="no variants"),
    pytest.param("variants:\n  bare: [glove=none]\n  as configured: []\n" + _FACTORS,
                 ("variants.as configured", "same model as variants.bare"),
                 id="variants that do not differ"),
    pytest.param("variants:\n  bare: [glove=none]\n  light: [tool.mass_striker_kg=0.19]\n"
                 + _FACTORS,
                 ("variants.light", "tool.mass_striker_kg=0.19 would be overwritten",
                  "factors.tool.mass_striker_kg"), id="an override a factor overwrites"),
    pytest.param("variants:\n  bare: [glove=none]\n  glove: [glove=dong_air_bladder]\n"
                 "factors:\n  glove: {distribution: discrete, options: "
                 "{none: 0.5, dong_air_bladder: 0.5}}\n",
                 ("variants.bare", "factors.glove draws the glove option"),
                 id="a group option a factor draws"),
    pytest.param("variants:\n  bare: [glove=none]\n  glove: [study.n=8]\n" + _FACTORS,
                 ("variants.glove[0]", "not how the study runs"), id="an execution key"),
    pytest.param("variants:\n  bare: [glove=none]\n  glove: [glove=no_such_glove]\n"
                 + _FACTORS, ("variants.glove", "no_such_glove"), id="an unknown option"),
])
def test_bad_comparison_is_one_line_naming_the_field_and_exit_2(tmp_path, text, needles):
    """Each refused before a row runs: exit 2, one line naming the field, no row file."""
    from conftest import run_main

    study = tmp_path / "bad.yaml"
    study.write_text(_BAD_BASE + text)
    done = run_main("hammerstudy", ["study=compare", f"study.design={study}", "study.n=4",
                                    f"study.store_dir={tmp_path / 'store'}",
                                    "study.progress=false", f"hydra.run.dir={tmp_path / 'run'}"])
    assert done.returncode == 2, done.stdout + done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("hammerstudy: error: "), done.stderr
    for needle in needles:
        assert needle in lines[0], lines[0]
    assert not list(tmp_path.rglob("*.parquet"))


@pytest.mark.slow
def test_every_sample_runs_under_every_variant_with_its_values(tmp_path):
    """study=compare from the command line: n samples x V variants rows, each with its
    variant and sample index; a sample's drawn values (a parameter and a group option)
    are the same under every variant (common random numbers), the variants' own
    override differs, and the samples are the scrambled Sobol' sample the uncertainty
    study draws with the same seed."""
    from conftest import run_main

    from hammerstudy.study.distributions import parse_uncertain_factor, sample_uncertain

    study = tmp_path / "three.yaml"
    study.write_text(_BAD_BASE + "variants:\n  light: [tool.mass_bit_kg=0.5]\n"
                     "  middle: [tool.mass_bit_kg=0.55]\n  heavy: [tool.mass_bit_kg=0.6]\n"
                     "factors:\n  tool.mass_striker_kg: {distribution: uniform, low: 0.19, "
                     "high: 0.21}\n  hav: {distribution: discrete, options: "
                     "{adewusi_6dof_p50: 0.5, adewusi_6dof_p75: 0.5}}\n")
    store = tmp_path / "store"
    done = run_main("hammerstudy", ["study=compare", f"study.design={study}", "study.n=4",
                                    "study.seed=11", "study.name=three",
                                    f"study.store_dir={store}", "study.progress=false",
                                    "study.n_jobs=1", f"hydra.run.dir={tmp_path / 'run'}"])
    assert done.returncode == 0, done.stdout + done.stderr
    rows = RunStore(store / "three").read()
    assert len(rows) == 12 and (rows["status"] != "failed").all()
    assert sorted(zip(rows["variant"], rows["sample_index"], strict=True)) == sorted(
        (v, s) for v in ("light", "middle", "heavy") for s in range(4))
    by_sample = rows.groupby("sample_index")
    assert (by_sample["cfg.tool.mass_striker_kg"].nunique() == 1).all()
    assert (by_sample["group.hav"].nunique() == 1).all()
    assert (by_sample["cfg.tool.mass_bit_kg"].nunique() == 3).all()
    heavy = rows[rows["variant"] == "heavy"]
    assert (heavy["cfg.tool.mass_bit_kg"] == 0.6).all()
    discrete = {"adewusi_6dof_p50": 0.5, "adewusi_6dof_p75": 0.5}
    factors = [parse_uncertain_factor("tool.mass_striker_kg", {"distribution": "uniform",
                                      "low": 0.19, "high": 0.21}, nominal=0.2,
                                      is_group=False, where="test"),
               parse_uncertain_factor("hav", {"distribution": "discrete", "options": discrete},
                                      nominal="adewusi_6dof_p75", is_group=True, where="test")]
    drawn = sample_uncertain(factors, 4, 11).rows
    first = by_sample.first()
    assert first["cfg.tool.mass_striker_kg"].tolist() == pytest.approx(
        [r["tool.mass_striker_kg"] for r in drawn], rel=1e-12)
    assert first["group.hav"].tolist() == [r["hav"] for r in drawn]


def test_the_issues_glove_push_table_is_found_by_the_report(tmp_path):
    """The comparison report on rows made to give issue 25's table (64 samples, 32 at
    each push; P(A(8) > 5) bare/glove 0.94/0.44 at 50 N and 0.00/0.69 at 75 N): its
    breakdown by option shows the four probabilities, and its verdict says that the
    glove's effect reverses with the push force, which the overall difference (paired)
    averages away."""
    from hammerstudy.report.compare import write_comparison_report
    from hammerstudy.study.compare import ComparisonPlan, ComparisonRun, parse_variants
    from hammerstudy.study.distributions import parse_uncertain_factor, sample_uncertain
    from hammerstudy.study.settings import StudySettings
    from hammerstudy.study.study_file import load_study_file

    study = tmp_path / "glove.yaml"
    study.write_text("description: issue 25's table\noutputs: [a8_m_s2]\nvariants:\n"
                     "  bare hand: [glove=none]\n  air-bladder glove: [glove=dong_air_bladder]\n"
                     "factors:\n  hav: {distribution: discrete, options: "
                     "{adewusi_6dof_p50: 0.5, adewusi_6dof_p75: 0.5}}\n")
    study_file = load_study_file(str(study), parsers={"variants": parse_variants})
    hav = parse_uncertain_factor("hav", study_file.factors["hav"],
                                 nominal="adewusi_6dof_p75", is_group=True, where="test")
    sample = sample_uncertain([hav], 64, 3)
    push = np.array([r["hav"] for r in sample.rows])
    assert (push == "adewusi_6dof_p50").sum() == 32
    exceeding = {("bare hand", "adewusi_6dof_p50"): 30, ("air-bladder glove",
                                                         "adewusi_6dof_p50"): 14,
                 ("bare hand", "adewusi_6dof_p75"): 0, ("air-bladder glove",
                                                        "adewusi_6dof_p75"): 22}
    rows = []
    for (variant, option), k in exceeding.items():
        for rank, s in enumerate(np.flatnonzero(push == option)):
            a8 = 6.0 if rank < k else 4.0
            rows.append({"status": "ok", "sample_index": int(s), "variant": variant,
                         "a8_m_s2": a8, "a8_m_s2_ci95": 0.01,
                         "handle_acc_hw_rms_m_s2": a8 * 2 ** 0.5,
                         "time_to_action_value_h": 8 * (2.5 / a8) ** 2,
                         "time_to_limit_value_h": 8 * (5.0 / a8) ** 2,
                         "cfg.exposure.axis_factor": 1.0, "regime": "working",
                         "orbit": "periodic", "wall_time_s": 0.1, "group.hav": option})
    frame = pd.DataFrame(rows)
    settings = StudySettings(kind="compare", design=str(study), name="issue", n=64,
                             second_order=False, levels=3, trajectories=4, seed=3, n_jobs=1,
                             num_resamples=100, conf_level=0.95, impute="none",
                             store_dir=str(tmp_path), progress=False, executor="loky",
                             dask_address="", trials=0, optuna_storage="")
    plan = ComparisonPlan((hav,), study_file.own["variants"], {})
    root = tmp_path / "issue"
    root.mkdir()
    text = write_comparison_report(ComparisonRun("issue", root, settings, study_file, plan,
                                                 sample, frame)).read_text()
    verdict = text[text.index("## Verdict"):text.index("## Variants")]
    assert "it reverses with another factor" in verdict, verdict
    assert ("**Air-bladder glove against bare hand: its effect on P(A(8) > 5 m/s²) "
            "reverses with hand-arm model (`hav`):**") in verdict
    assert "0.94 → 0.44" in verdict and "0.00 → 0.69" in verdict
    assert "which averages the reversal away" in verdict
    breakdown = text[text.index("## Breakdown by option"):text.index("## Effects that")]
    for option, variant, p in (("50 N push", "bare hand", "0.94"),
                               ("50 N push", "air-bladder glove", "0.44"),
                               ("75 N push (reference)", "bare hand", "0.00"),
                               ("75 N push (reference)", "air-bladder glove", "0.69")):
        line = next(x for x in breakdown.splitlines() if option in x and f"| {variant} |" in x)
        assert line.split("|")[-2].strip().startswith(p), line


@pytest.mark.slow
def test_rows_are_bit_identical_whatever_the_worker_count(tmp_path):
    """The same comparison on one worker and on two: every stored row's metrics, keyed by
    variant and sample index, equal bit for bit."""
    from conftest import run_main

    study = tmp_path / "pair.yaml"
    study.write_text(_BAD_BASE + "variants:\n  bare: [glove=none]\n"
                     "  glove: [glove=dong_air_bladder]\n" + _FACTORS)
    frames = []
    for jobs in (1, 2):
        store = tmp_path / f"store{jobs}"
        done = run_main("hammerstudy", ["study=compare", f"study.design={study}", "study.n=8",
                                        "study.name=pair", f"study.store_dir={store}",
                                        "study.progress=false", f"study.n_jobs={jobs}",
                                        f"hydra.run.dir={tmp_path / f'run{jobs}'}"])
        assert done.returncode == 0, done.stdout + done.stderr
        frames.append(RunStore(store / "pair").read().set_index(["variant", "sample_index"])
                      .sort_index())
    one, two = frames
    assert len(one) == 16 and list(one.index) == list(two.index)
    for column in ("run_id", "a8_m_s2", "handle_acc_hw_rms_m_s2", "cfg.tool.mass_striker_kg"):
        assert one[column].tolist() == two[column].tolist(), column
