"""The live dashboard in a real browser: headless Chromium (Debian's ``chromium``;
``.ci/run`` installs it when it is missing) driven by Playwright's Python API, the
dashboard in this process on a free port, a real study running beside it.

In order (the module's fixtures are shared): the page of a running study grows and
shows an ETA; once the study has ended its Sobol' table is ``sobol_indices.csv``;
clicking a row shows the run with the stored a_hw and its series simulated again; two
rows compared show the factor that differs; every page's screenshot has content; a
damaged part is a line on the page."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import ROOT, SHORT_DESIGN

from hammerstudy.report.runs import format_value

pytestmark = pytest.mark.slow

CHROMIUM = "/usr/bin/chromium"
#: The launch arguments of a headless Chromium that reaches nothing but this machine.
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                 "--no-first-run", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync"]
STUDY = "s"
ROWS = 32 * (2 + 2)  # N (k + 2)


def _wait(what: str, ready, timeout: float = 120.0, every: float = 0.25):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = ready()
        if value:
            return value
        time.sleep(every)
    raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}")


@pytest.fixture(scope="module")
def browser():
    if not os.path.exists(CHROMIUM):
        if os.environ.get("CI"):
            pytest.fail(f"{CHROMIUM} is missing: .ci/run installs Debian's chromium")
        pytest.skip(f"{CHROMIUM} is missing (apt-get install -y chromium)")
    sync_api = pytest.importorskip("playwright.sync_api")
    profile = tempfile.mkdtemp(prefix="hammerstudy-chromium-")
    with sync_api.sync_playwright() as p:
        context = p.chromium.launch_persistent_context(
            profile, executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS,
            viewport={"width": 1280, "height": 1000})
        yield context
        context.close()
    shutil.rmtree(profile, ignore_errors=True)


def _serve(root: Path):
    from hammerstudy.app.dashboard import make_server

    server = make_server(root, port=0)
    threading.Thread(target=server.serve_forever, kwargs={"poll_interval": 0.1},
                     daemon=True).start()
    return server, f"http://127.0.0.1:{server.server_address[1]}/"


@pytest.fixture(scope="module")
def live(tmp_path_factory):
    """A small Sobol' study (2 factors, N = 32: 128 rows, one worker, each row 0.1 s
    slower: about 40 s, four of the page's 10 s polls) started in the background, and
    the dashboard over its store directory."""
    base = tmp_path_factory.mktemp("live")
    design = base / "short_design.yaml"
    design.write_text(SHORT_DESIGN)
    stores = base / "studies"
    stores.mkdir()
    command = [sys.executable, "-m", "hammerstudy", "study=sobol", f"study.design={design}",
               "study.n=32", f"study.name={STUDY}", f"study.store_dir={stores}",
               "study.progress=false", "study.n_jobs=1", f"hydra.run.dir={base}/run"]
    env = dict(os.environ, HAMMERSTUDY_FAULTS="slow@*")
    log = open(base / "study.log", "w")  # noqa: SIM115 - closed at teardown
    process = subprocess.Popen(command, cwd=ROOT, env=env, stdout=log, stderr=subprocess.STDOUT)
    server, url = _serve(stores)
    yield type("Live", (), {"process": process, "root": stores, "store": stores / STUDY,
                            "url": url, "log": base / "study.log"})
    if process.poll() is None:
        process.kill()
        process.wait(timeout=30)
    log.close()
    server.shutdown()
    server.server_close()


def _stored(page) -> int:
    return int(page.get_attribute("#rows-count", "data-stored"))


def _not_blank(png: bytes) -> None:
    """The screenshot differs from the page background in a good share of its pixels and
    has more than a few colours: something was drawn."""
    import io

    from PIL import Image

    image = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).reshape(-1, 3)
    colours, counts = np.unique(image[::7], axis=0, return_counts=True)
    background = colours[counts.argmax()]  # the most common colour
    differs = np.any(image != background, axis=1).mean()
    colours = len(colours)
    assert differs > 0.03 and colours > 20, (differs, colours)


def test_a_running_study_page_grows_and_shows_its_eta(browser, live):
    parts = live.store / "parts"
    _wait("the study's first part", lambda: parts.is_dir() and any(parts.glob("part-*.parquet")),
          timeout=180)
    page = browser.new_page()
    page.goto(f"{live.url}#/study?store={STUDY}")
    page.wait_for_selector("#rows-count")
    first = _stored(page)
    assert first < ROWS, "the study ended before the page was read: make it longer"
    _wait("more rows on the page", lambda: _stored(page) > first, timeout=60)
    assert live.process.poll() is None or _stored(page) > first
    eta = _wait("the ETA", lambda: (page.text_content("#eta") or "").strip() not in ("", "—")
                and page.text_content("#eta"), timeout=60)
    assert "s" in eta  # "12 s", "1 min 5 s"
    assert page.get_attribute("[data-state]", "data-state") == "running"
    _not_blank(page.screenshot(full_page=True))
    page.close()


def test_after_the_study_its_sobol_table_is_sobol_indices_csv(browser, live):
    assert live.process.wait(timeout=600) == 0, live.log.read_text()[-2000:]
    csv = live.store / "sobol_indices.csv"
    assert csv.is_file()
    page = browser.new_page()
    page.goto(f"{live.url}#/study?store={STUDY}")
    page.wait_for_selector("[data-state=finished]", timeout=60_000)
    page.wait_for_selector("#sobol-table tr[data-metric]", state="attached", timeout=60_000)
    shown = pd.DataFrame(page.eval_on_selector_all(
        "#sobol-table tr[data-metric]",
        """rows => rows.map(r => ({metric: r.dataset.metric, factor: r.dataset.factor,
             S1: +r.dataset.s1, S1_conf: +r.dataset.s1Conf, ST: +r.dataset.st,
             ST_conf: +r.dataset.stConf}))"""))
    expected = pd.read_csv(csv)
    assert len(shown) == len(expected)
    merged = expected.merge(shown, on=["metric", "factor"], suffixes=("", "_page"))
    assert len(merged) == len(expected)
    for column in ("S1", "S1_conf", "ST", "ST_conf"):
        np.testing.assert_allclose(merged[f"{column}_page"], merged[column], rtol=1e-12,
                                   atol=0, err_msg=column)
    verdicts = page.eval_on_selector_all("#sobol-verdicts tr[data-metric]",
                                         "rows => rows.map(r => r.dataset.metric)")
    assert set(verdicts) == set(expected["metric"])
    page.close()


def test_clicking_a_run_shows_its_stored_a_hw_and_its_series(browser, live):
    from hammerstudy import results

    frame = results.load(live.store)
    page = browser.new_page()
    page.goto(f"{live.url}#/study?store={STUDY}")
    page.wait_for_selector("#rows-table tr[data-run]")
    run_id = page.get_attribute("#rows-table tr[data-run] >> nth=2", "data-run")
    page.click("#rows-table tr[data-run] >> nth=2")
    cell = page.wait_for_selector("#run-metrics tr[data-metric=handle_acc_hw_rms_m_s2]")
    stored = frame.loc[frame["run_id"] == run_id, "handle_acc_hw_rms_m_s2"].iloc[0]
    assert float(cell.get_attribute("data-value")) == stored
    assert cell.query_selector(".value").text_content() == format_value(stored)
    assert run_id in page.text_content("h1")
    config = page.text_content("#run-config")  # by group, with units
    assert "tool (" in config and "mass_striker_kg" in config and "[kg]" in config
    assert "object HTML" not in page.text_content("#page")
    page.wait_for_selector("#series .plot .main-svg", timeout=180_000)
    assert "the stored run" in page.text_content("#series")
    _not_blank(page.screenshot(full_page=True))
    page.close()


def test_two_runs_side_by_side_show_the_changed_factor(browser, live):
    page = browser.new_page()
    page.goto(f"{live.url}#/study?store={STUDY}")
    page.wait_for_selector("#rows-table tr[data-run]")
    page.click("#rows-table tr[data-run] >> nth=0 >> button")
    page.wait_for_selector("#rows-table tr[data-run] >> nth=1 >> button:text('B')")
    page.click("#rows-table tr[data-run] >> nth=1 >> button")
    page.wait_for_selector("#diff-config")
    keys = page.eval_on_selector_all("#diff-config tr[data-key]",
                                     "rows => rows.map(r => r.dataset.key)")
    assert set(keys) & {"tool.orifice_diameter_m", "tool.mass_striker_kg"}, keys
    assert "null" not in page.text_content("#page") and "object HTML" not in page.text_content(
        "#page")
    assert page.query_selector_all("#diff-metrics tr[data-metric]")
    _not_blank(page.screenshot(full_page=True))
    page.goto(live.url)
    page.wait_for_selector(f"tr[data-store={STUDY}]")
    _not_blank(page.screenshot(full_page=True))
    page.close()


def test_a_damaged_part_is_a_line_on_the_page(browser, live, tmp_path):
    root = tmp_path / "outputs"
    shutil.copytree(live.store, root / STUDY)
    damaged = root / STUDY / "parts" / "part-99990101T000000000000-1-deadbeef.parquet"
    damaged.parent.mkdir(exist_ok=True)
    damaged.write_bytes(b"PAR1 half a file")
    server, url = _serve(root)
    try:
        page = browser.new_page()
        errors: list[str] = []
        page.on("pageerror", lambda error: errors.append(str(error)))
        page.goto(f"{url}#/study?store={STUDY}")
        line = page.wait_for_selector("#problems .problem")
        assert damaged.name in line.text_content()
        assert _stored(page) == ROWS  # the other files' rows are shown
        page.wait_for_selector("#rows-table tr[data-run]")
        assert errors == []
        page.close()
    finally:
        server.shutdown()
        server.server_close()


def test_a_comparison_study_page_shows_its_reports_paired_differences(browser, tmp_path):
    """A finished comparison (two variants, 4 samples each): its page's paired and
    unpaired differences are the report's ``differences.csv``, the variants in the study
    file's order (the dashboard reads the study file's ``variants`` as the kind does),
    and its exceedance table gives each variant's probabilities of ``exceedance.csv``."""
    from conftest import run_main

    study = tmp_path / "pair.yaml"
    study.write_text("description: a browser comparison\noutputs: [handle_acc_hw_rms_m_s2]\n"
                     "overrides: [sim.steady=window, sim.duration_s=0.3, sim.measure_s=0.1]\n"
                     "variants:\n  bare hand: [glove=none]\n"
                     "  air-bladder glove: [glove=dong_air_bladder]\n"
                     "factors:\n  tool.mass_striker_kg: {distribution: normal, relative: true,"
                     " sd: 0.02}\n")
    stores = tmp_path / "studies"
    done = run_main("hammerstudy", ["study=compare", f"study.design={study}", "study.n=4",
                                    "study.name=pair", f"study.store_dir={stores}",
                                    "study.progress=false", "study.n_jobs=1",
                                    f"hydra.run.dir={tmp_path / 'run'}"])
    assert done.returncode == 0, done.stdout + done.stderr
    server, url = _serve(stores)
    try:
        page = browser.new_page()
        errors: list[str] = []
        page.on("pageerror", lambda error: errors.append(str(error)))
        page.goto(f"{url}#/study?store=pair")
        page.wait_for_selector("#comparison-table tr[data-metric]", state="attached",
                               timeout=60_000)
        shown = pd.DataFrame(page.eval_on_selector_all(
            "#comparison-table tr[data-metric]",
            """rows => rows.map(r => ({metric: r.dataset.metric, reference: r.dataset.reference,
                 other: r.dataset.other, paired_page: +r.dataset.paired,
                 paired_low_page: +r.dataset.pairedLow, paired_high_page: +r.dataset.pairedHigh,
                 unpaired_low_page: +r.dataset.unpairedLow,
                 unpaired_high_page: +r.dataset.unpairedHigh}))"""))
        expected = pd.read_csv(stores / "pair" / "reports" / "differences.csv")
        expected = expected[expected["statistic"] == "mean"]
        merged = expected.merge(shown, on=["reference", "other", "metric"])
        # A(8) and the study file's outputs (the page adds the design pages' extra
        # outputs, which the report does not have), each the report's; the variants in
        # the study file's order (the reference first)
        assert {"a8_m_s2", "handle_acc_hw_rms_m_s2"} <= set(merged["metric"])
        assert set(merged["reference"]) == {"bare hand"}
        for column in ("paired", "paired_low", "paired_high", "unpaired_low", "unpaired_high"):
            np.testing.assert_allclose(merged[f"{column}_page"], merged[column], rtol=1e-12,
                                       err_msg=column)
        events = pd.DataFrame(page.eval_on_selector_all(
            "#exceedance-table tr[data-variant]",
            """rows => rows.map(r => ({variant: r.dataset.variant,
                 threshold: +r.dataset.threshold, exceeding: +r.dataset.exceeding,
                 p_page: +r.dataset.p, low_page: +r.dataset.low}))"""))
        table = pd.read_csv(stores / "pair" / "reports" / "exceedance.csv")
        table["threshold"] = table["event"].str.partition(">")[2].astype(float)
        both = table.merge(events, on=["variant", "threshold"])
        assert len(both) == len(table) == 4
        np.testing.assert_allclose(both["p_page"], both["p"], rtol=1e-12)
        np.testing.assert_allclose(both["low_page"], both["low"], rtol=1e-12)
        assert errors == []
        _not_blank(page.screenshot(full_page=True))
        page.close()
    finally:
        server.shutdown()
        server.server_close()
