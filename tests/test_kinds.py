"""Every study kind keeps one contract (``hammerstudy.kinds``), checked here for each
registered kind, the way scikit-learn's ``parametrize_with_checks`` holds every
estimator to its own:

* its declaration: an option ``conf/study/<name>.yaml`` of its name, keys that are
  ``study.*`` keys, fields that a study file may have;
* bad input is one line and exit code 2 before any row runs, with nothing stored;
* an interrupt (Ctrl-C while it stores its rows) is the one "interrupted" line and
  exit code 130, and running the same command again resumes: it runs only the rows
  that are not stored yet, and writes the report;
* the report names its inputs: the study id and the study file it ran;
* every Sobol' estimator (``study.estimator``) finds Ishigami's indices.

A new kind is held to this the day it is registered: give it a tiny study below
(:data:`TINY`) and a bad input (:data:`BAD`).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
import yaml
from conftest import ROOT, run_main

from hammerstudy.kinds import kind_names, registered
from hammerstudy.kinds.base import COMMON_KEYS, StudyKind, study_file_fields
from hammerstudy.study.settings import StudySettings
from hammerstudy.study.store import SUCCESS_STATUSES, RunStore

KINDS = kind_names()

#: Short fixed windows: a row costs a few tens of milliseconds.
_WINDOW = "overrides: [sim.steady=window, sim.duration_s=0.3, sim.measure_s=0.1]\n"
_TWO_FACTORS = ("factors:\n"
                "  tool.mass_striker_kg: [0.19, 0.21]\n"
                "  tool.orifice_diameter_m: {relative: [0.9, 1.1]}\n")
_DESIGN = "description: conformance design\noutputs: [handle_acc_hw_rms_m_s2]\n" + _WINDOW
#: kind -> (study file, extra overrides): a study of a few rows in a few batches.
TINY = {
    "grid": (_DESIGN + _TWO_FACTORS, ["study.levels=3"]),
    "sobol": (_DESIGN + _TWO_FACTORS, ["study.n=4"]),
    "morris": (_DESIGN + _TWO_FACTORS, ["study.trajectories=3", "study.levels=4"]),
    "optimize": ("description: conformance search\n" + _WINDOW +
                 "objectives:\n"
                 "  - {metric: handle_acc_hw_rms_m_s2, direction: minimize}\n"
                 "  - {metric: blow_energy_j, direction: maximize}\n"
                 "search: {sampler: random, trials: 6, batch: 2, seed: 1}\n" + _TWO_FACTORS,
                 []),
    "calibrate": ("description: conformance fit\n" + _WINDOW +
                  "targets: targets.csv\n"
                  "search: {sampler: random, trials: 3, batch: 1, polish: 1, seed: 0}\n"
                  "factors:\n  tool.mass_striker_kg: [0.19, 0.21]\n", []),
    "uncertainty": ("description: conformance tolerances\noutputs: [handle_acc_hw_rms_m_s2]\n"
                    + _WINDOW + "factors:\n"
                    "  tool.mass_striker_kg: {distribution: normal, relative: true, "
                    "sd: 0.02}\n", ["study.n=8"]),
    "compare": ("description: conformance comparison\noutputs: [handle_acc_hw_rms_m_s2]\n"
                + _WINDOW + "variants:\n  light: [tool.mass_bit_kg=0.3]\n"
                "  heavy: [tool.mass_bit_kg=0.4]\nfactors:\n"
                "  tool.mass_striker_kg: {distribution: normal, relative: true, "
                "sd: 0.02}\n", ["study.n=4"]),
}
_TARGETS = ("group,case,overrides,metric,value,weight,reference\n"
            "fit,nominal,,handle_acc_hw_rms_m_s2,5.0,1.0,\n")
#: kind -> (what to change in its tiny study: extra overrides, or a study file text),
#: and what its one line must name: a check of the kind's own.
BAD = {
    "grid": ({"overrides": ["study.levels=3"],
              "factors": "factors:\n  tool.orifice_count: [1, 8]\n"},
             ("tool.orifice_count", "study.levels")),
    "sobol": ({"overrides": ["study.n=6"]}, ("study.n", "power of two")),
    "morris": ({"overrides": ["study.levels=4"],
                "factors": "factors:\n  tool.orifice_count: [1, 8]\n"},
               ("tool.orifice_count", "study.levels")),
    "optimize": ({"file": "description: no objectives\n" + _TWO_FACTORS},
                 ("objectives",)),
    "calibrate": ({"file": "description: a fit\ntargets: targets.csv\nfit_groups: [lab]\n"
                           "factors:\n  tool.mass_striker_kg: [0.19, 0.21]\n"},
                  ("fit_groups", "'lab'")),
    "uncertainty": ({"overrides": ["study.n=6"]}, ("study.n", "power of two")),
    # a variant that sets what a factor draws in every row: it would be overwritten
    "compare": ({"factors": "factors:\n  tool.mass_bit_kg: {distribution: normal, "
                            "relative: true, sd: 0.02}\n"},
                ("variants.light", "factors.tool.mass_bit_kg")),
}


def _command(kind: str, study: Path, store: Path, extra=()) -> list[str]:
    return [f"study={kind}", f"study.design={study}", "study.name=conformance",
            f"study.store_dir={store}", "study.progress=false", "study.n_jobs=1",
            f"hydra.run.dir={store.parent / 'run'}", *extra]


def _write_study(tmp: Path, text: str) -> Path:
    (tmp / "targets.csv").write_text(_TARGETS)
    path = tmp / "conformance.yaml"
    path.write_text(text)
    return path


# ------------------------------------------------------------------ the declaration
def test_every_kind_has_a_conformance_study_and_a_bad_input():
    assert set(TINY) == set(KINDS) == set(BAD)


@pytest.mark.parametrize("kind", registered(), ids=KINDS)
def test_the_declaration(kind: StudyKind):
    """An option of its name in ``conf/study`` (Hydra's ``study=<name>``), keys that
    are ``study.*`` keys and not the common ones again, fields a study file may
    have, and the three steps."""
    option = ROOT / "conf" / "study" / f"{kind.name}.yaml"
    assert option.is_file(), f"no option {option} for study={kind.name}"
    assert yaml.safe_load(option.read_text())["kind"] == kind.name
    declared = {f.name for f in dataclasses.fields(StudySettings)}
    assert set(kind.keys) <= declared and not set(kind.keys) & set(COMMON_KEYS), kind.keys
    assert set(kind.fields) <= set(study_file_fields()), kind.fields
    assert kind.summary and kind.name.isidentifier()
    assert type(kind).plan is not StudyKind.plan and type(kind).run is not StudyKind.run
    assert type(kind).report is not StudyKind.report


def test_every_study_option_is_a_kind_or_a_job_of_the_app():
    from hammerstudy.app.build import APP_JOBS

    options = {p.stem: yaml.safe_load(p.read_text()).get("kind")
               for p in (ROOT / "conf" / "study").glob("[!_]*.yaml")}
    assert all(kind in (*KINDS, *APP_JOBS) for kind in options.values()), options
    assert set(KINDS) <= set(options.values())


# ------------------------------------------------------------------ bad input
@pytest.mark.slow
@pytest.mark.parametrize("kind", KINDS)
def test_bad_input_is_one_line_and_exit_2_with_nothing_stored(tmp_path, kind):
    text, extra = TINY[kind]
    change, needles = BAD[kind]
    if "file" in change:
        text = change["file"]
    if "factors" in change:
        text = text[:text.index("factors:")] + change["factors"]
    store = tmp_path / "store"
    study = _write_study(tmp_path, text)
    bad = change.get("overrides", [])
    kept = [o for o in extra if o.partition("=")[0] not in {b.partition("=")[0] for b in bad}]
    done = run_main("hammerstudy", _command(kind, study, store, [*kept, *bad]))
    assert done.returncode == 2, done.stdout + done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("hammerstudy: error: "), done.stderr
    for needle in needles:
        assert needle in lines[0], lines[0]
    assert not list(tmp_path.rglob("*.parquet")), "a refused study left a row file behind"


# ------------------------------------------------------------------ interrupt and resume
def _stored_ok(root: Path) -> set[str]:
    store = RunStore(root)
    if not store.files():
        return set()
    frame = store.read()
    return set(frame.loc[frame["status"].isin(SUCCESS_STATUSES), "run_id"])


@pytest.mark.slow
@pytest.mark.parametrize("kind", KINDS)
def test_an_interrupt_is_one_line_and_a_resume_runs_only_the_missing_rows(
        tmp_path, monkeypatch, kind):
    """Ctrl-C while the rows are stored (raised after the second part is written, as
    the signal handler raises it in the main thread): one line, exit 130, what
    finished stored. The same command again runs no row that is stored, ends with exit
    code 0, and writes the report, which names the study and its study file."""
    from hammerstudy.study.session import StudySession

    text, extra = TINY[kind]
    store = tmp_path / "store"
    study = _write_study(tmp_path, text)
    command = _command(kind, study, store, extra)
    write = StudySession.write
    calls = []

    def interrupted_write(self, records):
        write(self, records)
        calls.append(len(records))
        if len(calls) == 2:
            raise KeyboardInterrupt

    with monkeypatch.context() as patch:
        patch.setattr(StudySession, "write", interrupted_write)
        done = run_main("hammerstudy", command)
    assert done.returncode == 130, done.stdout + done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, done.stderr
    assert lines[0].startswith("hammerstudy: interrupted (Ctrl-C): "), lines[0]
    assert lines[0].endswith("; run the same command to resume"), lines[0]
    root = store / "conformance"
    stored = _stored_ok(root)
    assert stored and len(calls) == 2

    written: list[dict] = []

    def spied_write(self, records):
        written.extend(records)
        write(self, records)

    with monkeypatch.context() as patch:
        patch.setattr(StudySession, "write", spied_write)
        resumed = run_main("hammerstudy", command)
    assert resumed.returncode == 0, resumed.stdout + resumed.stderr
    again = {r["run_id"] for r in written} & stored
    assert not again, f"the resume ran {len(again)} stored rows again"
    assert {r["run_id"] for r in written}, "the resume ran nothing: was the study complete?"
    report = root / "report.md"
    assert report.is_file(), resumed.stdout
    body = report.read_text()
    assert "conformance" in body, "the report does not name its study"
    assert str(study) in body or study.name in body, "the report does not name its study file"


# ------------------------------------------------------------------ Sobol' estimators
@pytest.mark.parametrize("name", sorted(__import__(
    "hammerstudy.study.sobol_estimators", fromlist=["ESTIMATORS"]).ESTIMATORS))
def test_every_sobol_estimator_finds_the_ishigami_indices(name):
    """Every ``study.estimator`` recovers the closed-form indices of Ishigami's function
    (Ishigami & Homma 1990; ``ISHIGAMI_ANALYTIC``) within 0.05 from its base samples
    (Jansen's 1024, the expansion's 128: it needs far fewer), each inside its own
    confidence interval widened by that tolerance, and gives a convergence curve that
    ends at its estimate."""
    import numpy as np

    from hammerstudy.study.design import Factor
    from hammerstudy.study.sensitivity import ISHIGAMI_ANALYTIC, ISHIGAMI_BOUNDS, ishigami
    from hammerstudy.study.sobol_estimators import ESTIMATORS

    estimator = ESTIMATORS[name]
    factors = [Factor(f"x{i}", *ISHIGAMI_BOUNDS) for i in (1, 2, 3)]
    n = {"pce": 128}.get(name, 1024)
    problem, samples, rows = estimator.sample(factors, n, 7, second_order=False)
    y = ishigami(np.array([[r["x1"], r["x2"], r["x3"]] for r in rows]))
    indices = estimator.analyze(problem, {"y": y}, second_order=False, num_resamples=200,
                                conf_level=0.95, seed=0, impute=None, samples=samples)["y"]
    for i, factor in enumerate(("x1", "x2", "x3")):
        for what in ("S1", "ST"):
            value = float(indices.table.loc[factor, what])
            exact = ISHIGAMI_ANALYTIC[what][i]
            assert value == pytest.approx(exact, abs=0.05), (what, factor)
            assert abs(value - exact) <= indices.table.loc[factor, f"{what}_conf"] + 0.05
    curve = estimator.convergence(problem, y, [n // 4, n], seed=0, second_order=False,
                                  samples=samples)
    last = curve[curve["n"] == n].set_index("factor")
    assert last["ST"].to_dict() == pytest.approx(indices.table["ST"].to_dict(), abs=0.02)


def test_the_inputs_section_names_what_ran_and_never_a_password(tmp_path):
    """The section every study report ends with: kind, id, store, study file, the kind's
    own settings, the overrides of every row, and a command that runs it again; an
    Optuna storage URL's password is written as ***."""
    from hammerstudy.report.inputs import INPUTS_HEADING, append_inputs

    report = tmp_path / "report.md"
    report.write_text("# A search\n\nbody\n")
    append_inputs(report, kind="optimize", study_id="s1", store=tmp_path / "studies" / "s1",
                  study_file="studies/x.yaml", design="x", description="what for",
                  settings={"trials": 8, "optuna_storage": "postgresql://ham:s3cret@db/ham"},
                  base_overrides=("sim.rtol=1e-7", "hav=iso10068_4dof"),
                  command_overrides=("hav=iso10068_4dof",))
    text = report.read_text()
    assert text.startswith("# A search\n\nbody\n") and text.count(INPUTS_HEADING) == 1
    assert "s3cret" not in text and "postgresql://ham:***@db/ham" in text
    for needle in ("`study=optimize`", "`s1`", "`studies/x.yaml` (what for)", "study.trials=8",
                   "`sim.rtol=1e-7 hav=iso10068_4dof`", "study.design=x",
                   "study.name=s1"):
        assert needle in text, needle
    command = text.rsplit("`python -m hammerstudy", 1)[1]
    assert "sim.rtol" not in command  # the study file's overrides come from the file
