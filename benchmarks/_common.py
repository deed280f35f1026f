"""What the benchmark scripts share: thread pinning, the machine lines, a plain table,
a baseline revision in a temporary git worktree.

Imported by the scripts in this folder (``python benchmarks/bench_*.py`` puts the
folder on ``sys.path``). ``pin_threads`` must run before numpy is imported.
"""

from __future__ import annotations

import contextlib
import os
import platform
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
                    "VECLIB_MAXIMUM_THREADS", "NUMEXPR_NUM_THREADS", "NUMBA_NUM_THREADS")


def pin_threads() -> None:
    """One thread for every numerical library (call before numpy is imported)."""
    for name in THREAD_VARIABLES:
        os.environ.setdefault(name, "1")


def load_average() -> str:
    return ", ".join(f"{value:.2f}" for value in os.getloadavg())


def _cpu_model() -> str:
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, check=True).stdout
        for line in out.splitlines():
            if line.startswith("Model name:"):
                return line.split(":", 1)[1].strip()
    except (OSError, subprocess.CalledProcessError):
        pass
    return platform.processor() or "unknown CPU"


def _git_revision() -> str:
    """The checked-out commit, ``+dirty`` when tracked files outside benchmarks/ differ
    from it (read-only git commands)."""
    try:
        rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                             text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "diff-index", "--quiet", "HEAD", "--", ".",
                                ":(exclude)benchmarks"],
                               capture_output=True).returncode != 0
        return rev + ("+dirty" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def machine_lines() -> list[str]:
    import numba
    import numpy
    import scipy

    import hammerstudy

    return [
        f"CPU: {_cpu_model()}; {os.cpu_count()} logical CPUs, "
        f"{len(os.sched_getaffinity(0))} usable by this process",
        f"Python {platform.python_version()}, numpy {numpy.__version__}, numba "
        f"{numba.__version__}, scipy {scipy.__version__}, hammerstudy "
        f"{hammerstudy.__version__} (git {_git_revision()})",
        f"load average (1, 5, 15 min) at start: {load_average()}",
        f"run started {time.strftime('%Y-%m-%d %H:%M:%S %Z')}",
    ]


def table(headers: list[str], rows: list[list[str]]) -> None:
    """Print a plain table: first column left-aligned, the others right-aligned."""
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(headers)]

    def line(cells):
        return "  ".join(c.ljust(w) if i == 0 else c.rjust(w)
                         for i, (c, w) in enumerate(zip(cells, widths, strict=True))).rstrip()

    print(line(headers))
    print("  ".join("-" * w for w in widths))
    for row in rows:
        print(line(row))


def verdict(met: bool) -> str:
    return "met" if met else "not met"


ROOT = Path(__file__).resolve().parents[1]


def check_revision(revision: str) -> None:
    """Exit with status 2 and one line unless ``revision`` is ``.`` (this checkout) or
    names a commit of this repository (before anything runs)."""
    if revision == ".":
        return
    found = subprocess.run(["git", "rev-parse", "--verify", "--quiet", f"{revision}^{{commit}}"],
                           cwd=ROOT, capture_output=True, text=True)
    if found.returncode != 0:
        print(f"--baseline: {revision!r} is not a commit of this repository (a git revision, "
              "or '.' for this checkout)", file=sys.stderr)
        raise SystemExit(2)


@contextlib.contextmanager
def baseline_worktree(revision: str):
    """The path of a temporary ``git worktree`` of ``revision`` (detached), removed on
    exit; ``.`` yields this checkout itself. Its numba cache starts empty: the first
    call there compiles the kernel (a minute), so warm it up before timing."""
    if revision == ".":
        yield ROOT
        return

    def stop(signum, frame):  # a SIGTERM unwinds too, so the worktree goes with it
        raise SystemExit(128 + signum)

    previous = signal.signal(signal.SIGTERM, stop)
    try:
        with tempfile.TemporaryDirectory(prefix="hammerstudy-baseline-") as tmp:
            path = Path(tmp) / "baseline"
            subprocess.run(["git", "worktree", "add", "--detach", str(path), revision],
                           cwd=ROOT, check=True, capture_output=True)
            try:
                yield path
            finally:
                subprocess.run(["git", "worktree", "remove", "--force", str(path)],
                               cwd=ROOT, check=False, capture_output=True)
    finally:
        signal.signal(signal.SIGTERM, previous)
