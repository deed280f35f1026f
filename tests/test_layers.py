"""The layers know only the layers below them.

Statically: import-linter's contracts in pyproject.toml (app > report > study > sim >
metrics > kernel > models; only the app uses Hydra/OmegaConf; physics, kernel and
metrics use no pandas, plotting or recording; only the kernel is compiled; no import
circles inside a layer).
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
    "hammerstudy.report.runs": ("hydra", "omegaconf"),
    "hammerstudy.report.search": ("hydra", "omegaconf"),
    "hammerstudy.report.calibrate": ("hydra", "omegaconf"),
    "hammerstudy.report.continuation": ("hydra", "omegaconf"),
    "hammerstudy.sim.continuation": ("hydra", "omegaconf", "pandas"),
    "hammerstudy.study.search": ("hydra", "omegaconf"),
    "hammerstudy.study.calibrate": ("hydra", "omegaconf"),
    "hammerstudy.study.uncertainty": ("hydra", "omegaconf"),
    "hammerstudy.study.surrogate": ("hydra", "omegaconf"),
    "hammerstudy.report.uncertainty": ("hydra", "omegaconf"),
    "hammerstudy.kinds": ("hydra", "omegaconf"),
    "hammerstudy": ("hydra", "omegaconf", "pandas", "numba", "scipy"),
}


@pytest.mark.slow
def test_import_linter_contracts_are_kept():
    executable = shutil.which("lint-imports") or str(Path(sys.executable).parent / "lint-imports")
    done = subprocess.run([executable], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-2000:]
    assert "0 broken" in done.stdout


#: One interpreter that forks a fresh child per module: each child imports one module
#: and reports what of its forbidden list got imported (an interpreter start per module
#: would cost about a second each).
_PROBE = """
import json, os, sys
cases = json.loads(sys.argv[1])
children = {}
for module, forbidden in cases.items():  # all at once: the imports run on every core
    read, write = os.pipe()
    pid = os.fork()
    if pid == 0:
        os.close(read)
        __import__(module)
        os.write(write, json.dumps([m for m in forbidden if m in sys.modules]).encode())
        os._exit(0)
    os.close(write)
    children[module] = (pid, read)
out = {}
for module, (pid, read) in children.items():
    with os.fdopen(read) as stream:
        text = stream.read()
    os.waitpid(pid, 0)
    out[module] = json.loads(text) if text else ["<import failed>"]
print(json.dumps(out))
"""


@pytest.fixture(scope="module")
def imported_at_run_time() -> dict[str, list[str]]:
    import json

    done = subprocess.run([sys.executable, "-c", _PROBE, json.dumps(RUNTIME)],
                          capture_output=True, text=True, timeout=300, check=True)
    return json.loads(done.stdout)


@pytest.mark.slow
@pytest.mark.parametrize(("module", "forbidden"), RUNTIME.items(), ids=list(RUNTIME))
def test_layer_imports_nothing_above_it_at_run_time(module, forbidden, imported_at_run_time):
    assert imported_at_run_time[module] == [], f"{module} imports {imported_at_run_time[module]}"
