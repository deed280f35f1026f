"""The bad-input corpus: every wrong value at the command line (and in the run store)
ends with ONE line on stderr that names the field (or file) and what is allowed, and an
exit code != 0 — no traceback, no multi-line Hydra dump. ``--debug`` shows the full
traceback.

Each case is a subprocess (``python -m hammerstudy ...`` or
``python -m hammerstudy.app.collect DIR``); the cases selected for a session run
concurrently in one pool (a fixture), and each case is then checked by its own
parametrized test, so a failure names the case.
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
      "invalid_yaml.yaml", "YAML"),
    C("study-factor-bound-not-number",
      f"study=grid study.design={{tmp}}/bound_not_number.yaml {STUDY}",
      "tool.speed_bpm", "number"),
    C("study-design-unknown", f"study=sobol study.design=no_such_study {STUDY}",
      "study.design", "design_sensitivity"),
    C("study-impute-unknown", f"study=sobol study.impute=zero {STUDY}", "study.impute",
      "median"),
    C("study-grid-levels-one", f"study=grid study.levels=1 {STUDY}", "study.levels",
      ">= 2"),
    C("study-morris-trajectories-one", f"study=morris study.trajectories=1 {STUDY}",
      "study.trajectories", ">= 2"),
    # ------------------------------------------------------------------ run store
    C("collect-corrupt-results", "{tmp}/store_corrupt_results", "results.parquet",
      "parquet", module=COLLECT, run=False),
    C("collect-corrupt-part", "{tmp}/store_corrupt_part", "part-x.parquet", "parquet",
      module=COLLECT, run=False),
    C("collect-fake-magic-part", "{tmp}/store_fake_magic", "part-magic.parquet", "parquet",
      module=COLLECT, run=False),
    C("collect-empty-part", "{tmp}/store_empty_part", "part-empty.parquet", "parquet",
      module=COLLECT, run=False),
    C("collect-foreign-part", "{tmp}/store_foreign_part", "part-foreign.parquet",
      "hammerstudy", module=COLLECT, run=False),
    C("collect-foreign-results", "{tmp}/store_foreign_results", "results.parquet",
      "hammerstudy", module=COLLECT, run=False),
    C("collect-not-a-directory", "{tmp}/no_such_dir", "no_such_dir", "directory",
      module=COLLECT, run=False),
]
# fmt: on

IDS = [case.id for case in CORPUS]
assert len(set(IDS)) == len(IDS), "duplicate case ids"


# ------------------------------------------------------------------------ scratch data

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
}


def _foreign_parquet(path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    pd.DataFrame({"a": [1.0, 2.0], "b": ["x", "y"]}).to_parquet(path)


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
        futures = {c.id: pool.submit(_run, c.module, _argv(c, scratch)) for c in cases}
        return {cid: future.result() for cid, future in futures.items()}


def _check_one_line(done: subprocess.CompletedProcess, field: str, allowed: tuple[str, ...]):
    err = done.stderr.strip()
    detail = f"exit code {done.returncode}, stderr:\n{done.stderr}"
    assert done.returncode != 0, detail
    assert "Traceback" not in err, detail
    assert len(err.splitlines()) == 1, f"not one line: {detail}"
    assert field in err, f"field {field!r} not named: {detail}"
    assert any(a.lower() in err.lower() for a in allowed), (
        f"none of {allowed!r} (what is allowed) in the message: {detail}"
    )


@pytest.mark.parametrize("case", CORPUS, ids=IDS)
def test_bad_input_is_one_line_naming_the_field(case, corpus_results):
    _check_one_line(corpus_results[case.id], case.field, case.allowed)


def test_corpus_is_large_enough():
    assert len(CORPUS) >= 30


@pytest.mark.parametrize("speed", ["1000", "3000"])
def test_speed_outside_range_is_allowed_when_asked(speed, tmp_path):
    done = _run(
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
