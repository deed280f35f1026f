"""The layout the project was specified with (issue 24, item 6): ``pyproject.toml``,
``conf/``, ``hammerstudy/``, ``studies/``, ``tests/``, ``README.md`` at the top, and the
configuration and study files both edited there and carried by the wheel
(``tests/test_wheel.py`` installs one into an empty directory):

* ``pyproject.toml`` lists every package of ``hammerstudy/`` and maps ``conf/`` and
  ``studies/`` onto ``hammerstudy.conf`` and ``hammerstudy.studies``;
* an editable install reads the checkout's ``conf/``: a new option there is an option
  at once, no reinstall;
* ``--config-dir DIR`` still adds options (``DIR/hav/<name>.yaml``) and study files
  (``DIR/studies/<name>.yaml``).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_the_top_of_the_checkout_is_the_specified_layout():
    for name in ("pyproject.toml", "conf", "hammerstudy", "studies", "tests", "README.md"):
        assert (ROOT / name).exists(), name
    assert (ROOT / "conf" / "config.yaml").is_file()
    assert (ROOT / "studies" / "design_sensitivity.yaml").is_file()
    # one copy only: nothing left in the package that the mapping would shadow
    assert not (ROOT / "hammerstudy" / "conf").exists()
    assert not (ROOT / "hammerstudy" / "studies").exists()


def test_pyproject_ships_every_package_and_maps_conf_and_studies():
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    packages = set(config["packages"])
    found = {".".join(p.parent.relative_to(ROOT).parts)
             for p in (ROOT / "hammerstudy").rglob("__init__.py")
             if "__pycache__" not in p.parts}
    assert found <= packages, f"not in pyproject's packages: {sorted(found - packages)}"
    assert config["package-dir"] == {"hammerstudy.conf": "conf",
                                     "hammerstudy.studies": "studies"}
    assert {"hammerstudy.conf", "hammerstudy.studies"} <= packages
    data = config["package-data"]
    assert {"*.yaml", "*/*.yaml"} <= set(data["hammerstudy.conf"])
    assert {"*.yaml", "*.csv"} <= set(data["hammerstudy.studies"])


def test_this_checkout_reads_its_own_conf_and_studies():
    """The package names resolve to the top-level directories of the checkout the
    tests run from (README's ``pip install -e``), not to a copy."""
    from importlib import resources

    import hammerstudy

    if Path(hammerstudy.__file__).resolve().parent != ROOT / "hammerstudy":
        pytest.skip("hammerstudy is not imported from this checkout")
    assert Path(str(resources.files("hammerstudy.conf"))).resolve() == ROOT / "conf"
    assert Path(str(resources.files("hammerstudy.studies"))).resolve() == ROOT / "studies"


def _setuptools_builds_it() -> bool:
    """Whether this environment's setuptools meets pyproject's build requirement (then
    pip builds without an isolated environment of its own, seconds faster)."""
    try:
        import setuptools
    except ImportError:
        return False
    return int(setuptools.__version__.split(".")[0]) >= 77


def _run(cmd, cwd, env, timeout=600) -> subprocess.CompletedProcess:
    done = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=timeout)
    assert done.returncode == 0, f"{cmd}\n{done.stdout[-2000:]}\n{done.stderr[-4000:]}"
    return done


@pytest.mark.slow
def test_an_editable_install_sees_an_edit_to_conf_at_once(tmp_path):
    """A copy of the checkout installed with ``pip install -e`` into a fresh venv (the
    dependencies from this environment through a ``.pth`` file): a hand option written
    into its ``conf/hav/`` afterwards is listed, composed and run without a reinstall."""
    source = tmp_path / "checkout"
    shutil.copytree(ROOT, source, ignore=shutil.ignore_patterns(
        ".git", ".venv", "outputs", "build", "dist", "*.egg-info", "__pycache__",
        ".pytest_cache", ".hypothesis", ".ruff_cache", ".import_linter_cache"))
    env_dir = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(env_dir)], check=True)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    # --ignore-installed: else pip uninstalls this environment's hammerstudy first; the
    # build backend of this environment when it is recent enough (the dev extra's)
    no_isolation = ["--no-build-isolation"] if _setuptools_builds_it() else []
    _run([sys.executable, "-m", "pip", "install", "--no-deps", "--quiet", "--ignore-installed",
          *no_isolation, "--prefix", str(env_dir), "-e", str(source)], cwd=tmp_path, env=env)
    python = env_dir / "bin" / "python"
    purelib = _run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()"
                    "['purelib'])"], cwd=tmp_path, env=env).stdout.strip()
    (Path(purelib) / "_deps_of_the_test_environment.pth").write_text(
        sysconfig.get_paths()["purelib"] + "\n")
    work = tmp_path / "work"
    work.mkdir()
    where = _run([str(python), "-c", "import hammerstudy; print(hammerstudy.__file__)"],
                 cwd=work, env=env).stdout.strip()
    assert where == str(source / "hammerstudy" / "__init__.py"), where
    # the edit, after the install
    option = (source / "conf" / "hav" / "adewusi_6dof_p75.yaml").read_text()
    assert "push_n:" in option
    lines = [("push_n: 61.5  # the probe's" if line.startswith("push_n:") else line)
             for line in option.splitlines()]
    (source / "conf" / "hav" / "probe_hand.yaml").write_text("\n".join(lines) + "\n")
    listed = _run([str(python), "-c", "from hammerstudy.app.compose import available_options;"
                   " print(available_options('hav'))"], cwd=work, env=env).stdout
    assert "probe_hand" in listed
    shown = _run([str(python), "-m", "hammerstudy", "hav=probe_hand", "--cfg", "job"],
                 cwd=work, env=env).stdout
    assert "push_n: 61.5" in shown


@pytest.mark.slow
def test_config_dir_adds_a_hand_option_and_a_study_file(tmp_path):
    """``--config-dir DIR``: ``DIR/hav/my_hand.yaml`` is ``hav=my_hand`` and
    ``DIR/studies/my_grid.yaml`` is ``study.design=my_grid``, beside the shipped ones:
    a two-row grid on that hand runs, its rows on that hand."""
    import pandas as pd

    extra = tmp_path / "mine"
    (extra / "hav").mkdir(parents=True)
    (extra / "studies").mkdir()
    option = (ROOT / "conf" / "hav" / "adewusi_6dof_p75.yaml").read_text()
    (extra / "hav" / "my_hand.yaml").write_text("\n".join(
        ("push_n: 62.5" if line.startswith("push_n:") else line)
        for line in option.splitlines()) + "\n")
    (extra / "studies" / "my_grid.yaml").write_text(
        "description: my grid\n"
        "overrides: [hav=my_hand, sim.steady=window, sim.duration_s=0.3, "
        "sim.measure_s=0.1]\n"
        "factors:\n  tool.mass_striker_kg: [0.19, 0.21]\n")
    store = tmp_path / "store"
    _run([sys.executable, "-m", "hammerstudy", "--config-dir", str(extra), "study=grid",
          "study.design=my_grid", "study.levels=2", "study.name=g", "study.n_jobs=1",
          f"study.store_dir={store}", "study.progress=false",
          f"hydra.run.dir={tmp_path / 'run'}"], cwd=tmp_path, env=os.environ.copy())
    rows = pd.read_parquet(store / "g" / "results.parquet")
    assert len(rows) == 2 and (rows["status"] != "failed").all()
    assert (rows["cfg.hav.push_n"] == 62.5).all()
    assert str(extra / "studies" / "my_grid.yaml") in (store / "g" / "report.md").read_text()
