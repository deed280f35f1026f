"""The bad-input corpus: every wrong value at the command line (and in the run store)
ends with ONE line on stderr that names the field (or file) and what is allowed, and
exit code 2 — no traceback, no multi-line Hydra dump — before any run starts, leaving
no result behind. ``--debug`` shows the full traceback.

Each case is the command line of ``python -m hammerstudy ...`` (or of
``hammerstudy.app.collect`` / ``hammerstudy.app.reports``). A representative set
(:data:`SUBPROCESS_CASES`) runs as real subprocesses, concurrently; the others call the
same ``main`` in this process with ``sys.argv`` and stderr captured (no interpreter
start-up per case). Each case is then checked by its own parametrized test, so a
failure names the case.
"""

from __future__ import annotations

import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import run_main

ROOT = Path(__file__).resolve().parents[1]
SHORT = ("sim.duration_s=0.5", "sim.measure_s=0.2")
TIMEOUT_S = 120.0


def _env() -> dict[str, str]:
    return {k: v for k, v in os.environ.items() if k != "HYDRA_FULL_ERROR"}


def _run(module: str, args: list[str]) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", module, *args],
        cwd=ROOT,
        env=_env(),
        capture_output=True,
        text=True,
        timeout=TIMEOUT_S,
    )


def _run_in_process(module: str, args: list[str]) -> subprocess.CompletedProcess:
    """``python -m module args`` as a call of the module's ``main`` in this process."""
    return run_main(module, args)


@dataclass(frozen=True)
class Case:
    """One bad input: ``args`` (``{tmp}`` is the session's scratch directory), the field
    or file the message must name, and fragments of what is allowed (any one of them,
    case-insensitive)."""

    id: str
    args: tuple[str, ...]
    field: str
    allowed: tuple[str, ...]
    module: str = "hammerstudy"
    #: add the short run settings and a scratch run directory (a run could start)
    run: bool = True


def C(id_, args, field, *allowed, module="hammerstudy", run=True):  # noqa: N802
    args = tuple(args.split()) if isinstance(args, str) else tuple(args)
    return Case(id_, args, field, tuple(allowed), module, run)


STUDY = "study.store_dir={tmp}/studies study.n_jobs=1 study.progress=false"
COLLECT = "hammerstudy.app.collect"
REPORTS = "hammerstudy.app.reports"

# fmt: off
CORPUS = [
    # ------------------------------------------------------------------ wrong types
    C("type-speed-str", "tool.speed_bpm=fast", "tool.speed_bpm", "number", "float"),
    C("type-choked-flow", "tool.choked_flow=maybe", "tool.choked_flow", "true", "bool"),
    C("type-orifice-count-float", "tool.orifice_count=2.5", "tool.orifice_count",
      "integer", "int"),
    C("type-max-steps", "sim.max_steps=abc", "sim.max_steps", "integer", "int"),
    C("type-study-n", f"study=sobol study.n=abc {STUDY}", "study.n", "integer", "int",
      "power of two"),
    C("type-push-list", "hav.push_n=[1,2]", "hav.push_n", "number", "float"),
    # ------------------------------------------------------- negative or zero masses
    *[
        C(f"mass-{part}-{label}", f"tool.mass_{part}_kg={value}", f"tool.mass_{part}_kg",
          "> 0 kg")
        for part in ("body", "striker", "bolt", "bit")
        for label, value in (("neg", "-1"), ("zero", "0"))
    ],
    C("hav-finger-mass-neg", "hav.finger_mass_kg=-1", "hav.finger_mass_kg", "> 0 kg"),
    C("hav-1dof-mass-zero", "hav=reynolds_soedel_1dof hav.mass_kg=0", "hav.mass_kg",
      "> 0 kg"),
    C("hav-4dof-mass-neg", "hav=iso10068_4dof hav.masses_kg=[-1.0,1.0,1.0,1.0]",
      "hav.masses_kg", "> 0"),
    C("hav-push-too-high", "hav.push_n=500", "hav.push_n", "<= 300 N"),
    C("glove-mass-neg", "glove=dong_air_bladder glove.palm_mass_kg=-1",
      "glove.palm_mass_kg", ">= 0 kg"),
    # --------------------------------------------------------- diameters and areas
    C("orifice-diameter-zero", "tool.orifice_diameter_m=0", "tool.orifice_diameter_m",
      "> 0 m"),
    C("orifice-diameter-neg", "tool.orifice_diameter_m=-0.001", "tool.orifice_diameter_m",
      "> 0 m"),
    C("orifice-count-zero", "tool.orifice_count=0", "tool.orifice_count", ">= 1"),
    C("upper-chamber-area-zero", "tool.upper_chamber_area_m2=0",
      "tool.upper_chamber_area_m2", "> 0 m^2"),
    C("leak-area-neg", "tool.leak_area_m2=-1e-6", "tool.leak_area_m2", ">= 0 m^2"),
    C("heat-capacity-ratio", "tool.heat_capacity_ratio=2", "tool.heat_capacity_ratio",
      "<= 1.66667"),
    C("workpiece-stiffness-neg", "workpiece.elastic_stiffness_n_per_m=-5",
      "workpiece.elastic_stiffness_n_per_m", "> 0 N/m"),
    # ------------------------------------------------------------ speed and solver
    C("mean-tolerance-zero", "sim.mean_tolerance=0", "sim.mean_tolerance", "> 0"),
    C("mean-tolerance-neg", "sim.mean_tolerance=-0.1", "sim.mean_tolerance", "> 0"),
    C("mean-tolerance-one", "sim.mean_tolerance=1", "sim.mean_tolerance", "< 1"),
    C("max-measure-below-a-revolution", "sim.max_measure_s=0.01", "sim.max_measure_s",
      "one crank revolution"),
    C("max-measure-zero", "sim.max_measure_s=0", "sim.max_measure_s", "> 0 s"),
    C("speed-too-low", "tool.speed_bpm=1000", "tool.speed_bpm", "1300"),
    C("speed-too-high", "tool.speed_bpm=3000", "tool.speed_bpm", "2600"),
    C("sim-duration-zero", "sim.duration_s=0", "sim.duration_s", "> 0 s"),
    C("sim-rtol-too-big", "sim.rtol=0.5", "sim.rtol", "<= 0.01"),
    C("sim-sample-rate-low", "sim.sample_rate_hz=100", "sim.sample_rate_hz", ">= 5000 Hz"),
    C("sim-method-unknown", "sim.method=euler", "sim.method", "dopri5"),
    C("sim-starts-unknown", "sim.starts=[static,warm]", "sim.starts",
      "continuation"),
    C("rerun-unknown", "rerun=maybe", "rerun", "'off'", "off,", "off |", "save"),
    # ------------------------------------------------------- unknown group options
    C("group-hav-unknown", "hav=nope", "hav", "adewusi_6dof_p75"),
    C("group-glove-unknown", "glove=nope", "glove", "dong_air_bladder"),
    C("group-solver-unknown", "solver=nope", "solver", "rk4"),
    C("group-study-unknown", "study=nope", "study", "sobol"),
    C("group-tool-unknown", "tool=nope", "tool", "bosch_11313evs"),
    C("group-workpiece-unknown", "workpiece=nope", "workpiece", "energy_dissipator"),
    C("glove-on-4dof-hand", "glove=dong_air_bladder hav=iso10068_4dof", "glove",
      "bent-arm", "bent_arm", "adewusi"),
    # ---------------------------------------------------------------- unknown keys
    C("key-tool-typo", "tool.speed_bmp=1", "tool.speed_bmp", "speed_bpm"),
    C("key-sim-unknown", "sim.foo=1", "sim.foo", "not a key", "unknown", "no key",
      "not in struct"),
    C("key-new-top-level", "+foo.bar=1", "foo", "not a key", "unknown", "no key",
      "not in struct", "tool, hav"),
    C("key-plus-typo", "+tool.sped_bpm=1900", "tool.sped_bpm", "speed_bpm"),
    C("key-plus-typo-hav", "+hav.finger_mas_kg=0.1", "hav.finger_mas_kg", "finger_mass_kg"),
    C("key-delete", "~tool.speed_bpm", "tool.speed_bpm", "cannot be deleted"),
    C("sim-starts-not-a-list", "sim.starts=static", "sim.starts", "list"),
    C("sim-starts-empty", "sim.starts=[]", "sim.starts", "non-empty"),
    C("sim-starts-twice", "sim.starts=[static,static]", "sim.starts", "twice"),
    C("sim-max-period-zero", "sim.max_period_revs=0", "sim.max_period_revs", ">= 1"),
    C("sim-orbit-tolerance-zero", "sim.orbit_tolerance=0", "sim.orbit_tolerance", ">= 1e-12"),
    C("sim-steady-unknown", "sim.steady=forever", "sim.steady", "orbit"),
    C("exposure-hours-too-many", "exposure.daily_hours=30", "exposure.daily_hours", "<= 24 h"),
    C("exposure-hours-zero", "exposure.daily_hours=0", "exposure.daily_hours", "> 0 h"),
    C("run-dir-unwritable", "hydra.run.dir=/proc/hammerstudy/run", "hydra.run.dir",
      "cannot write", run=False),
    C("override-without-value", "tool.speed_bpm", "tool.speed_bpm", "="),
    # ---------------------------------------------------------------------- studies
    C("sobol-n-not-power-of-two", f"study=sobol study.n=100 {STUDY}", "study.n",
      "power of two"),
    C("sobol-n-one", f"study=sobol study.n=1 {STUDY}", "study.n", "power of two", ">= 2"),
    C("sobol-low-above-high",
      f"study=sobol study.design={{tmp}}/low_above_high.yaml study.n=4 {STUDY}",
      "tool.speed_bpm", "< high", "low < high", "must be <"),
    C("sobol-low-equals-high",
      f"study=sobol study.design={{tmp}}/low_equals_high.yaml study.n=4 {STUDY}",
      "tool.speed_bpm", "< high", "low < high", "must be <"),
    C("sobol-relative-reversed",
      f"study=sobol study.design={{tmp}}/relative_reversed.yaml study.n=4 {STUDY}",
      "tool.orifice_diameter_m", "< high", "low < high", "must be <"),
    C("study-unknown-metric",
      f"study=sobol study.design={{tmp}}/unknown_metric.yaml study.n=4 {STUDY}",
      "nope_metric", "handle_acc_hw_rms_m_s2"),
    C("study-unknown-factor-key",
      f"study=sobol study.design={{tmp}}/unknown_factor.yaml study.n=4 {STUDY}",
      "tool.nope_key", "not a key", "unknown"),
    C("study-unknown-file-field",
      f"study=grid study.design={{tmp}}/unknown_field.yaml {STUDY}",
      "bogus", "factors"),
    C("study-invalid-yaml",
      f"study=grid study.design={{tmp}}/invalid_yaml.yaml {STUDY}",
      "invalid_yaml.yaml", "line "),
    C("study-factor-bound-not-number",
      f"study=grid study.design={{tmp}}/bound_not_number.yaml {STUDY}",
      "tool.speed_bpm", "number"),
    C("handle-heavier-than-body", "tool.handle_mass_kg=9", "tool.handle_mass_kg",
      "below tool.mass_body_kg"),
    # a length typed in millimetres: its unit and allowed range, and what it meant
    C("length-in-millimetres", "tool.orifice_diameter_m=4", "tool.orifice_diameter_m",
      "tool.orifice_diameter_m is in m, allowed > 0 m and <= 10 m"),
    C("length-in-millimetres-crank", "tool.crank_radius_m=8", "tool.crank_radius_m",
      "tool.crank_radius_m is in m, allowed > 0 m and <= 10 m"),
    C("study-design-unknown", f"study=sobol study.design=no_such_study {STUDY}",
      "study.design", "design_sensitivity"),
    C("study-impute-unknown", f"study=sobol study.impute=zero {STUDY}", "study.impute",
      "median"),
    C("study-grid-levels-one", f"study=grid study.levels=1 {STUDY}", "study.levels",
      ">= 2"),
    C("study-morris-trajectories-one", f"study=morris study.trajectories=1 {STUDY}",
      "study.trajectories", ">= 2"),
    C("study-name-outside-store", f"study=sobol study.name=../elsewhere {STUDY}",
      "study.name", "plain directory name"),
    C("study-grid-too-large", f"study=grid study.levels=64 study.design=design_sensitivity "
      f"{STUDY}", "study.levels", "at most"),
    C("study-store-unwritable", "study=sobol study.store_dir=/proc/hammerstudy study.n=4 "
      "study.n_jobs=1 study.progress=false", "study.store_dir", "cannot write"),
    C("study-factor-not-numeric",
      f"study=grid study.design={{tmp}}/factor_not_numeric.yaml {STUDY}",
      "sim.method", "numeric"),
    C("study-factor-bound-out-of-range",
      f"study=grid study.design={{tmp}}/bound_out_of_range.yaml {STUDY}",
      "tool.mass_striker_kg", "> 0 kg"),
    C("study-duplicated-key", f"study=grid study.design={{tmp}}/duplicated_key.yaml {STUDY}",
      "duplicated_key.yaml", "duplicated key"),
    C("study-override-not-key-value",
      f"study=grid study.design={{tmp}}/override_not_pair.yaml {STUDY}",
      "overrides[0]", "key=value"),
    C("study-override-unknown-key",
      f"study=grid study.design={{tmp}}/override_unknown_key.yaml {STUDY}",
      "tool.nope_key", "unknown"),
    C("study-override-out-of-range",
      f"study=grid study.design={{tmp}}/override_out_of_range.yaml {STUDY}",
      "tool.mass_body_kg", "> 0 kg"),
    C("study-outputs-not-a-list",
      f"study=grid study.design={{tmp}}/outputs_not_list.yaml {STUDY}",
      "outputs", "list"),
    # ------------------------------------------------------------- optimize / calibrate
    C("optimize-no-objectives", f"study=optimize study.design={{tmp}}/opt_no_objectives.yaml "
      f"{STUDY}", "objectives", "at least one"),
    C("optimize-unknown-metric", f"study=optimize study.design={{tmp}}/opt_unknown_metric.yaml "
      f"{STUDY}", "objectives[0].metric", "blow_energy_j"),
    C("optimize-bad-direction", f"study=optimize study.design={{tmp}}/opt_bad_direction.yaml "
      f"{STUDY}", "objectives[0].direction", "'minimize' or 'maximize'"),
    C("optimize-zero-budget", f"study=optimize study.design={{tmp}}/opt_zero_budget.yaml "
      f"{STUDY}", "search.trials", "from 1 to"),
    C("optimize-constraint-unknown-metric",
      f"study=optimize study.design={{tmp}}/opt_constraint_unknown.yaml {STUDY}",
      "nope_metric", "available"),
    C("optimize-label-typo", f"study=optimize study.design={{tmp}}/opt_label_typo.yaml "
      f"{STUDY}", "workin", "working"),
    C("optimize-seed-too-large", f"study=optimize study.design={{tmp}}/opt_big_seed.yaml "
      f"{STUDY}", "search.seed", "4294967295"),
    C("optimize-sampler-unknown", f"study=optimize study.design={{tmp}}/opt_bad_sampler.yaml "
      f"{STUDY}", "search.sampler", "nsga2"),
    C("optimize-storage-unopenable", "study=optimize study.design={tmp}/opt_ok.yaml "
      "study.optuna_storage=sqlite:////proc/no/such/optuna.db " + STUDY,
      "study.optuna_storage", "cannot be opened"),
    C("calibrate-unknown-column", f"study=calibrate study.design={{tmp}}/cal_unknown_column.yaml"
      f" {STUDY}", "unknown_column.csv", "columns are"),
    C("calibrate-unknown-metric", f"study=calibrate study.design={{tmp}}/cal_unknown_metric.yaml"
      f" {STUDY}", "unknown_metric.csv:2", "available metrics"),
    C("calibrate-unknown-key", f"study=calibrate study.design={{tmp}}/cal_unknown_key.yaml"
      f" {STUDY}", "tool.nope_key", "unknown"),
    C("calibrate-value-not-number", f"study=calibrate study.design={{tmp}}/cal_value_text.yaml"
      f" {STUDY}", "value_text.csv:2", "not a number"),
    C("calibrate-weight-zero", f"study=calibrate study.design={{tmp}}/cal_weight_zero.yaml"
      f" {STUDY}", "weight_zero.csv:2", "> 0"),
    C("calibrate-fit-group-unknown", f"study=calibrate study.design={{tmp}}/cal_bad_group.yaml"
      f" {STUDY}", "fit_groups", "the groups are"),
    C("calibrate-case-sets-a-factor", f"study=calibrate study.design={{tmp}}/cal_clash.yaml"
      f" {STUDY}", "tool.orifice_diameter_m", "fitted parameter"),
    C("calibrate-targets-missing", f"study=calibrate study.design={{tmp}}/cal_no_file.yaml"
      f" {STUDY}", "no_such_targets.csv", "file"),
    # ---------------------------------------------------------------- continuation
    C("continuation-one-point", "continuation tool.speed_bpm=1300:2600:1", "tool.speed_bpm",
      "at least 2", module=REPORTS, run=False),
    C("continuation-not-numeric", "continuation sim.method=1:2:3", "sim.method", "numeric",
      module=REPORTS, run=False),
    C("continuation-unknown-key", "continuation tool.sped_bpm=1:2:3", "tool.sped_bpm",
      "speed_bpm", module=REPORTS, run=False),
    C("continuation-out-of-range", "continuation tool.speed_bpm=900:2600:4",
      "tool.speed_bpm", "1300-2600", module=REPORTS, run=False),
    C("continuation-not-a-range", "continuation tool.speed_bpm=fast", "tool.speed_bpm",
      "LOW:HIGH:POINTS", module=REPORTS, run=False),
    C("continuation-unknown-metric", "continuation tool.speed_bpm=1300:1400:2 --metrics nope",
      "nope", "handle_acc_hw_rms_m_s2", module=REPORTS, run=False),
    # ------------------------------------------------------------------ run store
    C("collect-corrupt-results", "{tmp}/store_corrupt_results", "results.parquet",
      "parquet", module=COLLECT, run=False),
    C("collect-corrupt-part", "{tmp}/store_corrupt_part", "part-x.parquet", "parquet",
      module=COLLECT, run=False),
    C("collect-fake-magic-part", "{tmp}/store_fake_magic", "part-magic.parquet", "parquet",
      module=COLLECT, run=False),
    C("collect-empty-part", "{tmp}/store_empty_part", "part-empty.parquet", "parquet",
      module=COLLECT, run=False),
    # -------------------------------------------- a study key without its study
    C("study-key-without-study", "study.n=128", "study.n", "study=sobol"),
    C("study-design-without-study", "study.design=design_sensitivity", "study.design",
      "study=sobol"),
    C("chapter4-study-key-unused", "study=chapter4 study.n=64", "study.n",
      "drop it"),
    C("sweep-study-key-without-study", "-m tool.speed_bpm=1500,1800 study.n=1,2", "study.n",
      "study=sobol"),
    C("collect-foreign-part", "{tmp}/store_foreign_part", "part-foreign.parquet",
      "hammerstudy", module=COLLECT, run=False),
    C("collect-foreign-results", "{tmp}/store_foreign_results", "results.parquet",
      "hammerstudy", module=COLLECT, run=False),
    C("collect-not-a-directory", "{tmp}/no_such_dir", "no_such_dir", "directory",
      module=COLLECT, run=False),
    C("collect-part-missing-core-column", "{tmp}/store_missing_column",
      "part-nostatus.parquet", "core column 'status'", module=COLLECT, run=False),
    C("collect-part-wrong-core-type", "{tmp}/store_wrong_type", "part-badtype.parquet",
      "sample_index", module=COLLECT, run=False),
    # ------------------------------------- nothing silently ignored or changed (item 3)
    C("bool-given-as-two", "tool.choked_flow=2", "tool.choked_flow", "true or false"),
    C("bool-run-option-as-two", "resume=2", "resume", "true or false"),
    C("bool-given-as-two-in-study-file",
      f"study=grid study.design={{tmp}}/bool_as_two.yaml {STUDY}", "tool.clip_contact_forces",
      "true or false"),
    C("duplicate-key-then-bad-value", "tool.speed_bpm=1500 tool.speed_bpm=fast",
      "tool.speed_bpm", "number"),
    *[C(f"grip-on-{label}", f"hav={option} hav.grip_n=50", "hav.grip_n", "adewusi_6dof_p75")
      for label, option in (("4dof", "iso10068_4dof"), ("1dof", "reynolds_soedel_1dof"),
                            ("rigid", "none"))],
    C("grip-factor-on-4dof", f"study=grid study.design={{tmp}}/grip_factor.yaml {STUDY}",
      "hav.grip_n", "bent-arm"),
    C("study-factor-fixed-by-overrides",
      f"study=grid study.design={{tmp}}/factor_overridden.yaml {STUDY}", "tool.speed_bpm",
      "would be ignored"),
    C("study-factor-fixed-on-command-line",
      f"study=sobol study.n=4 tool.speed_bpm=2000 {STUDY}", "tool.speed_bpm=2000",
      "relative"),
    C("study-overrides-key-twice",
      f"study=grid study.design={{tmp}}/override_twice.yaml {STUDY}", "overrides[1]",
      "keep one"),
    C("study-file-overrides-a-study-key",
      f"study=grid study.design={{tmp}}/override_study_key.yaml {STUDY}", "study.levels=5",
      "command line"),
    C("grid-trajectories-ignored", f"study=grid study.trajectories=8 {STUDY}",
      "study.trajectories", "study=morris"),
    C("sobol-levels-ignored", f"study=sobol study.levels=5 {STUDY}", "study.levels",
      "study=grid|morris"),
    C("sobol-trials-ignored", f"study=sobol study.trials=10 {STUDY}", "study.trials",
      "study=optimize|calibrate"),
    C("morris-n-ignored", f"study=morris study.n=64 {STUDY}", "study.n", "study=sobol"),
    C("optimize-seed-ignored", f"study=optimize study.seed=3 {STUDY}", "study.seed",
      "study=sobol|morris"),
    C("sobol-on-an-optimization-file", f"study=sobol study.design=design_optimization {STUDY}",
      "design_optimization.yaml", "study=optimize"),
    C("grid-on-a-calibration-file", f"study=grid study.design=thesis_calibration {STUDY}",
      "thesis_calibration.yaml", "study=calibrate"),
    C("grid-integer-between-levels",
      f"study=grid study.design={{tmp}}/integer_factor.yaml study.levels=3 {STUDY}",
      "tool.orifice_count", "study.levels = 2 or 8"),
    C("morris-integer-between-levels",
      f"study=morris study.design={{tmp}}/integer_factor.yaml study.levels=4 {STUDY}",
      "tool.orifice_count", "study.levels = 2 or 8"),
    C("sobol-integer-factor",
      f"study=sobol study.design={{tmp}}/integer_factor.yaml study.n=4 {STUDY}",
      "tool.orifice_count", "study=grid"),
    C("integer-factor-bounds",
      f"study=optimize study.design={{tmp}}/integer_bounds.yaml {STUDY}",
      "tool.orifice_count", "not an integer"),
    C("sweep-integer-key-not-integer", "-m tool.orifice_count=1,4.5,8", "tool.orifice_count",
      "integer"),
    # ------------------------------- messages that name the culprit (item 5)
    C("lexer-unicode-minus", "tool.speed_bpm=\u22121830", "'tool.speed_bpm=\u22121830'",
      "tool.speed_bpm=-1830"),
    C("lexer-non-ascii-key", "tool.sp\u00e9ed_bpm=1830", "'tool.sp\u00e9ed_bpm=1830'",
      "a key is names of ASCII letters"),
    C("lexer-empty-name", "tool..speed_bpm=1830", "'tool..speed_bpm=1830'",
      "a key is names of ASCII letters"),
    C("lexer-no-key", "=1830", "'=1830'", "a key is names of ASCII letters"),
    C("lexer-non-ascii-value", "study.name=h\u00e9llo", "'study.name=h\u00e9llo'", "quote"),
    C("list-where-a-number-is-expected", "tool.mass_body_kg=4,35", "tool.mass_body_kg",
      "a number is expected"),
    C("list-without-brackets", "sim.starts=static,spin_up", "sim.starts",
      "sim.starts=[static,spin_up]"),
    C("group-several-options-without-multirun", "hav=none,iso10068_4dof", "hav", "-m"),
    C("group-list", "hav=[a,b]", "hav", "one option"),
    C("group-empty", "hav=", "hav", "one option"),
    *[C(f"too-large-{key.replace('.', '-').replace('_', '-')}", f"{pre}{key}={value}", key,
        allowed)
      for pre, key, value, allowed in (
          ("", "tool.mass_body_kg", "1e300", "<= 100 kg"),
          ("", "tool.mass_striker_kg", "1e300", "<= 100 kg"),
          ("", "tool.mass_bolt_kg", "1e300", "<= 100 kg"),
          ("", "tool.mass_bit_kg", "1e300", "<= 100 kg"),
          ("", "tool.striker_bolt_stiffness_n_per_m", "1e300", "<= 1e+12 N/m"),
          ("", "tool.bolt_body_damping_ns_per_m", "1e300", "<= 1e+08 N s/m"),
          ("", "tool.crank_radius_m", "1e300", "<= 10 m"),
          ("", "tool.upper_chamber_area_m2", "1e300", "<= 1 m^2"),
          ("", "tool.spring_preload_n", "1e300", "<= 10000 N"),
          ("", "tool.atmospheric_pressure_pa", "1e300", "<= 1e+07 Pa"),
          ("", "tool.speed_bpm", "1e300", "<= 100000 bpm"),
          ("", "workpiece.elastic_stiffness_n_per_m", "1e300", "<= 1e+12 N/m"),
          ("", "workpiece.plastic_damping_ns_per_m", "1e300", "<= 1e+08 N s/m"),
          ("", "hav.trunk_mass_kg", "1e300", "<= 500 kg"),
          ("", "hav.trunk_inertia_kg_m2", "1e300", "<= 100 kg m^2"),
          ("", "hav.wrist_stiffness_n_per_m", "1e300", "<= 1e+12 N/m"),
          ("hav=reynolds_soedel_1dof ", "hav.mass_kg", "1e300", "<= 500 kg"),
          ("glove=dong_air_bladder ", "glove.palm_mass_kg", "1e300", "<= 10 kg"),
      )],
    C("too-large-hav-masses-item", "hav=iso10068_4dof hav.masses_kg=[1e300,1.0,1.0,1.0]",
      "hav.masses_kg[0]", "<= 500 kg"),
    C("not-finite-mass", "tool.mass_body_kg=inf", "tool.mass_body_kg", "finite"),
]
# fmt: on

IDS = [case.id for case in CORPUS]
assert len(set(IDS)) == len(IDS), "duplicate case ids"

#: Cases run as real subprocesses (one of each kind of check), the rest in process
SUBPROCESS_CASES = {
    "type-speed-str", "key-plus-typo", "study-duplicated-key", "collect-corrupt-part",
    "continuation-one-point", "run-dir-unwritable",
}
assert SUBPROCESS_CASES <= set(IDS)


# ------------------------------------------------------------------------ scratch data

_SEARCH_FACTORS = "factors:\n  tool.orifice_diameter_m: {relative: [0.9, 1.1]}\n"

STUDY_FILES = {
    "low_above_high.yaml": "outputs: [handle_acc_hw_rms_m_s2]\n"
    "factors:\n  tool.speed_bpm: [2600.0, 1300.0]\n",
    "low_equals_high.yaml": "outputs: [handle_acc_hw_rms_m_s2]\n"
    "factors:\n  tool.speed_bpm: [1500.0, 1500.0]\n",
    "relative_reversed.yaml": "outputs: [handle_acc_hw_rms_m_s2]\n"
    "factors:\n  tool.orifice_diameter_m: {relative: [1.5, 0.6]}\n",
    "unknown_metric.yaml": "outputs: [handle_acc_hw_rms_m_s2, nope_metric]\n"
    "factors:\n  tool.speed_bpm: [1300.0, 2600.0]\n",
    "unknown_factor.yaml": "outputs: [handle_acc_hw_rms_m_s2]\n"
    "factors:\n  tool.nope_key: [1.0, 2.0]\n",
    "unknown_field.yaml": "outputs: [handle_acc_hw_rms_m_s2]\nbogus: 1\n"
    "factors:\n  tool.speed_bpm: [1300.0, 2600.0]\n",
    "invalid_yaml.yaml": "outputs: [handle_acc_hw_rms_m_s2\nfactors:\n  - : : [\n",
    "bound_not_number.yaml": "outputs: [handle_acc_hw_rms_m_s2]\n"
    "factors:\n  tool.speed_bpm: [low, 2600.0]\n",
    "factor_not_numeric.yaml": "outputs: [handle_acc_hw_rms_m_s2]\n"
    "factors:\n  sim.method: [1.0, 2.0]\n",
    "bound_out_of_range.yaml": "outputs: [handle_acc_hw_rms_m_s2]\n"
    "factors:\n  tool.mass_striker_kg: [-0.1, 0.2]\n",
    "duplicated_key.yaml": "outputs: [handle_acc_hw_rms_m_s2]\n"
    "factors:\n  tool.speed_bpm: [1300.0, 2600.0]\n  tool.speed_bpm: [1400.0, 2000.0]\n",
    "override_not_pair.yaml": "outputs: [handle_acc_hw_rms_m_s2]\noverrides: [fast]\n"
    "factors:\n  tool.speed_bpm: [1300.0, 2600.0]\n",
    "override_unknown_key.yaml": "outputs: [handle_acc_hw_rms_m_s2]\n"
    "overrides: [tool.nope_key=1]\nfactors:\n  tool.speed_bpm: [1300.0, 2600.0]\n",
    "override_out_of_range.yaml": "outputs: [handle_acc_hw_rms_m_s2]\n"
    "overrides: [tool.mass_body_kg=-4]\nfactors:\n  tool.speed_bpm: [1300.0, 2600.0]\n",
    "outputs_not_list.yaml": "outputs: handle_acc_hw_rms_m_s2\n"
    "factors:\n  tool.speed_bpm: [1300.0, 2600.0]\n",
    **{f"opt_{name}.yaml": _SEARCH_FACTORS + text for name, text in {
        "no_objectives": "",
        "unknown_metric": "objectives: [{metric: nope_metric, direction: minimize}]\n",
        "bad_direction": "objectives: [{metric: blow_energy_j, direction: biggest}]\n",
        "zero_budget": "objectives: [{metric: blow_energy_j, direction: maximize}]\n"
        "search: {trials: 0}\n",
        "constraint_unknown": "objectives: [{metric: blow_energy_j, direction: maximize}]\n"
        "constraints: ['nope_metric >= 1']\n",
        "label_typo": "objectives: [{metric: blow_energy_j, direction: maximize}]\n"
        "constraints: ['regime == workin']\n",
        "big_seed": "objectives: [{metric: blow_energy_j, direction: maximize}]\n"
        "search: {seed: 4294967296}\n",
        "bad_sampler": "objectives: [{metric: blow_energy_j, direction: maximize}]\n"
        "search: {sampler: gradient}\n",
        "ok": "objectives: [{metric: blow_energy_j, direction: maximize}]\n",
    }.items()},
    **{f"cal_{name}.yaml": _SEARCH_FACTORS + f"targets: {target}\n" for name, target in {
        "unknown_column": "unknown_column.csv", "unknown_metric": "unknown_metric.csv",
        "unknown_key": "unknown_key.csv", "value_text": "value_text.csv",
        "weight_zero": "weight_zero.csv", "no_file": "no_such_targets.csv",
        "bad_group": "good_targets.csv\nfit_groups: [lab, \"4.1\"]",
        "clash": "clash_targets.csv",
    }.items()},
    **{name: "group,case,overrides,metric,value,weight,reference\n" + row for name, row in {
        "unknown_column.csv": "",
        "unknown_metric.csv": "a,nominal,,nope_metric,1.0,1,\n",
        "unknown_key.csv": "a,nominal,tool.nope_key=1,blow_energy_j,3.5,1,\n",
        "value_text.csv": "a,nominal,,blow_energy_j,big,1,\n",
        "weight_zero.csv": "a,nominal,,blow_energy_j,3.5,0,\n",
        "good_targets.csv": "lab,nominal,,blow_energy_j,3.5,1,\n",
        "clash_targets.csv": "a,big,tool.orifice_diameter_m=0.004,blow_energy_j,3.5,1,\n",
    }.items()},
}
STUDY_FILES["unknown_column.csv"] = "group,case,overrides,metric,value,colour\n"
STUDY_FILES.update({
    "bool_as_two.yaml": "outputs: [handle_acc_hw_rms_m_s2]\n"
    "overrides: [tool.clip_contact_forces=2]\nfactors:\n  tool.speed_bpm: [1300.0, 2600.0]\n",
    "grip_factor.yaml": "outputs: [handle_acc_hw_rms_m_s2]\noverrides: [hav=iso10068_4dof]\n"
    "factors:\n  hav.grip_n: [0.0, 50.0]\n",
    "factor_overridden.yaml": "outputs: [handle_acc_hw_rms_m_s2]\n"
    "overrides: [tool.speed_bpm=2000]\nfactors:\n  tool.speed_bpm: [1300.0, 2600.0]\n",
    "override_twice.yaml": "outputs: [handle_acc_hw_rms_m_s2]\n"
    "overrides: [hav.push_n=60, hav.push_n=70]\nfactors:\n  tool.speed_bpm: [1300.0, 2600.0]\n",
    "override_study_key.yaml": "outputs: [handle_acc_hw_rms_m_s2]\n"
    "overrides: [study.levels=5]\nfactors:\n  tool.speed_bpm: [1300.0, 2600.0]\n",
    "integer_factor.yaml": "outputs: [handle_acc_hw_rms_m_s2]\n"
    "factors:\n  tool.orifice_count: [1, 8]\n",
    "integer_bounds.yaml": "objectives: [{metric: blow_energy_j, direction: maximize}]\n"
    "factors:\n  tool.orifice_count: {relative: [0.6, 1.5]}\n",
})


def _foreign_parquet(path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    pd.DataFrame({"a": [1.0, 2.0], "b": ["x", "y"]}).to_parquet(path)


def _marked_parquet(path: Path, columns: dict) -> None:
    """A Parquet file with the hammerstudy store marker but the wrong columns."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from hammerstudy.study.store import provenance_metadata

    path.parent.mkdir(parents=True, exist_ok=True)
    table = pa.table(columns).replace_schema_metadata(provenance_metadata())
    pq.write_table(table, path)


def _random_bytes(path: Path, head: bytes = b"", tail: bytes = b"", n: int = 4096) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(head + np.random.default_rng(7).bytes(n) + tail)


def make_scratch(tmp: Path) -> None:
    """Study files and broken stores under ``tmp``."""
    for name, text in STUDY_FILES.items():
        (tmp / name).write_text(text)
    _random_bytes(tmp / "store_corrupt_results" / "results.parquet")
    _random_bytes(tmp / "store_corrupt_part" / "parts" / "part-x.parquet")
    _random_bytes(
        tmp / "store_fake_magic" / "parts" / "part-magic.parquet",
        head=b"PAR1",
        tail=b"\x10\x00\x00\x00PAR1",
    )
    (tmp / "store_empty_part" / "parts").mkdir(parents=True)
    (tmp / "store_empty_part" / "parts" / "part-empty.parquet").write_bytes(b"")
    _foreign_parquet(tmp / "store_foreign_part" / "parts" / "part-foreign.parquet")
    _foreign_parquet(tmp / "store_foreign_results" / "results.parquet")
    _marked_parquet(tmp / "store_missing_column" / "parts" / "part-nostatus.parquet",
                    {"run_id": ["a"], "study_id": ["s"], "sample_index": [0]})
    _marked_parquet(tmp / "store_wrong_type" / "parts" / "part-badtype.parquet",
                    {"run_id": ["a"], "study_id": ["s"], "sample_index": ["zero"],
                     "status": ["ok"]})


def _argv(case: Case, tmp: Path) -> list[str]:
    args = [a.replace("{tmp}", str(tmp)) for a in case.args]
    if case.run and case.module == "hammerstudy":
        keys = {a.partition("=")[0] for a in args}
        short = [s for s in SHORT if s.partition("=")[0] not in keys]
        args += [*short, f"hydra.run.dir={tmp}/runs/{case.id}"]
    return args


@pytest.fixture(scope="module")
def scratch(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("bad_input")
    make_scratch(tmp)
    return tmp


@pytest.fixture(scope="module")
def corpus_results(request, scratch) -> dict[str, subprocess.CompletedProcess]:
    """Run every selected case of the corpus concurrently, once per module."""
    wanted = set()
    for item in request.session.items:
        callspec = getattr(item, "callspec", None)
        if callspec is not None and isinstance(callspec.params.get("case"), Case):
            wanted.add(callspec.params["case"].id)
    cases = [c for c in CORPUS if c.id in wanted]
    workers = max(2, min(8, os.cpu_count() or 2))
    with ThreadPoolExecutor(max_workers=workers) as pool:
        futures = {c.id: pool.submit(_run, c.module, _argv(c, scratch)) for c in cases
                   if c.id in SUBPROCESS_CASES}
        results = {c.id: _run_in_process(c.module, _argv(c, scratch)) for c in cases
                   if c.id not in SUBPROCESS_CASES}
        results.update({cid: future.result() for cid, future in futures.items()})
    return results


def _check_one_line(done: subprocess.CompletedProcess, field: str, allowed: tuple[str, ...]):
    err = done.stderr.strip()
    detail = f"exit code {done.returncode}, stderr:\n{done.stderr}"
    assert done.returncode == 2, detail
    assert "Traceback" not in err, detail
    assert len(err.splitlines()) == 1, f"not one line: {detail}"
    assert field in err, f"field {field!r} not named: {detail}"
    assert any(a.lower() in err.lower() for a in allowed), (
        f"none of {allowed!r} (what is allowed) in the message: {detail}"
    )


#: The cases of the fast subset (``-m "not slow"``): the subprocess ones and the first
#: of each kind (the id's first word); every case runs in the whole suite.
FAST_CASES = SUBPROCESS_CASES | {next(c.id for c in CORPUS if c.id.split("-")[0] == kind)
                                 for kind in dict.fromkeys(c.id.split("-")[0] for c in CORPUS)}


@pytest.mark.parametrize("case", [
    pytest.param(case, id=case.id, marks=() if case.id in FAST_CASES else pytest.mark.slow)
    for case in CORPUS])
def test_bad_input_is_one_line_naming_the_field(case, corpus_results):
    _check_one_line(corpus_results[case.id], case.field, case.allowed)


def test_bad_input_leaves_no_result_behind(corpus_results, scratch):
    """No case may leave a Parquet part or a collected store a later collect would
    take as a result, nor a metrics.json."""
    assert corpus_results  # the corpus ran
    leftovers = [p for p in scratch.rglob("*") if p.suffix == ".parquet"
                 and not p.parent.name.startswith("store_")
                 and not p.parent.parent.name.startswith("store_")]
    leftovers += list(scratch.rglob("metrics.json"))
    assert leftovers == []


@pytest.mark.parametrize("speed", ["1000", "3000"])
def test_speed_outside_range_is_allowed_when_asked(speed, tmp_path):
    done = _run_in_process(
        "hammerstudy",
        [
            f"tool.speed_bpm={speed}",
            "tool.allow_speed_outside_range=true",
            *SHORT,
            f"hydra.run.dir={tmp_path}",
        ],
    )
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "metrics.json").is_file()


@pytest.mark.slow
@pytest.mark.parametrize(
    "args",
    [["tool.mass_body_kg=-1"], ["hav=nope"], ["tool.speed_bmp=1"]],
    ids=["range", "group-option", "unknown-key"],
)
def test_debug_flag_shows_the_traceback(args, tmp_path):
    done = _run("hammerstudy", ["--debug", *args, *SHORT, f"hydra.run.dir={tmp_path}"])
    assert done.returncode != 0, done.stderr
    assert "Traceback" in done.stderr, done.stderr


# ------------------------------------------------------------------ Python level


@pytest.mark.parametrize(
    ("target", "name"),
    [
        ("store_corrupt_results/results.parquet", "results.parquet"),
        ("store_corrupt_results", "results.parquet"),
        ("store_corrupt_part", "part-x.parquet"),
        ("store_fake_magic/parts/part-magic.parquet", "part-magic.parquet"),
        ("store_empty_part", "part-empty.parquet"),
        ("store_foreign_part/parts/part-foreign.parquet", "part-foreign.parquet"),
        ("store_foreign_part", "part-foreign.parquet"),
        ("store_foreign_results", "results.parquet"),
        ("no_such_file.parquet", "no_such_file.parquet"),
        ("low_above_high.yaml", "low_above_high.yaml"),
    ],
    ids=[
        "corrupt-file",
        "corrupt-results-dir",
        "corrupt-part-dir",
        "fake-magic-file",
        "empty-part-dir",
        "foreign-file",
        "foreign-part-dir",
        "foreign-results-dir",
        "missing-file",
        "not-parquet-suffix",
    ],
)
def test_results_load_raises_store_error_naming_the_file(target, name, scratch):
    from hammerstudy import results

    with pytest.raises(results.StoreError) as info:
        results.load(scratch / target)
    message = str(info.value)
    assert name in message, message
    assert len(message.strip().splitlines()) == 1, message


@pytest.mark.parametrize(
    "target",
    [
        "store_corrupt_results/results.parquet",
        "store_foreign_results/results.parquet",
        "store_foreign_part",
    ],
    ids=["corrupt", "foreign", "foreign-part-dir"],
)
def test_results_load_provenance_raises_store_error(target, scratch):
    from hammerstudy import results

    with pytest.raises(results.StoreError) as info:
        results.load_provenance(scratch / target)
    assert len(str(info.value).strip().splitlines()) == 1, str(info.value)


@pytest.mark.parametrize(
    ("overrides", "field"),
    [
        (["tool.mass_body_kg=-1"], "tool.mass_body_kg"),
        (["tool.speed_bpm=fast"], "tool.speed_bpm"),
        (["hav=nope"], "hav"),
        (["tool.speed_bmp=1"], "tool.speed_bmp"),
        (["glove=dong_air_bladder", "hav=iso10068_4dof"], "glove"),
    ],
    ids=["range", "type", "group-option", "unknown-key", "glove-4dof"],
)
def test_simulate_raises_a_value_error_naming_the_field(overrides, field):
    import hammerstudy as hs

    with pytest.raises(ValueError) as info:
        hs.simulate([*overrides, *SHORT])
    message = str(info.value)
    assert field in message, message
    assert len(message.strip().splitlines()) == 1, message


def test_study_keys_a_kind_reads_are_accepted():
    from hammerstudy.app.precheck import check_study_keys

    check_study_keys("chapter4", ["study.n_jobs=1", "tool.speed_bpm=2000"])
    check_study_keys("single", ["tool.speed_bpm=2000", "study=single"])
    check_study_keys("sobol", ["study.n=64", "study.design=design_sensitivity"])
    check_study_keys("morris", ["study.levels=4", "study.trajectories=8", "study.seed=1"])
    check_study_keys("grid", ["study.levels=5", "study.n_jobs=1", "study.store_dir=x"])
    check_study_keys("optimize", ["study.trials=8", "study.optuna_storage=sqlite:///x.db"])
    check_study_keys("calibrate", ["study.trials=8", "study.progress=false"])
    with pytest.raises(ValueError, match=r"^\+?study\.seed has no effect with study=single"):
        check_study_keys("single", ["+study.seed=3"])
    with pytest.raises(ValueError, match=r"^study\.optuna_storage has no effect with "
                                         r"study=calibrate"):
        check_study_keys("calibrate", ["study.optuna_storage=sqlite:///x.db"])


def test_shipped_study_files_pass_their_own_kind(tmp_path):
    """Every shipped study file, with the kind that ships with it, passes every check
    (the declared upper bounds, the fields each kind reads, integer factors)."""
    from hammerstudy.app.precheck import precheck

    for kind, design in (("grid", "speed_orifice_grid"), ("sobol", "design_sensitivity"),
                         ("morris", "design_sensitivity"),
                         ("optimize", "design_optimization"),
                         ("calibrate", "thesis_calibration"),
                         ("calibrate", "lab_handle_calibration"),
                         ("compare", "glove_push")):
        precheck([f"study={kind}", f"study.design={design}",
                  f"study.store_dir={tmp_path}/studies"], multirun=False)
    for hav in ("none", "reynolds_soedel_1dof", "iso10068_4dof", "adewusi_6dof_p50",
                "adewusi_6dof_p75"):
        precheck([f"hav={hav}"], multirun=False)
    precheck(["glove=dong_air_bladder", "solver=rk4"], multirun=False)


def test_a_key_given_twice_warns_in_one_line_and_the_last_value_runs(tmp_path):
    """Hydra lets the last value win: the run goes on with it, and one warning line
    names the key and both values."""
    import json

    done = _run_in_process("hammerstudy", ["tool.speed_bpm=1500", *SHORT,
                                           "tool.speed_bpm=1600", f"hydra.run.dir={tmp_path}"])
    assert done.returncode == 0, done.stderr
    lines = done.stderr.strip().splitlines()
    assert lines == ["hammerstudy: warning: tool.speed_bpm is given twice (1500, then 1600): "
                     "the last, tool.speed_bpm=1600, is used"], done.stderr
    assert "speed_bpm: 1600.0" in (tmp_path / ".hydra" / "config.yaml").read_text()
    assert json.loads((tmp_path / "metrics.json").read_text())["metrics"]


def test_duplicate_keys_warning_names_every_repeated_key():
    from hammerstudy.app.errors import duplicate_keys_warning

    assert duplicate_keys_warning(["tool.speed_bpm=1500", "hav=none"]) is None
    assert duplicate_keys_warning(["hav=none", "+hav.push_n=60", "hav=iso10068_4dof",
                                   "hav.push_n=70", "hav.push_n=80"]) == (
        "hav is given twice (none, then iso10068_4dof): the last, hav=iso10068_4dof, is used; "
        "hav.push_n is given 3 times (60, then 70, then 80): the last, hav.push_n=80, is used")


def test_check_integer_values_names_the_value_it_would_round():
    """The helper a range of an integer parameter goes through (grid and Morris levels;
    the continuation's KEY=LOW:HIGH:POINTS may use it too)."""
    from hammerstudy.study.study_file import check_integer_values

    check_integer_values("tool.orifice_count", [1.0, 4.0, 7.0], "range")
    with pytest.raises(ValueError, match=r"^range: tool\.orifice_count is an integer "
                                         r"parameter, and 4\.5 .* as 4$"):
        check_integer_values("tool.orifice_count", [1.0, 4.5, 8.0], "range")


@pytest.mark.parametrize(
    ("override", "line"),
    [
        # the orifice (4 mm typed as 4) lies in the 33 mm bushing: both keys with their
        # units, the typed key's range, and what 4 mm is in metres
        ("tool.orifice_diameter_m=4",
         "tool.orifice_diameter_m = 4 m must be below tool.bushing_length_m = 0.033 m (the "
         "orifices open and close along the control bushing, Eqs. 3.4-3.13); "
         "tool.orifice_diameter_m is in m, allowed > 0 m and <= 10 m; the unit is m: 4 is "
         "4 m (4 mm is tool.orifice_diameter_m=0.004)"),
        # a value the size of metres gets no millimetre hint
        ("tool.orifice_diameter_m=0.05",
         "tool.orifice_diameter_m = 0.05 m must be below tool.bushing_length_m = 0.033 m (the "
         "orifices open and close along the control bushing, Eqs. 3.4-3.13); "
         "tool.orifice_diameter_m is in m, allowed > 0 m and <= 10 m"),
        # out of range: the hint only where the value in metres is allowed
        ("tool.crank_radius_m=16",
         "tool.crank_radius_m = 16.0 is out of range: must be <= 10 m; the unit is m: 16 is "
         "16 m (16 mm is tool.crank_radius_m=0.016)"),
        ("tool.crank_radius_m=1e300",
         "tool.crank_radius_m = 1e+300 is out of range: must be <= 10 m"),
        ("tool.upper_chamber_area_m2=801.74",
         "tool.upper_chamber_area_m2 = 801.74 is out of range: must be <= 1 m^2; the unit is "
         "m²: 801.74 is 801.74 m² (801.74 mm² is tool.upper_chamber_area_m2=0.00080174)"),
    ],
    ids=["mm-relation", "metres-relation", "mm-range", "huge-range", "mm2-range"],
)
def test_a_length_in_millimetres_gets_its_unit_range_and_meaning(override, line):
    """README: an out-of-range value fails with the key's name and the allowed range. A
    length typed in millimetres may pass its own range (<= 10 m) and break a relation
    instead; the line still names the key's unit and range, and what it meant."""
    import hammerstudy as hs

    with pytest.raises(ValueError) as info:
        hs.default_case([override])
    assert str(info.value) == line


@pytest.mark.parametrize(("value", "unit", "high", "hinted"), [
    (0.999, "m", 10.0, False), (1.0, "m", 10.0, True),           # each side of 1 m
    (1.0e4, "m", 10.0, True), (1.0e4 + 1, "m", 10.0, False),     # in mm it must be allowed
    (0.00999, "m^2", 1.0, False), (0.01, "m^2", 1.0, True),      # each side of 0.01 m²
    (5.0, "kg", 100.0, False),                                   # not a length
])
def test_the_millimetre_hint_on_each_side_of_its_thresholds(value, unit, high, hinted):
    from hammerstudy.models.validation import unit_hint

    assert bool(unit_hint("tool.x", value, unit, high)) is hinted
