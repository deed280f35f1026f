"""What the benchmark scripts share: thread pinning, the machine lines, a plain table.

Imported by the scripts in this folder (``python benchmarks/bench_*.py`` puts the
folder on ``sys.path``). ``pin_threads`` must run before numpy is imported.
"""

from __future__ import annotations

import os
import platform
import subprocess
import time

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
