"""The live dashboard's two targets (issue 26): a store of 11 264 rows opens in <= 2 s,
and a browser watching a running study slows it by <= 2 %.

``open``: a store of 11 264 rows made from a real study's rows (``--source``, e.g. the
44 rows of ``python -m hammerstudy study=sobol study.n=4``), copied with new run ids and
sample indices (44 x 256 = 11 264, the size of the default Sobol' study, whose plan the
copy's configuration carries: ``study.n=1024``), once as 352 parts of 32 rows (a study
still running) and once collected into ``results.parquet``. The dashboard runs as its
own process; headless Chromium opens the study page and the time to the page with its
progress, shares and first page of rows is measured: on a dashboard that has not read
the store yet (a new process each time) and again on one that has (a reload). The
analysis panel (Sobol' indices with 1000 bootstrap resamples over 1024 blocks) is timed
apart: it is computed once, after the page has opened.

``poll``: the same small study (``--design``, N = ``--n``, 2 workers) run ``--rounds``
times with and without the dashboard and a browser on its page, alternating, each in a
new store directory; the rows' span (first row's start to last row's end, from the
store) of each, and the CPU time the dashboard and the browser took meanwhile.

    python benchmarks/bench_dashboard.py open --source outputs/studies/<a sobol study>
    python benchmarks/bench_dashboard.py poll --rounds 4
    python benchmarks/bench_dashboard.py --smoke     # seconds: a 20-row store, no browser
"""

from __future__ import annotations

import argparse
import hashlib
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _common import load_average, machine_lines, pin_threads, table, verdict

pin_threads()

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                 "--no-first-run", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync"]
TARGET_OPEN_S = 2.0
TARGET_SLOWDOWN = 0.02
#: ``poll``: the CPU after this long [s] is what polling takes, without opening the page
WARM_S = 30.0


def _dashboard(root: Path) -> tuple[subprocess.Popen, str]:
    """The dashboard over ``root`` as its own process on a free port, and its URL."""
    process = subprocess.Popen([sys.executable, "-m", "hammerstudy.app.dashboard", str(root),
                                "--port", "0"], cwd=ROOT, stdout=subprocess.PIPE, text=True)
    line = process.stdout.readline()
    url = line.split(" at ", 1)[1].split(" ", 1)[0]
    return process, url


def _stop(process: subprocess.Popen) -> None:
    process.terminate()
    try:
        process.wait(timeout=20)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()


def _browser(p, profile: str):
    return p.chromium.launch_persistent_context(profile, executable_path=CHROMIUM,
                                                headless=True, args=CHROMIUM_ARGS,
                                                viewport={"width": 1280, "height": 1000})


# --------------------------------------------------------------------------- open


def make_big_store(source: Path, target: Path, copies: int, *, collected: bool) -> int:
    """``copies`` copies of ``source``'s rows with new run ids and sample indices, as
    parts of 32 rows (or collected); the configuration's ``study.n`` scaled likewise."""
    import pyarrow as pa
    import yaml

    from hammerstudy.study.store import RunStore, _write_atomic, provenance_metadata

    rows = RunStore(source).read_table()
    meta = {k.decode(): v.decode() for k, v in (pq_metadata(source) or {}).items()}
    config = yaml.safe_load(meta.get("hammerstudy.config_yaml", "{}")) or {}
    config.setdefault("study", {})["n"] = int(config.get("study", {}).get("n", 1)) * copies
    n = rows.num_rows
    tables = []
    for k in range(copies):
        ids = [hashlib.sha256(f"{r}-{k}".encode()).hexdigest()[:16]
               for r in rows["run_id"].to_pylist()]
        t = rows.set_column(rows.schema.get_field_index("run_id"), "run_id", pa.array(ids))
        t = t.set_column(t.schema.get_field_index("sample_index"), "sample_index",
                         pa.array([k * n + i for i in rows["sample_index"].to_pylist()],
                                  pa.int64()))
        t = t.set_column(t.schema.get_field_index("study_id"), "study_id",
                         pa.array([target.name] * n))
        tables.append(t)
    big = pa.concat_tables(tables)
    metadata = provenance_metadata(yaml.safe_dump(config))
    if collected:
        _write_atomic(big, target / "results.parquet", metadata)
    else:
        for i in range(0, big.num_rows, 32):
            _write_atomic(big.slice(i, 32), target / "parts" / f"part-{i:08d}-1-bench.parquet",
                          metadata)
    return big.num_rows


def pq_metadata(source: Path):
    import pyarrow.parquet as pq

    from hammerstudy.study.store import RunStore

    return pq.read_schema(RunStore(source).files()[0]).metadata


def _open_once(context, url: str, name: str) -> tuple[float, float]:
    page = context.new_page()
    start = time.perf_counter()
    page.goto(f"{url}#/study?store=studies/{name}", wait_until="commit")
    page.wait_for_selector("#rows-table tr[data-run]", timeout=120_000)
    page.wait_for_selector("#rows-count")
    opened = time.perf_counter() - start
    page.wait_for_selector("#sobol-table tr[data-metric]", state="attached", timeout=600_000)
    analysed = time.perf_counter() - start
    page.close()
    return opened, analysed


def bench_open(args) -> None:
    from playwright.sync_api import sync_playwright

    base = Path(tempfile.mkdtemp(prefix="bench-dashboard-"))
    try:
        stores = {}
        for name, collected in (("big-parts", False), ("big-collected", True)):
            rows = make_big_store(Path(args.source), base / "studies" / name, args.copies,
                                  collected=collected)
            stores[name] = rows
        print(f"stores of {rows} rows under {base} (from {args.source} x {args.copies})")
        results = []
        profile = tempfile.mkdtemp(prefix="bench-chromium-")
        with sync_playwright() as p:
            context = _browser(p, profile)
            for name in stores:
                cold, warm, analysis = [], [], []
                for _ in range(args.repeats):
                    process, url = _dashboard(base)
                    try:
                        opened, analysed = _open_once(context, url, name)
                        cold.append(opened)
                        analysis.append(analysed)
                        warm.append(_open_once(context, url, name)[0])
                    finally:
                        _stop(process)
                for what, values in (("first read", cold), ("read before", warm),
                                     ("analysis shown", analysis)):
                    results.append([f"{name}, {what}", f"{min(values):.2f}",
                                    f"{statistics.median(values):.2f}", f"{max(values):.2f}"])
            context.close()
        shutil.rmtree(profile, ignore_errors=True)
        table(["study page open [s]", "min", "median", "max"], results)
        worst = max(float(r[3]) for r in results if "analysis" not in r[0])
        print(f"target: opens in <= {TARGET_OPEN_S} s (slowest of all): {worst:.2f} s, "
              f"{verdict(worst <= TARGET_OPEN_S)}")
    finally:
        shutil.rmtree(base, ignore_errors=True)


# --------------------------------------------------------------------------- smoke

#: ``--smoke``: the provenance of its synthetic store (a Sobol' study of 4 samples).
SMOKE_CONFIG = """\
tool: {speed_bpm: 1830.0}
study: {kind: sobol, design: design_sensitivity, name: '', 'n': 4, second_order: false,
        levels: 3, trajectories: 16, seed: 1, n_jobs: 2, num_resamples: 100,
        conf_level: 0.95, impute: none, store_dir: outputs/studies, progress: false,
        executor: loky, dask_address: '', trials: 0, optuna_storage: ''}
"""
SMOKE_ENDPOINTS = ("/api/stores", "/api/overview?store=studies/smoke",
                   "/api/rows?store=studies/smoke", "/api/analysis?store=studies/smoke")


def bench_smoke(args) -> None:
    """``--smoke``: 10 synthetic rows (:func:`~hammerstudy.study.store.record_from_result`
    of stand-in results) copied twice by :func:`make_big_store` into a temporary
    directory, the dashboard over it as its own process, and its study's endpoints
    asked once each over HTTP, without a browser: seconds, to check that the script's
    store copy and dashboard process still run (the figures mean little)."""
    import json
    import urllib.request
    from types import SimpleNamespace

    from hammerstudy.study.store import RunStore, record_from_result

    base = Path(tempfile.mkdtemp(prefix="bench-dashboard-smoke-"))
    try:
        records = []
        for i in range(10):
            config = {"tool": {"speed_bpm": 1300.0 + 10 * i}, "hav": {"kind": "none"}}
            result = SimpleNamespace(info={"config": config}, regime="working",
                                     orbit="periodic", wall_time_s=0.1, stats={},
                                     metrics={"handle_acc_hw_rms_m_s2": 5.0 + i})
            records.append(record_from_result(result, study_id="source", sample_index=i,
                                              overrides=[f"tool.speed_bpm={1300 + 10 * i}"]))
        RunStore(base / "source", config_yaml=SMOKE_CONFIG).write_part(records)
        rows = make_big_store(base / "source", base / "studies" / "smoke", 2, collected=False)
        process, url = _dashboard(base)
        timings = []
        try:
            for endpoint in SMOKE_ENDPOINTS:
                start = time.perf_counter()
                with urllib.request.urlopen(url.rstrip("/") + endpoint, timeout=120) as answer:
                    json.load(answer)
                timings.append([endpoint, f"{time.perf_counter() - start:.3f}"])
        finally:
            _stop(process)
        table([f"dashboard endpoint, {rows} rows (--smoke, no browser)", "s"], timings)
    finally:
        shutil.rmtree(base, ignore_errors=True)


# --------------------------------------------------------------------------- poll


def _cpu_seconds(match: str) -> float:
    """User + system CPU time of the processes whose command line holds ``match``."""
    tick = os.sysconf("SC_CLK_TCK")
    total = 0.0
    for pid in os.listdir("/proc"):
        if not pid.isdigit():
            continue
        try:
            cmdline = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
            if match not in cmdline:
                continue
            fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
            total += (int(fields[11]) + int(fields[12])) / tick
        except (FileNotFoundError, ProcessLookupError, PermissionError, IndexError):
            continue
    return total


def _study(store_dir: Path, args, during=None) -> float:
    """Run the study into ``store_dir`` (calling ``during(process)`` while it runs); the
    span of its rows [s]."""
    from hammerstudy import results

    command = [sys.executable, "-m", "hammerstudy", "study=sobol",
               f"study.design={args.design}", f"study.n={args.n}", "study.name=poll",
               f"study.store_dir={store_dir}", "study.progress=false", "study.n_jobs=2",
               f"hydra.run.dir={store_dir}/run"]
    process = subprocess.Popen(command, cwd=ROOT, stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL)
    if during is not None:
        during(process)
    if process.wait() != 0:
        raise SystemExit(f"the study failed: {' '.join(command)}")
    frame = results.load(store_dir / "poll")
    start = (frame["finished_at"] - frame["wall_time_s"].map(
        lambda s: __import__("pandas").Timedelta(seconds=s))).min()
    return (frame["finished_at"].max() - start).total_seconds()


def _watched_study(p, store_dir: Path, args) -> tuple[float, tuple[float, ...]]:
    """The study run with the dashboard and a browser on its page: its rows' span and
    (CPU-s, s) of the dashboard and the browser over the study and after WARM_S."""
    process, url = _dashboard(store_dir)
    profile = tempfile.mkdtemp(prefix="bench-poll-chromium-")
    context = _browser(p, profile)
    page = context.new_page()
    page.goto(f"{url}#/study?store=poll")

    def used() -> float:
        return _cpu_seconds(profile) + _cpu_seconds(f"dashboard {store_dir}")

    marks: list[tuple[float, float]] = []

    def during(study: subprocess.Popen) -> None:
        # after WARM_S the page has loaded, Plotly.js included: from then on only what
        # polling costs
        marks.append((time.perf_counter(), used()))
        while study.poll() is None:
            if len(marks) == 1 and time.perf_counter() - marks[0][0] > args.warm:
                marks.append((time.perf_counter(), used()))
            time.sleep(0.5)
        marks.append((time.perf_counter(), used()))

    try:
        span = _study(store_dir, args, during)
    finally:
        context.close()
        _stop(process)
        shutil.rmtree(profile, ignore_errors=True)
    (t0, c0), (t1, c1), (t2, c2) = marks[0], marks[1], marks[-1]
    return span, (c2 - c0, t2 - t0, c2 - c1, t2 - t1)


def bench_poll(args) -> None:
    from playwright.sync_api import sync_playwright

    base = Path(tempfile.mkdtemp(prefix="bench-poll-"))
    spans: dict[bool, list[float]] = {False: [], True: []}
    cpu: list[tuple[float, ...]] = []
    try:
        with sync_playwright() as p:
            for k in range(args.rounds):
                for watched in ((False, True) if k % 2 == 0 else (True, False)):
                    store_dir = base / f"round{k}-{'watched' if watched else 'alone'}"
                    store_dir.mkdir(parents=True)
                    if not watched and args.watched_only:
                        continue
                    if not watched:
                        spans[False].append(_study(store_dir, args))
                        continue
                    span, used = _watched_study(p, store_dir, args)
                    spans[True].append(span)
                    cpu.append(used)
                alone = f"{spans[False][-1]:.1f} s" if spans[False] else "not run"
                print(f"round {k + 1}: alone {alone}, watched {spans[True][-1]:.1f} s "
                      f"(load {load_average()})", flush=True)
    finally:
        shutil.rmtree(base, ignore_errors=True)
    share = sum(c[0] for c in cpu) / sum(c[1] for c in cpu)
    steady = sum(c[2] for c in cpu) / sum(c[3] for c in cpu)
    opening = statistics.median(c[0] - c[2] for c in cpu)
    cores = os.cpu_count()
    print(f"dashboard + browser CPU while watching: {share:.4f} CPU-s per s over the whole "
          f"study ({100 * share / cores:.2f} % of the {cores} cores), {steady:.4f} CPU-s per "
          f"s after the first {args.warm:.0f} s ({100 * steady / cores:.2f} %); opening the page "
          f"took {opening:.1f} CPU-s (median)")
    if args.watched_only:
        return
    alone, watched = statistics.median(spans[False]), statistics.median(spans[True])
    ratios = [w / a for w, a in zip(spans[True], spans[False], strict=True)]
    table(["rows' span [s]", "min", "median", "max"], [
        ["alone", *(f"{f(spans[False]):.1f}" for f in (min, statistics.median, max))],
        ["watched", *(f"{f(spans[True]):.1f}" for f in (min, statistics.median, max))],
        ["watched / alone (paired)", *(f"{f(ratios):.3f}" for f in
                                       (min, statistics.median, max))]])
    slowdown = watched / alone - 1
    print(f"target: slows the study by <= {100 * TARGET_SLOWDOWN:.0f} %: medians "
          f"{100 * slowdown:+.1f} %, {verdict(slowdown <= TARGET_SLOWDOWN)}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--smoke", action="store_true",
                        help="a 20-row store and the dashboard's endpoints over HTTP, no "
                             "browser: seconds, to check that the script runs")
    sub = parser.add_subparsers(dest="what")
    p = sub.add_parser("open")
    p.add_argument("--source", required=True, help="a Sobol' study's store to copy")
    p.add_argument("--copies", type=int, default=256)
    p.add_argument("--repeats", type=int, default=5)
    p = sub.add_parser("poll")
    p.add_argument("--design", default="design_sensitivity")
    p.add_argument("--n", type=int, default=16)
    p.add_argument("--rounds", type=int, default=4)
    p.add_argument("--watched-only", action="store_true",
                   help="only the watched study: the CPU the dashboard and the browser take")
    p.add_argument("--warm", type=float, default=WARM_S,
                   help=f"seconds after which the CPU is what polling takes (default {WARM_S:.0f})")
    args = parser.parse_args()
    if not args.smoke and args.what is None:
        parser.error("say what to measure: open or poll (or --smoke)")
    for line in machine_lines():
        print(line)
    {"open": bench_open, "poll": bench_poll, None: bench_smoke}[
        None if args.smoke else args.what](args)
    print(f"load average (1, 5, 15 min) at end: {load_average()}")


if __name__ == "__main__":
    main()
