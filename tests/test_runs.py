"""The run browser and MLflow export: ``python -m hammerstudy.app.runs``."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import pandas as pd
import pytest
from conftest import run_main

from hammerstudy import results
from hammerstudy.study.store import RunStore, record_failure, record_from_result

PREFIX = "hammerstudy runs: error: "
STUDY = "grid-short-0123abcd"
SHORT = ["sim.steady=window", "sim.duration_s=0.3", "sim.measure_s=0.1"]
GROUPS = {"hav": "iso10068_4dof", "glove": "none", "tool": "bosch_11313evs"}
CONFIG = {
    "tool": {"speed_bpm": 1830.0, "orifice_count": 4, "choked_flow": False, "source": "T3.4"},
    "hav": {"kind": "serial_chain", "push_n": 75.0, "masses_kg": [0.019, 0.0947]},
    "glove": {"kind": "none"},
    "sim": {"method": "dopri5", "duration_s": 0.5},
}


def fake_result(speed: float, run_id: str, regime: str = "working"):
    """A result as the store sees one (see tests/test_store.py), with a chosen run id."""
    config = json.loads(json.dumps(CONFIG))
    config["tool"]["speed_bpm"] = speed
    return SimpleNamespace(
        metrics={"handle_acc_hw_rms_m_s2": speed / 250.0, "p_uc_max_pa": 5e5 + speed},
        regime=regime, orbit="periodic", wall_time_s=0.25, stats={"accepted_steps": 1000.0},
        info={"config": config, "config_hash": run_id},
    )


def cli_process(cwd: Path, *args: str, env: dict | None = None) -> subprocess.CompletedProcess:
    """``python -m hammerstudy.app.runs ARGS`` in a child process, as a user runs it."""
    return subprocess.run([sys.executable, "-m", "hammerstudy.app.runs", *args], cwd=cwd,
                          capture_output=True, text=True, encoding="utf-8", timeout=300,
                          env={**os.environ, **(env or {})})


def cli(cwd: Path, *args: str, env: dict | None = None) -> subprocess.CompletedProcess:
    """The same command through ``main(argv)`` in this process (a child costs about 1.3 s
    of imports). ``export`` and a changed environment still get their own process: the
    export sets MLflow's environment variables for the process it runs in."""
    if env or "export" in args:
        return cli_process(cwd, *args, env=env)
    return run_main("hammerstudy.app.runs", args, cwd=cwd)


def assert_one_line_error(done: subprocess.CompletedProcess, *needles: str) -> str:
    assert done.returncode == 2, done.stdout + done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, done.stderr
    assert lines[0].startswith(PREFIX), lines[0]
    assert "Traceback" not in done.stderr
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]


@pytest.fixture(scope="module")
def tree(tmp_path_factory):
    """A working directory with outputs/: a study store (fake results, made first) and
    two single-run stores of real short simulations (the first with a run.rrd)."""
    import hammerstudy as hs

    cwd = tmp_path_factory.mktemp("browse")
    out = cwd / "outputs"
    study = RunStore(out / "studies" / STUDY)
    rows = [record_from_result(fake_result(1500.0 + 300 * i, f"abcdef{i:010x}"), study_id=STUDY,
                               sample_index=i, group_choices=GROUPS,
                               overrides=[f"tool.speed_bpm={1500 + 300 * i}"])
            for i in range(3)]
    failed_config = json.loads(json.dumps(CONFIG))
    failed_config["tool"]["speed_bpm"] = 9000.0
    rows.append(record_failure(failed_config, study_id=STUDY, sample_index=3,
                               error=RuntimeError("state diverged at t = 0.1 s"),
                               kind="diverged", group_choices=GROUPS))
    study.write_part(rows[:2])
    study.write_part(rows[2:])

    singles = []
    for stamp, extra in (("10-00-00", []), ("10-05-00", ["tool.speed_bpm=2000"])):
        res = hs.simulate(SHORT + extra)
        directory = out / "runs" / "2026-12-15" / stamp
        store = RunStore(directory)
        store.write_part([record_from_result(
            res, study_id="single", sample_index=0, overrides=SHORT + extra,
            group_choices={"hav": "adewusi_6dof_p75", "glove": "none", "solver": "dopri5"})])
        store.collect()
        singles.append(directory)
    (singles[0] / "run.rrd").write_bytes(b"not a real recording")
    return SimpleNamespace(cwd=cwd, out=out, study=study.root, singles=singles,
                           frames={p: results.load(p) for p in [study.root, *singles]})


def run_id_of(tree, path) -> str:
    return str(tree.frames[path]["run_id"].iloc[0])


# --------------------------------------------------------------------------- list


def test_list_every_store_one_line_oldest_first(tree):
    done = cli_process(tree.cwd, "list")
    assert done.returncode == 0, done.stderr
    assert done.stderr == ""
    lines = done.stdout.strip().splitlines()
    header, body, total = lines[0], lines[1:-1], lines[-1]
    assert header.split()[:7] == ["kind", "date", "(UTC)", "rows", "ok", "weak-regime", "failed"]
    assert len(body) == 3
    # the study was made first: oldest first, although its path sorts last
    assert body[0].split()[0] == "study" and STUDY in body[0]
    assert [line.split()[0] for line in body[1:]] == ["single", "single"]
    assert body[1].endswith("outputs/runs/2026-12-15/10-00-00")
    assert body[2].endswith("outputs/runs/2026-12-15/10-05-00")
    study_cells = body[0].split()
    assert study_cells[3:7] == ["4", "3", "0", "1"]  # rows, ok, weak-regime, failed
    assert "working 3" in body[0] and "periodic 3" in body[0]
    revision = results.load_provenance(tree.study)["git_revision"]
    assert (revision[:7] if len(revision) == 40 else revision) in body[0]
    assert total == "3 stores, 6 runs under outputs/"
    # aligned columns: the path column starts at the same place on every line
    starts = {line.index("outputs/") for line in body}
    assert len(starts) == 1


def test_list_an_empty_directory_says_so(tmp_path):
    (tmp_path / "outputs").mkdir()
    done = cli(tmp_path, "list")
    assert done.returncode == 0
    assert done.stdout.strip() == "no run stores under outputs/"


def test_list_reports_an_unreadable_store_and_lists_the_others(tree, tmp_path):
    (tmp_path / "outputs" / "studies").mkdir(parents=True)
    os.symlink(tree.study, tmp_path / "outputs" / "studies" / STUDY)
    foreign = tmp_path / "outputs" / "studies" / "foreign"
    foreign.mkdir()
    pd.DataFrame({"a": [1]}).to_parquet(foreign / "results.parquet")
    done = cli(tmp_path, "list")
    assert STUDY in done.stdout
    assert_one_line_error(done, "foreign/results.parquet", "without hammerstudy run-store")


# --------------------------------------------------------------------------- show


def test_show_run_by_full_id(tree):
    directory = tree.singles[0]
    row = tree.frames[directory].iloc[0]
    done = cli(tree.cwd, "show", row["run_id"])
    assert done.returncode == 0, done.stderr
    text = done.stdout
    lines = text.splitlines()
    assert lines[0].split() == ["run", row["run_id"]]
    assert f"status     {row['status']}" in text
    assert f"regime     {row['regime']}" in text
    assert f"orbit      {row['orbit']}" in text
    assert "outputs/runs/2026-12-15/10-00-00/run.rrd" in text
    # config by group, with the declared units
    assert "  tool" in lines and "  hav (adewusi_6dof_p75)" in lines
    assert "  sim (dopri5)" in lines
    speed = next(line for line in lines if line.split()[:1] == ["speed_bpm"])
    assert speed.split() == ["speed_bpm", "1830", "[bpm]"]
    inertia = next(line for line in lines if line.split()[:1] == ["upper_arm_inertia_kg_m2"])
    assert inertia.split() == ["upper_arm_inertia_kg_m2", "0.0061", "[kg", "m^2]"]
    # metrics with their catalogue label and unit
    metric = next(line for line in lines if line.strip().startswith("handle a_hw"))
    assert "[m/s²]" in metric and "handle_acc_hw_rms_m_s2" in metric
    value = float(metric.split()[2])
    assert value == pytest.approx(row["handle_acc_hw_rms_m_s2"], rel=1e-5)
    # provenance
    prov = results.load_provenance(directory)
    assert f"version              {prov['version']}" in text
    assert f"git revision         {prov['git_revision']}" in text
    assert "uncommitted changes" in text and "created at" in text
    # no raw Python reprs
    for raw in ("nan", "None", "<NA>", "np.float64", "Timestamp("):
        assert raw not in text.split(), raw


def test_show_by_prefix_finds_the_same_run(tree):
    run_id = run_id_of(tree, tree.singles[1])
    full = cli(tree.cwd, "show", run_id)
    short = cli(tree.cwd, "show", run_id[:6])
    assert short.returncode == 0, short.stderr
    assert short.stdout == full.stdout
    assert "speed_bpm" in short.stdout and "2000" in short.stdout


def test_show_a_single_run_directory(tree):
    directory = tree.singles[0]
    done = cli(tree.cwd, "show", str(directory.relative_to(tree.cwd)))
    assert done.returncode == 0, done.stderr
    assert done.stdout == cli(tree.cwd, "show", run_id_of(tree, directory)).stdout


def test_show_a_failed_run(tree):
    frame = tree.frames[tree.study]
    done = cli(tree.cwd, "show", str(frame.loc[frame["status"] == "failed", "run_id"].iloc[0]))
    assert done.returncode == 0, done.stderr
    assert "state diverged at t = 0.1 s" in done.stdout
    assert "error kind  diverged" in done.stdout
    assert "(none: the run failed)" in done.stdout


def test_show_ambiguous_prefix_names_the_candidates(tree):
    done = cli(tree.cwd, "show", "abcdef")
    line = assert_one_line_error(done, "ambiguous", "abcdef0000000000", "abcdef0000000001",
                                 "abcdef0000000002")
    assert f"outputs/studies/{STUDY} #0" in line
    assert done.stdout == ""


def test_show_unknown_id(tree):
    assert_one_line_error(cli(tree.cwd, "show", "0123456789"), "no run with id '0123456789'")


def test_show_a_too_short_prefix_or_a_name(tree):
    assert_one_line_error(cli(tree.cwd, "show", "abcde"), "at least 6 hex digits")
    assert_one_line_error(cli(tree.cwd, "show", "not-a-run"), "neither a store directory")


def test_show_a_study_directory_summarises_it(tree):
    done = cli(tree.cwd, "show", f"outputs/studies/{STUDY}")
    assert done.returncode == 0, done.stderr
    text = done.stdout
    lines = text.splitlines()
    assert f"study     {STUDY}" in text
    assert "rows      4: ok 3, weak-regime 0, failed 1" in text
    assert "errors    diverged 1" in text
    varying = lines[lines.index("config that varies (1)") + 2].split()
    assert varying == ["tool.speed_bpm", "1500", "..", "9000", "[bpm]", "4", "values"]
    assert any(line.split()[:2] == ["push_n", "75"] and "[N]" in line for line in lines)
    metric = next(line for line in lines if line.strip().startswith("handle a_hw")).split()
    # min, median, max over the three successful rows (speeds 1500, 1800, 2100)
    assert metric[2:5] == ["6", "7.2", "8.4"] and "[m/s²]" in metric


# --------------------------------------------------------------------------- diff


def test_diff_two_runs(tree):
    a_dir, b_dir = tree.singles
    a, b = tree.frames[a_dir].iloc[0], tree.frames[b_dir].iloc[0]
    done = cli(tree.cwd, "diff", a["run_id"][:8], str(b_dir.relative_to(tree.cwd)))
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    start = lines.index("config: 1 value differs")
    assert lines[start + 2].split() == ["tool.speed_bpm", "1830", "2000", "[bpm]"]
    metrics = lines[lines.index("metrics: B against A") + 2:]
    # the change is the number before the last "%" (a label may hold one: "10 % blanching")
    changes = [float(cells[len(cells) - 2 - cells[::-1].index("%")])
               for cells in map(str.split, metrics) if "%" in cells]
    assert len(changes) > 10
    assert changes == sorted(changes, key=abs, reverse=True)
    hw = next(line for line in metrics if line.strip().startswith("handle a_hw"))
    expected = (b["handle_acc_hw_rms_m_s2"] - a["handle_acc_hw_rms_m_s2"]) / abs(
        a["handle_acc_hw_rms_m_s2"]) * 100
    assert f"{expected:+.3g} %" in hw and "[m/s²]" in hw


def test_diff_refuses_a_store_of_many_runs(tree):
    done = cli(tree.cwd, "diff", f"outputs/studies/{STUDY}", run_id_of(tree, tree.singles[0]))
    assert_one_line_error(done, "holds 4 runs", "give a run id")


# --------------------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["list", "nowhere"], "nowhere: no such directory"),
        (["show", "outputs/nowhere/x"], "no such store directory"),
        (["diff", "abcdef0000000000"], "required: B"),
        (["bogus"], "invalid choice"),
        (["export", "outputs"], "required: --mlflow"),
        (["export", "--mlflow", "http://127.0.0.1:5000", "outputs"], "unsupported tracking URI"),
        (["export", "--mlflow", "sqlite:///no/such/dir/m.db", "outputs"], "does not exist"),
        (["export", "--mlflow", "sqlite://", "outputs"], "sqlite:///"),
        (["export", "--mlflow", "file://elsewhere/mlruns", "outputs"], "must be local"),
        (["export", "--mlflow", "sqlite:///m.db", "nowhere"], "nowhere: no such directory"),
        (["export", "--mlflow", "mlflow.db", "outputs"], "write sqlite:///mlflow.db"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(tree, args, needle):
    assert_one_line_error(cli(tree.cwd, *args), needle)


@pytest.mark.slow
def test_unreadable_and_foreign_parquet(tmp_path):
    garbage = tmp_path / "outputs" / "studies" / "garbage"
    garbage.mkdir(parents=True)
    (garbage / "results.parquet").write_text("not parquet")
    foreign = tmp_path / "outputs" / "studies" / "foreign"
    foreign.mkdir()
    pd.DataFrame({"a": [1.0]}).to_parquet(foreign / "results.parquet")
    assert_one_line_error(cli(tmp_path, "show", "outputs/studies/garbage"),
                          "not a readable Parquet file")
    assert_one_line_error(cli(tmp_path, "show", "outputs/studies/foreign"),
                          "without hammerstudy run-store metadata")
    assert_one_line_error(cli(tmp_path, "show", "abcdef12"), "without hammerstudy run-store")
    assert_one_line_error(cli(tmp_path, "export", "--mlflow", "sqlite:///m.db", "outputs"),
                          "outputs/studies/foreign/results.parquet")
    assert not (tmp_path / "m.db").exists()


def test_no_outputs_directory_to_search(tmp_path):
    assert_one_line_error(cli(tmp_path, "show", "abcdef12"), "no outputs/ directory")


@pytest.mark.parametrize("command", [[], ["list"], ["show"], ["diff"], ["export"]])
def test_help(tmp_path, command):
    done = (cli_process if not command else cli)(tmp_path, *command, "--help")
    assert done.returncode == 0
    assert done.stdout.startswith("usage: python -m hammerstudy.app.runs")


def test_export_without_mlflow_says_how_to_install(tree):
    code = ("import sys; sys.modules['mlflow'] = None\n"
            "from hammerstudy.app.runs import main\n"
            "raise SystemExit(main(['export', '--mlflow', 'sqlite:///m.db', 'outputs']))")
    done = subprocess.run([sys.executable, "-c", code], cwd=tree.cwd, capture_output=True,
                          text=True, timeout=120)
    line = assert_one_line_error(done)
    assert line == PREFIX + "install the mlflow extra: pip install -e '.[mlflow]'"
    assert not (tree.cwd / "m.db").exists()


@pytest.mark.slow
def test_browsing_does_not_import_mlflow_and_the_report_layer_no_hydra():
    code = ("import sys, hammerstudy.app.runs, hammerstudy.report.runs\n"
            "print(' '.join(m for m in ('mlflow', 'hydra', 'omegaconf') if m in sys.modules))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120, check=True)
    assert done.stdout.strip() == ""


# --------------------------------------------------------------------------- MLflow


def test_param_keys_map_back_to_columns(tree):
    from hammerstudy.app.runs import column_of_param, param_key

    columns = results.config_columns(tree.frames[tree.singles[0]])
    columns += results.config_columns(tree.frames[tree.study])
    assert "cfg.hav.masses_kg[1]" in columns
    assert param_key("cfg.hav.masses_kg[1]") == "hav.masses_kg.1"
    assert param_key("cfg.tool.speed_bpm") == "tool.speed_bpm"
    for column in columns:
        key = param_key(column)
        assert "[" not in key and "]" not in key
        assert column_of_param(key) == column


def _search(uri: str, experiment: str) -> pd.DataFrame:
    import warnings

    import mlflow

    mlflow.set_tracking_uri(uri)
    try:
        with warnings.catch_warnings():  # SQLAlchemy deprecations inside MLflow's store
            warnings.simplefilter("ignore", DeprecationWarning)
            return mlflow.search_runs(experiment_names=[experiment])
    finally:
        mlflow.set_tracking_uri(None)


def _expected_param(value) -> str | None:
    if value is None or value is pd.NA or (isinstance(value, float) and math.isnan(value)):
        return None
    if isinstance(value, bool) or type(value).__name__ == "bool_":
        return "true" if value else "false"
    if isinstance(value, int | float):
        return repr(float(value))
    return str(value)


def _check_exported(frame: pd.DataFrame, runs: pd.DataFrame, store_dir: Path) -> None:
    """Every store row is one MLflow run with its params, metrics and tags."""
    from hammerstudy.app.runs import EXPORT_KEY_TAG, param_key

    assert len(runs) == len(frame)
    prov = results.load_provenance(store_dir)
    by_key = runs.set_index(f"tags.{EXPORT_KEY_TAG}")
    assert by_key.index.is_unique
    for _, row in frame.iterrows():
        run = by_key.loc[f"{row['study_id']}/{row['sample_index']}/{row['run_id']}"]
        for column in results.config_columns(frame):
            expected = _expected_param(row[column])
            got = run.get(f"params.{param_key(column)}")
            if expected is None:
                assert got is None or pd.isna(got)
            else:
                assert got == expected, column
                if isinstance(row[column], float):
                    assert float(got) == row[column]
        for name in results.metric_columns(frame):
            if pd.notna(row[name]) and math.isfinite(row[name]):
                assert run[f"metrics.{name}"] == pytest.approx(row[name], rel=1e-12), name
            else:
                assert f"metrics.{name}" not in run or pd.isna(run[f"metrics.{name}"])
        assert run["tags.status"] == row["status"]
        assert run["tags.study_id"] == row["study_id"]
        assert run["tags.run_id"] == row["run_id"]
        assert run["tags.sample_index"] == str(row["sample_index"])
        assert run["tags.git_revision"] == prov["git_revision"]
        assert run["tags.version"] == prov["version"]
        if row["status"] == "failed":
            assert run["status"] == "FAILED"
            assert run["tags.error"] == row["error"]
            assert run["tags.error_kind"] == row["error_kind"]
        else:
            assert run["status"] == "FINISHED"
            assert run["tags.regime"] == row["regime"]
            assert run["tags.orbit"] == row["orbit"]
            assert "tags.error" not in run or pd.isna(run["tags.error"])


@pytest.mark.slow
def test_export_to_sqlite_and_again(tree, tmp_path):
    uri = f"sqlite:///{tmp_path}/mlflow.db"
    done = cli(tree.cwd, "export", "--mlflow", uri, "outputs")
    assert done.returncode == 0, done.stderr
    assert done.stderr == ""  # no MLflow log lines, warnings or deprecation notes
    assert f"experiment '{STUDY}': 4 new, 0 updated, 0 already there" in done.stdout
    assert "experiment 'single': 2 new, 0 updated, 0 already there" in done.stdout

    _check_exported(tree.frames[tree.study], _search(uri, STUDY), tree.study)
    singles = _search(uri, "single")
    for directory in tree.singles:
        run_id = run_id_of(tree, directory)
        _check_exported(tree.frames[directory], singles[singles["tags.run_id"] == run_id],
                        directory)
    # the recording beside the first single run is an artifact; artifacts go beside the db
    from mlflow.tracking import MlflowClient

    client = MlflowClient(tracking_uri=uri)
    with_rrd = singles[singles["tags.run_id"] == run_id_of(tree, tree.singles[0])]
    artifacts = [a.path for a in client.list_artifacts(with_rrd["run_id"].iloc[0])]
    assert artifacts == ["run.rrd"]
    assert (tmp_path / "mlartifacts").is_dir()
    assert not (tree.cwd / "mlruns").exists() and not (tree.cwd / "mlartifacts").exists()
    without = singles[singles["tags.run_id"] == run_id_of(tree, tree.singles[1])]
    assert [a.path for a in client.list_artifacts(without["run_id"].iloc[0])] == []

    again = cli(tree.cwd, "export", "--mlflow", uri, "outputs")
    assert again.returncode == 0, again.stderr
    assert f"experiment '{STUDY}': 0 new, 0 updated, 4 already there" in again.stdout
    assert len(_search(uri, STUDY)) == 4 and len(_search(uri, "single")) == 2


@pytest.mark.slow
def test_export_to_a_file_uri_with_a_named_experiment(tree, tmp_path, monkeypatch):
    uri = (tmp_path / "mlruns").as_uri()
    done = cli(tree.cwd, "export", "--mlflow", uri, "--experiment", "browse",
               f"outputs/studies/{STUDY}")
    assert done.returncode == 0, done.stderr
    assert done.stderr == ""
    assert "experiment 'browse': 4 new" in done.stdout
    monkeypatch.setenv("MLFLOW_ALLOW_FILE_STORE", "true")
    _check_exported(tree.frames[tree.study], _search(uri, "browse"), tree.study)
    # a bare path is a file: URI; exporting again adds nothing
    again = cli(tree.cwd, "export", "--mlflow", str(tmp_path / "mlruns"), "--experiment",
                "browse", f"outputs/studies/{STUDY}")
    assert again.returncode == 0, again.stderr
    assert "experiment 'browse': 0 new, 0 updated, 4 already there" in again.stdout
    assert len(_search(uri, "browse")) == 4


@pytest.mark.slow
def test_export_replaces_a_failure_that_was_rerun(tmp_path, monkeypatch):
    monkeypatch.setenv("MLFLOW_ALLOW_FILE_STORE", "true")  # for reading back here
    store = RunStore(tmp_path / "outputs" / "studies" / "retry")
    store.write_part([record_failure(CONFIG, study_id="retry", sample_index=0,
                                     error="TimeoutError: over 60 s", kind="timeout",
                                     run_id_="0123456789abcdef")])
    uri = (tmp_path / "mlruns").as_uri()
    first = cli(tmp_path, "export", "--mlflow", uri, "outputs")
    assert "1 new, 0 updated, 0 already there" in first.stdout, first.stderr
    store.write_part([record_from_result(fake_result(1830.0, "0123456789abcdef"),
                                         study_id="retry", sample_index=0)])
    second = cli(tmp_path, "export", "--mlflow", uri, "outputs")
    assert "0 new, 1 updated, 0 already there" in second.stdout, second.stderr
    runs = _search(uri, "retry")
    assert len(runs) == 1
    assert runs["tags.status"].iloc[0] == "ok" and runs["status"].iloc[0] == "FINISHED"
    third = cli(tmp_path, "export", "--mlflow", uri, "outputs")
    assert "0 new, 0 updated, 1 already there" in third.stdout


@pytest.mark.slow
def test_export_shows_progress_when_asked(tree, tmp_path, monkeypatch, capsys):
    """At a terminal the export shows a bar over the rows (the CLI asks for it when
    stderr is a TTY); the rows exported are the same."""
    from hammerstudy.app.runs import export_to_mlflow, tracking_uri
    from hammerstudy.report.runs import open_store

    monkeypatch.setenv("MLFLOW_ALLOW_FILE_STORE", "true")
    uri = tracking_uri(str(tmp_path / "mlruns"))
    summary = export_to_mlflow(uri, [open_store(tree.study)], experiment="bar",
                               progress=True)
    err = capsys.readouterr().err
    assert "export to MLflow" in err and "4/4" in err
    assert summary.experiments["bar"]["new"] == 4


def test_a_comparison_rows_variant_is_a_tag_not_a_metric():
    """study=compare stores each row's variant name (text): it is not a metric (the
    MLflow export took it for one and ended in a traceback: 'could not convert string to
    float: bare hand'), and the export tags the run with it."""
    from hammerstudy.app.runs import _row_payload
    from hammerstudy.results import metric_columns

    row = pd.Series({"status": "ok", "study_id": "compare-glove_push-1", "run_id": "r1",
                     "sample_index": 3, "finished_at": None, "regime": "working",
                     "orbit": "periodic", "variant": "bare hand",
                     "handle_acc_hw_rms_m_s2": 7.4})
    frame = row.to_frame().T
    assert "variant" not in metric_columns(frame)
    assert "handle_acc_hw_rms_m_s2" in metric_columns(frame)
    store = SimpleNamespace(provenance={}, path=Path("."), kind="compare")
    columns = {"config": [], "metrics": metric_columns(frame), "groups": []}
    _, metrics, tags = _row_payload(store, row, columns)
    assert metrics == {"handle_acc_hw_rms_m_s2": 7.4}
    assert tags["variant"] == "bare hand"
