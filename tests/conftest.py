"""Shared fixtures."""

from __future__ import annotations

import contextlib
import importlib
import io
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: The test files that take longest, first (pytest-xdist hands the two test processes a
#: file at a time in this order: long files first leave short ones to fill the end,
#: rather than one long file running alone at the end). Only the order changes.
LONGEST_FILES_FIRST = (
    "test_resilience.py", "test_search.py", "test_steady_state.py", "test_cluster.py",
    "test_postgres.py", "test_executors.py", "test_bad_input.py", "test_runs.py",
    "test_uncertainty.py", "test_store_faults.py", "test_wheel.py", "test_app.py",
    "test_kinds.py", "test_thesis_tables.py", "test_wrong_answers.py", "test_lyapunov.py",
)


def pytest_collection_modifyitems(session, config, items) -> None:
    rank = {name: i for i, name in enumerate(LONGEST_FILES_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: in-file order

#: A small design study: two factors around the nominal tool, fixed 0.5 s windows.
SHORT_DESIGN = (
    "description: two factors, short runs\n"
    "outputs: [handle_acc_hw_rms_m_s2, cutting_force_peak_n]\n"
    "overrides: [sim.steady=window, sim.duration_s=0.5, sim.measure_s=0.2]\n"
    "factors:\n"
    "  tool.orifice_diameter_m: {relative: [0.9, 1.1]}\n"
    "  tool.mass_striker_kg: [0.19, 0.21]\n"
)


@pytest.fixture(scope="module")
def short_design(tmp_path_factory):
    """The path of a study file holding :data:`SHORT_DESIGN`."""
    path = tmp_path_factory.mktemp("studies") / "short_design.yaml"
    path.write_text(SHORT_DESIGN)
    return path


@pytest.fixture(scope="session")
def shared_short_design(tmp_path_factory):
    """:data:`SHORT_DESIGN` at one path for the whole session (the study of
    :func:`short_sobol_store` and the tests that compare with it read the same file)."""
    path = tmp_path_factory.mktemp("shared_studies") / "short_design.yaml"
    path.write_text(SHORT_DESIGN)
    return path


def short_sobol_command(design, store, *extra: str) -> list[str]:
    """The command line of the small Sobol study: :data:`SHORT_DESIGN`, N = 8 (32 runs),
    study id ``s``, stored under ``store``."""
    return [sys.executable, "-m", "hammerstudy", "study=sobol", f"study.design={design}",
            "study.n=8", "study.name=s", f"study.store_dir={store}", "study.progress=false",
            f"hydra.run.dir={store}/run", *extra]


@pytest.fixture(scope="session")
def short_sobol_store(shared_short_design, tmp_path_factory):
    """The store directory of one clean run of :func:`short_sobol_command`, shared by the
    tests that compare with a clean study or resume one (they copy it before they
    change it: :func:`copy_store`)."""
    store = tmp_path_factory.mktemp("short_sobol")
    done = subprocess.run(short_sobol_command(shared_short_design, store), cwd=ROOT,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    return store


def copy_store(store, to):
    """A copy of a study's store directory (``to`` must not exist)."""
    shutil.copytree(store, to)
    return to


def run_main(module: str, args, *, cwd=None) -> subprocess.CompletedProcess:
    """``python -m MODULE ARGS`` as a call of the module's ``main`` in this process, with
    its stdout, stderr and exit code as a :class:`subprocess.CompletedProcess` (a child
    costs seconds of imports). ``hammerstudy`` is the app (``hammerstudy.app.main``,
    which reads ``sys.argv``); the other entry points take ``argv``. ``cwd``: run in
    that directory. A child is still needed for what a process does on its own: its
    real exit status, signals, environment variables read at start-up."""
    entry = importlib.import_module({"hammerstudy": "hammerstudy.app.main"}.get(module, module))
    args = [str(a) for a in args]
    out, err = io.StringIO(), io.StringIO()
    saved = sys.argv
    sys.argv = [module, *args]
    code = 0
    try:
        with contextlib.ExitStack() as stack:
            if cwd is not None:
                stack.enter_context(contextlib.chdir(cwd))
            stack.enter_context(contextlib.redirect_stdout(out))
            stack.enter_context(contextlib.redirect_stderr(err))
            returned = entry.main() if module == "hammerstudy" else entry.main(args)
            code = int(returned or 0)
    except SystemExit as stop:  # argparse (--help, usage errors) and the app's exits
        code = stop.code if isinstance(stop.code, int) else int(stop.code is not None)
    finally:
        sys.argv = saved
    return subprocess.CompletedProcess([module, *args], code, out.getvalue(), err.getvalue())


def wait_for(proc, ready, what: str, timeout: float = 120.0) -> None:
    """Poll ``ready()`` until it is true; fail if the study process ``proc`` (a
    ``subprocess.Popen`` with ``stderr=PIPE``) ends first, or after ``timeout`` s."""
    import time

    deadline = time.monotonic() + timeout
    while not ready():
        if proc.poll() is not None:
            pytest.fail(f"the study ended (exit {proc.returncode}) before {what}: "
                        f"{proc.stderr.read()}")
        assert time.monotonic() < deadline, f"no {what} within {timeout:g} s"
        time.sleep(0.05)


@pytest.fixture(autouse=True)
def _ctrl_c_reaches_the_studies_a_test_starts():
    """A study started by a test must take Ctrl-C as it would from a terminal. A suite
    started with SIGINT ignored (a background job of a non-interactive shell, ``nohup``,
    or a library that left it so in a test process) passes that on through ``exec``, and
    the study then rightly leaves it ignored: the Ctrl-C tests' studies ran to their end
    (exit 0, nothing on stderr) while their SIGTERM twin passed. Each test starts with
    Python's own handler, which ``exec`` resets to the default (checked: the Ctrl-C test
    under ``trap '' INT`` fails without this and passes with it)."""
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
