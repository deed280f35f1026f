"""The package stands on its own: built as a wheel, installed into a fresh virtual
environment and run from an empty directory (no checkout on the path), it finds its
configuration and study files and writes only under the working directory.

The fresh environment gets the wheel without dependencies; the dependencies come from
the environment running this test (its site-packages on the path through a ``.pth``
file, which does not activate that environment's editable install of hammerstudy).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import venv
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.slow


def _run(cmd, cwd, env, timeout=600):
    done = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=timeout)
    assert done.returncode == 0, f"{cmd}\n{done.stdout[-2000:]}\n{done.stderr[-4000:]}"
    return done


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """(python of the fresh venv, environment, working directory)."""
    base = tmp_path_factory.mktemp("wheel")
    # build from a copy, so that setuptools' build/ stays out of the checkout
    source = base / "source"
    shutil.copytree(ROOT, source, ignore=shutil.ignore_patterns(
        ".git", ".venv", "outputs", "build", "dist", "*.egg-info", "__pycache__",
        ".pytest_cache", ".hypothesis", ".ruff_cache"))
    wheels = base / "dist"
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--quiet", "-w", str(wheels),
          str(source)], cwd=base, env=os.environ.copy())
    (wheel,) = wheels.glob("hammerstudy-*.whl")
    env_dir = base / "venv"
    venv.EnvBuilder(with_pip=False).create(env_dir)
    python = env_dir / "bin" / "python"
    purelib = subprocess.run([str(python), "-c", "import sysconfig; "
                              "print(sysconfig.get_paths()['purelib'])"],
                             capture_output=True, text=True, check=True).stdout.strip()
    (Path(purelib) / "_deps_of_the_test_environment.pth").write_text(
        sysconfig.get_paths()["purelib"] + "\n")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env["NUMBA_CACHE_DIR"] = str(base / "numba-cache")
    _run([sys.executable, "-m", "pip", "install", "--no-deps", "--quiet",
          "--target", purelib, "--no-compile", str(wheel)], cwd=base, env=env)
    work = base / "work"
    work.mkdir()
    where = _run([str(python), "-c", "import hammerstudy; print(hammerstudy.__file__)"],
                 cwd=work, env=env).stdout.strip()
    assert where.startswith(purelib), where  # the wheel, not the checkout
    return python, env, work, Path(purelib) / "hammerstudy"


def test_default_run_from_an_empty_directory(installed):
    python, env, work, package = installed
    done = _run([str(python), "-m", "hammerstudy"], cwd=work, env=env)
    assert "handle_acc_hw_rms_m_s2" in done.stdout
    # the exposure verdict in one sentence, at the default 4 h a day
    assert "Exposure verdict (the model): A(8) at 4 h" in done.stdout
    (metrics,) = (work / "outputs" / "runs").glob("*/*/metrics.json")
    assert json.loads(metrics.read_text())["metrics"]["handle_acc_hw_rms_m_s2"] > 0
    assert not (package / "outputs").exists() and not (package.parent / "outputs").exists()


def test_two_job_sweep_from_an_empty_directory(installed):
    python, env, work, _ = installed
    sweep = work / "sweep"
    _run([str(python), "-m", "hammerstudy", "-m", "hydra/launcher=joblib",
          "hydra.launcher.n_jobs=2", "tool.speed_bpm=1830,2600", "sim.duration_s=0.5",
          "sim.measure_s=0.2", f"hydra.sweep.dir={sweep}"], cwd=work, env=env)
    code = ("import pandas as pd, sys; f = pd.read_parquet(sys.argv[1]); "
            "print(len(f), int((f['status'] == 'failed').sum()), sorted(f['cfg.tool.speed_bpm']))")
    out = _run([str(python), "-c", code, str(sweep / "results.parquet")], cwd=work,
               env=env).stdout
    assert out.strip() == "2 0 [1830.0, 2600.0]", out


def test_simulate_and_a_packaged_study_file_from_python(installed):
    python, env, work, _ = installed
    code = (
        "import hammerstudy as hs\n"
        "r = hs.simulate({'sim.duration_s': 0.5, 'sim.measure_s': 0.2})\n"
        "print(r.regime, r.metrics['cycle_frequency_hz'] > 0)\n"
        "from hammerstudy.study.study_file import available_study_files\n"
        "print(' '.join(available_study_files()))\n"
    )
    out = _run([str(python), "-c", code], cwd=work, env=env).stdout.split("\n")
    assert out[0].endswith("True"), out
    assert "design_sensitivity" in out[1].split(), out
