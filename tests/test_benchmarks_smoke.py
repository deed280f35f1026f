"""Every benchmark script runs: its ``--smoke`` mode completes and prints its table.

Benchmarks rot when nothing runs them (issue 23: ``bench_solver.py`` crashed once
``Record.peaks`` became per revolution, and nobody saw). Each ``benchmarks/bench_*.py``
has a ``--smoke`` mode of seconds and tiny sizes; this runs each one in a subprocess,
from the repository root as a user runs it, two at a time (the machine's two cores),
and checks that each exits 0 and printed at least one table (the dashed rule of
``benchmarks/_common.table``), and that together they left nothing behind in the
checkout. It never looks at a time.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BENCHMARKS = ROOT / "benchmarks"
SCRIPTS = sorted(path.name for path in BENCHMARKS.glob("bench_*.py"))
#: The dashed rule under a table's header: runs of dashes two spaces apart (indented
#: or not).
RULE = re.compile(r"^ *-+(  -+)+$", re.MULTILINE)
#: Where a benchmark's full run writes (a smoke run must not).
OUTPUTS = (ROOT / "outputs", BENCHMARKS)
#: Smoke runs at a time.
CONCURRENT = 2


def _files() -> dict[Path, int]:
    """Every file under :data:`OUTPUTS` with its modification time (caches aside)."""
    out = {}
    for top in OUTPUTS:
        if top.is_dir():
            for path in top.rglob("*"):
                # caches aside: outputs/.cache holds the continuation cache, which the
                # tests running beside these in the other process write to as well
                if path.is_file() and "__pycache__" not in path.parts \
                        and ".cache" not in path.parts:
                    out[path] = path.stat().st_mtime_ns
    return out


def _smoke(script: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(Path("benchmarks") / script), "--smoke"],
                          cwd=ROOT, capture_output=True, text=True, timeout=900,
                          env={**os.environ, "MPLBACKEND": "Agg"})


@pytest.fixture(scope="module")
def smoke_runs():
    """``({script: completed process}, files changed under OUTPUTS)``."""
    before = _files()
    with ThreadPoolExecutor(CONCURRENT) as pool:
        runs = dict(zip(SCRIPTS, pool.map(_smoke, SCRIPTS), strict=True))
    after = _files()
    changed = sorted(str(p.relative_to(ROOT)) for p, t in after.items() if before.get(p) != t)
    return runs, changed


def test_the_scripts_are_found():
    """The glob finds the benchmarks this test is meant to run (a moved folder would
    otherwise make every case below vanish)."""
    assert {"bench_solver.py", "bench_steady.py", "bench_study.py", "bench_rows.py",
            "bench_scaling.py", "bench_convergence.py"} <= set(SCRIPTS)


@pytest.mark.parametrize("script", SCRIPTS)
def test_smoke_mode_runs_and_prints_its_table(smoke_runs, script):
    done = smoke_runs[0][script]
    assert done.returncode == 0, f"{script} --smoke failed:\n{done.stderr[-4000:]}"
    assert RULE.search(done.stdout), f"{script} --smoke printed no table:\n{done.stdout[-2000:]}"


def test_smoke_runs_leave_nothing_in_the_checkout(smoke_runs):
    assert not smoke_runs[1], f"the --smoke runs wrote into the checkout: {smoke_runs[1]}"
