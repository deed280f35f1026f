"""The layers know only the layers below them.

Statically: import-linter's contracts in pyproject.toml (app > report > study > sim >
metrics > kernel > models; only the app uses Hydra/OmegaConf; physics, kernel and
metrics use no pandas, plotting or recording; only the kernel is compiled).
At run time: importing a lower layer loads nothing above it, lazy imports included.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: module -> third-party packages that importing it must not load
RUNTIME = {
    "hammerstudy.models.hand_arm": ("hydra", "omegaconf", "pandas", "numba"),
    "hammerstudy.models.hammer": ("hydra", "omegaconf", "pandas", "numba"),
    "hammerstudy.models.contact": ("hydra", "omegaconf", "pandas", "numba"),
    "hammerstudy.kernel.hammer": ("hydra", "omegaconf", "pandas"),
    "hammerstudy.kernel.pack": ("hydra", "omegaconf", "pandas"),
    "hammerstudy.metrics": ("hydra", "omegaconf", "pandas", "numba"),
    "hammerstudy.sim.run": ("hydra", "omegaconf", "pandas"),
    "hammerstudy.sim.case": ("hydra", "omegaconf", "pandas", "numba"),
    "hammerstudy.study.store": ("hydra", "omegaconf"),
    "hammerstudy.study.execute": ("hydra", "omegaconf"),
    "hammerstudy.study.design": ("hydra", "omegaconf"),
    "hammerstudy.study.runner": ("hydra", "omegaconf"),
    "hammerstudy.study.sensitivity": ("hydra", "omegaconf"),
    "hammerstudy.report.sobol": ("hydra", "omegaconf"),
    "hammerstudy.report.design": ("hydra", "omegaconf"),
    "hammerstudy.report.chapter4": ("hydra", "omegaconf"),
    "hammerstudy.report.rerun_log": ("hydra", "omegaconf"),
    "hammerstudy.report.hand_arm": ("hydra", "omegaconf"),
    "hammerstudy": ("hydra", "omegaconf", "pandas", "numba", "scipy"),
}


def test_import_linter_contracts_are_kept():
    executable = shutil.which("lint-imports") or str(Path(sys.executable).parent / "lint-imports")
    done = subprocess.run([executable], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-2000:]
    assert "0 broken" in done.stdout


@pytest.mark.parametrize(("module", "forbidden"), RUNTIME.items(), ids=list(RUNTIME))
def test_layer_imports_nothing_above_it_at_run_time(module, forbidden):
    code = (
        f"import sys, {module}\n"
        f"print(' '.join(m for m in {forbidden!r} if m in sys.modules))"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120, check=True)
    assert done.stdout.strip() == "", f"{module} imports {done.stdout.strip()}"
