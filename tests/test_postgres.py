"""Optuna on a real PostgreSQL server: two ``study=optimize`` processes sharing one study,
a search killed and resumed, the database lost mid-search, and bad URLs.

The server is the distribution's (``tests/postgres_server.py``, started as the
``postgres`` user on a loopback port; ``.ci/run`` installs it). These tests do not skip
in CI: if the server cannot start they fail, saying why. Outside CI,
``HAMMERSTUDY_NO_POSTGRES=1`` skips them on a machine that cannot run a server (no root
to install one): a deliberate opt-out, never a silent one.

The commands of the section "Shared searches: Optuna on PostgreSQL" of docs/cluster.md
are taken from the page and run here, with the host, port, paths and study file
replaced.
"""

from __future__ import annotations

import os
import re
import shlex
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
from postgres_server import PostgresServer, PostgresUnavailable

ROOT = Path(__file__).resolve().parents[1]
IN_CI = os.environ.get("CI", "").lower() in ("1", "true", "yes")
OWNER_FILE = ".search-owner"

#: A small search: 2 factors, 0.5 s windows (as tests/test_search.py), a batch of 2 so
#: that two processes interleave their rounds.
SEARCH_FILE = (
    "description: a small shared search\n"
    "objectives:\n"
    "  - {metric: handle_acc_hw_rms_m_s2, direction: minimize}\n"
    "  - {metric: blow_energy_j, direction: maximize}\n"
    "constraints: [regime == working]\n"
    "search: {sampler: nsga2, trials: 8, seed: 3, batch: 2, population: 4}\n"
    "overrides: [sim.steady=window, sim.duration_s=0.5, sim.measure_s=0.2]\n"
    "factors:\n"
    "  tool.orifice_diameter_m: {relative: [0.8, 1.2]}\n"
    "  tool.mass_striker_kg: {relative: [0.9, 1.1]}\n"
)
BUDGET = 8


# ------------------------------------------------------------------ the page's commands

def _section() -> str:
    """The PostgreSQL section of docs/cluster.md (up to the next section)."""
    heading = "## Shared searches: Optuna on PostgreSQL"
    text = (ROOT / "docs" / "cluster.md").read_text()
    assert heading in text, f"no section {heading!r} in docs/cluster.md"
    section = heading + text.split(heading, 1)[1].split("\n## ", 1)[0]
    assert "```bash" in section, f"the section {heading!r} has no commands"
    return section


def _blocks() -> list[str]:
    return re.findall(r"```bash\n(.*?)```", _section(), flags=re.S)


def _block(containing: str) -> str:
    (block,) = [b for b in _blocks() if containing in b]
    return block


def _heredoc(block: str, marker: str) -> str:
    """The body of ``<<'MARKER'`` ... ``MARKER`` in a shell block."""
    return block.split(f"<<'{marker}'\n", 1)[1].rsplit(f"\n{marker}", 1)[0] + "\n"


# ------------------------------------------------------------------ the server

def _started_server() -> PostgresServer:
    """A started server, or the test fails saying why (never a skip in CI)."""
    server = None
    try:
        server = PostgresServer()
        return server.start()
    except PostgresUnavailable as error:
        if server is not None:
            server.stop()
        pytest.fail(f"cannot start the test PostgreSQL server: {error}", pytrace=False)


@pytest.fixture(scope="module")
def postgres(tmp_path_factory):
    """A throw-away server for this module, stopped whatever the outcome."""
    if os.environ.get("HAMMERSTUDY_NO_POSTGRES") == "1" and not IN_CI:
        pytest.skip("HAMMERSTUDY_NO_POSTGRES=1: the PostgreSQL tests are skipped")
    server = _started_server()
    try:
        yield server
    finally:
        server.stop()


class Database:
    """The page's database: its user, password, name, and the URL with and without
    the password."""

    def __init__(self, server: PostgresServer, pgpass: Path):
        sql = _heredoc(_block("CREATE DATABASE"), "SQL")
        self.user = re.search(r"CREATE USER (\w+)", sql).group(1)
        self.password = re.search(r"PASSWORD '([^']+)'", sql).group(1)
        self.name = re.search(r"CREATE DATABASE (\w+)", sql).group(1)
        self.server, self.pgpass, self.sql = server, pgpass, sql

    def url(self, *, password: str | None = None, **kwargs) -> str:
        url = self.server.url(self.user, password or "PW", self.name, **kwargs)
        return url if password else url.replace(":PW@", "@")

    def env(self) -> dict:
        return {**os.environ, "PGPASSFILE": str(self.pgpass), "PYTHONHASHSEED": "0"}


def _on_this_server(text: str, server: PostgresServer, home: Path) -> str:
    return (text.replace("dbhost:5432", f"127.0.0.1:{server.port}")
            .replace("~/.pgpass", str(home / ".pgpass")))


@pytest.fixture(scope="module")
def hammer_db(postgres, tmp_path_factory) -> Database:
    """The user and database of the page's SQL, made with that SQL, and the page's
    ``~/.pgpass`` line, run in a home of its own."""
    home = tmp_path_factory.mktemp("home")
    database = Database(postgres, home / ".pgpass")
    postgres.psql(database.sql)
    line = next(x for x in _block("~/.pgpass").splitlines() if ".pgpass" in x
                and not x.startswith("pip"))
    subprocess.run(["bash", "-c", _on_this_server(line, postgres, home)], check=True)
    assert oct(database.pgpass.stat().st_mode & 0o777) == "0o600"
    return database


def _optuna():
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    return optuna


def _search_file(tmp_path: Path, text: str = SEARCH_FILE) -> Path:
    path = tmp_path / "small_search.yaml"
    path.write_text(text)
    return path


def _args(design: Path, store: Path, name: str, url: str, run_dir: Path, *extra: str):
    # a value with '?' or '=' (URL options) is quoted for Hydra, as the page says
    storage = f"study.optuna_storage='{url}'" if "?" in url else f"study.optuna_storage={url}"
    return ["study=optimize", f"study.design={design}", f"study.name={name}", storage,
            f"study.store_dir={store}", "study.n_jobs=1", "study.progress=false",
            f"hydra.run.dir={run_dir}", *extra]


def _hammerstudy(args, env, cwd, **kwargs) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "hammerstudy", *args], cwd=cwd, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            **kwargs)


# ------------------------------------------------------------------ two machines

def _page_command(db: Database, design: Path, store: Path) -> list[str]:
    """The page's ``study=optimize`` command on this server, with the test's study file
    and store."""
    block = _block("study=optimize")
    text = _on_this_server(block.replace("\\\n", " "), db.server, store)
    words = shlex.split(text.replace("$USER", "u"))
    assert words[:3] == ["python", "-m", "hammerstudy"], words
    out = []
    for word in words[3:]:
        key, _, _ = word.partition("=")
        if key == "study.design":
            word = f"study.design={design}"
        elif key == "study.store_dir":
            word = f"study.store_dir={store}"
        out.append(word)
    return out


def _waiting_for(engine, name: str) -> int:
    """How many connections wait for the storage lock ``name`` (PostgreSQL's view of a
    bigint advisory lock: its high and low 32 bits)."""
    import hashlib

    import sqlalchemy

    number = int.from_bytes(hashlib.blake2b(f"hammerstudy:{name}".encode(),
                                            digest_size=8).digest(), "big", signed=True)
    high, low = (number >> 32) & 0xFFFFFFFF, number & 0xFFFFFFFF
    with engine.connect() as connection:
        return connection.execute(sqlalchemy.text(
            "SELECT count(*) FROM pg_locks WHERE locktype = 'advisory' AND NOT granted "
            "AND classid::bigint = :high AND objid::bigint = :low AND objsubid = 1"),
            {"high": high, "low": low}).scalar()


@pytest.mark.slow
def test_two_searches_started_together_share_one_budget(hammer_db, tmp_path):
    """The page's command on two "machines" started at the same moment: they run the
    study's budget once between them, every trial number once, each trial a row of
    exactly one store (the one it names as owner), no trial left running; the front of
    both stores' rows is Optuna's front of the study and the front of the two fronts;
    and the password is nowhere in what they wrote."""
    import sqlalchemy

    from hammerstudy.study.search import storage_lock

    optuna = _optuna()
    design = _search_file(tmp_path)
    name = next(w for w in _page_command(hammer_db, design, tmp_path)
                if w.startswith("study.name=")).partition("=")[2]
    storage = hammer_db.url(password=hammer_db.password)
    engine = sqlalchemy.create_engine(storage)
    procs = {}
    # "at the same moment", whatever their start-up times on a loaded machine: the test
    # holds the study's lock until both wait for it, then lets them go
    try:
        with storage_lock(engine, f"study:{name}"):
            for machine in ("a", "b"):
                args = [*_page_command(hammer_db, design, tmp_path / machine / "studies"),
                        "study.n_jobs=1", "study.progress=false",
                        f"hydra.run.dir={tmp_path / machine / 'run'}"]
                procs[machine] = _hammerstudy(
                    args, {**hammer_db.env(), "HAMMERSTUDY_FAULTS": "slow@*"}, tmp_path,
                    start_new_session=True)
            deadline = time.monotonic() + 180
            while _waiting_for(engine, f"study:{name}") < 2:
                for machine, proc in procs.items():
                    assert proc.poll() is None, (machine, proc.communicate())
                assert time.monotonic() < deadline, "the two never waited for the lock"
                time.sleep(0.1)
        for machine, proc in procs.items():
            out, err = proc.communicate(timeout=300)
            assert proc.returncode == 0, f"machine {machine}: {err}"
    finally:
        for proc in procs.values():  # a failed check leaves no search running
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(timeout=60)
        engine.dispose()
    study = optuna.load_study(study_name=name, storage=hammer_db.url(password=hammer_db.password))
    trials = study.trials
    # the budget, once; every number once
    assert len(trials) == BUDGET, [(t.number, t.state, t.user_attrs) for t in trials]
    assert sorted(t.number for t in trials) == list(range(BUDGET))
    assert all(t.state in (optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.FAIL)
               for t in trials)
    assert sum(bool(t.user_attrs.get("hammerstudy.nominal")) for t in trials) == 1
    # each trial is a row of exactly the store it names
    frames, owners = {}, {}
    for machine in ("a", "b"):
        root = tmp_path / machine / "studies" / name
        owners[machine] = (root / OWNER_FILE).read_text().strip()
        frames[machine] = pd.read_parquet(root / "results.parquet")
        assert frames[machine]["sample_index"].is_unique
        ran = {t.number for t in trials if t.user_attrs["hammerstudy.store"] == owners[machine]}
        assert set(frames[machine]["sample_index"]) == ran, machine
        assert ran, f"machine {machine} ran no trial: the two did not share the study"
    assert owners["a"] != owners["b"]
    rows = pd.concat(frames.values(), ignore_index=True)
    assert sorted(rows["sample_index"]) == list(range(BUDGET))
    by_number = rows.set_index("sample_index")
    for t in trials:
        if t.state == optuna.trial.TrialState.COMPLETE:
            assert t.values == [by_number.loc[t.number, "handle_acc_hw_rms_m_s2"],
                                by_number.loc[t.number, "blow_energy_j"]]
    # the fronts: of all rows = Optuna's = of the two machines' fronts
    from hammerstudy.study.search import pareto_front
    from hammerstudy.study.study_file import load_study_file

    study_file = load_study_file(str(design))
    front = pareto_front(rows, study_file)
    assert len(front) >= 1
    optuna_front = {by_number.loc[t.number, "run_id"] for t in study.best_trials}
    assert set(front["run_id"]) == optuna_front
    fronts = []
    for machine in ("a", "b"):  # each machine's report: the front of its own trials
        local = pareto_front(frames[machine], study_file)
        report = pd.read_csv(tmp_path / machine / "studies" / name / "pareto.csv")
        assert set(report["run_id"]) == set(local["run_id"])
        fronts.append(local)
    assert set(pareto_front(pd.concat(fronts), study_file)["run_id"]) == set(front["run_id"])
    # the page's report script, run where the machines' directories are side by side
    script = _heredoc(_block("pareto_front"), "EOF")
    script = script.replace("*/opt-shared/", f"*/studies/{name}/").replace(
        'load_study_file("design_optimization")', f'load_study_file("{design}")')
    done = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    merged = pd.read_csv(tmp_path / "pareto-all.csv")
    assert set(merged["run_id"]) == set(front["run_id"])
    # the password (in ~/.pgpass only) is nowhere in the stores, runs or reports
    for path in tmp_path.rglob("*"):
        if path.is_file() and path != hammer_db.pgpass:
            assert hammer_db.password.encode() not in path.read_bytes(), path


# ------------------------------------------------------------------ kill and resume

@pytest.mark.slow
def test_a_search_killed_mid_batch_resumes_against_postgres(hammer_db, tmp_path):
    """As tests/test_search.py's SQLite check: SIGKILL to the whole process group while
    trials run and rows are stored; the rerun reconciles the trials left running (stored
    outcome, or failed as lost), runs the budget of finished trials and moves its
    sampler on."""
    optuna = _optuna()
    design = _search_file(tmp_path, SEARCH_FILE.replace("batch: 2,", "batch: 4,"))
    url = hammer_db.url()
    storage = hammer_db.url(password=hammer_db.password)
    args = _args(design, tmp_path / "s", "killed", url, tmp_path / "run")
    proc = subprocess.Popen([sys.executable, "-m", "hammerstudy", *args], cwd=tmp_path,
                            env={**hammer_db.env(), "HAMMERSTUDY_FAULTS": "slow@*"},
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)

    def running_after_a_stored_row() -> bool:
        if not list(tmp_path.glob("s/killed/parts/part-*.parquet")):
            return False
        try:
            trials = optuna.load_study(study_name="killed", storage=storage).trials
        except KeyError:
            return False
        return any(t.state == optuna.trial.TrialState.RUNNING for t in trials)

    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and not running_after_a_stored_row():
            assert proc.poll() is None, "the search ended before it could be killed"
            time.sleep(0.05)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=60)
    killed = optuna.load_study(study_name="killed", storage=storage)
    before = len(killed.trials)
    left_running = [t.number for t in killed.trials
                    if t.state == optuna.trial.TrialState.RUNNING]
    assert left_running, "the kill fell between two rounds: nothing to reconcile"
    again = _hammerstudy(args, hammer_db.env(), tmp_path)
    out, err = again.communicate(timeout=300)
    assert again.returncode == 0, err
    study = optuna.load_study(study_name="killed", storage=storage)
    states = optuna.trial.TrialState
    assert not [t for t in study.trials if t.state == states.RUNNING]
    lost = [t for t in study.trials if t.user_attrs.get("hammerstudy.lost")]
    assert all(t.state == states.FAIL for t in lost)
    assert len(study.trials) - len(lost) == BUDGET
    frame = pd.read_parquet(tmp_path / "s" / "killed" / "results.parquet")
    assert frame["sample_index"].is_unique
    stored = set(frame["sample_index"])
    assert stored == {t.number for t in study.trials if t not in lost}
    for number in left_running:
        assert (number in stored) != bool(study.trials[number].user_attrs.get(
            "hammerstudy.lost"))
    assert study.trials[before].params != study.trials[1].params


@pytest.mark.slow
def test_a_killed_holder_of_the_study_lock_blocks_nobody(hammer_db, tmp_path):
    """The lock that makes a round's count-and-ask one step is the database's: a
    process killed (SIGKILL) while it holds it leaves no lock behind."""
    import sqlalchemy

    from hammerstudy.study.search import storage_lock

    url = hammer_db.url(password=hammer_db.password)
    holder = subprocess.Popen(
        [sys.executable, "-c",
         "import sqlalchemy, sys, time\n"
         "from hammerstudy.study.search import storage_lock\n"
         f"engine = sqlalchemy.create_engine({url!r})\n"
         "with storage_lock(engine, 'study:held'):\n"
         "    print('held', flush=True)\n"
         "    time.sleep(600)\n"],
        stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        engine = sqlalchemy.create_engine(url)
        with engine.connect() as connection:  # held: another connection cannot take it
            key = connection.execute(sqlalchemy.text(
                "SELECT count(*) FROM pg_locks WHERE locktype = 'advisory'")).scalar()
        assert key == 1
        holder.send_signal(signal.SIGKILL)
        holder.wait(timeout=30)
        start = time.monotonic()
        with storage_lock(engine, "study:held"):
            pass
        assert time.monotonic() - start < 10
        engine.dispose()
    finally:
        holder.kill()
        holder.wait(timeout=30)


# ------------------------------------------------------------------ the database lost

@pytest.mark.slow
def test_the_database_lost_mid_search_ends_in_one_line_and_resumes(tmp_path):
    """The server stops at once (a crash) while a search runs: the command ends in one
    line saying what is kept and how to resume, exit 2, no traceback; with the server
    back, the same command completes the budget, every trial once."""
    if os.environ.get("HAMMERSTUDY_NO_POSTGRES") == "1" and not IN_CI:
        pytest.skip("HAMMERSTUDY_NO_POSTGRES=1: the PostgreSQL tests are skipped")
    optuna = _optuna()
    server = _started_server()
    try:
        server.psql("CREATE USER lost PASSWORD 'lost-pw-1'; CREATE DATABASE lost OWNER lost;")
        url = server.url("lost", "lost-pw-1", "lost")
        design = _search_file(tmp_path, SEARCH_FILE.replace("trials: 8,", "trials: 4,"))
        args = _args(design, tmp_path / "s", "lost", url, tmp_path / "run")
        env = {**os.environ, "HAMMERSTUDY_FAULTS": "slow@*"}
        proc = _hammerstudy(args, env, tmp_path)
        deadline = time.monotonic() + 120
        while not list(tmp_path.glob("s/lost/parts/part-*.parquet")):
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline
            time.sleep(0.05)
        server.halt()
        out, err = proc.communicate(timeout=300)
        lines = err.strip().splitlines()
        assert proc.returncode == 2, err
        assert len(lines) == 1 and "Traceback" not in err, err
        assert lines[0].startswith("hammerstudy: error: lost the Optuna storage "
                                   "'postgresql+psycopg://lost:***@127.0.0.1"), lines[0]
        assert "run the same command to resume" in lines[0]
        assert "lost-pw-1" not in out + err
        server.restart()
        again = _hammerstudy(args, env, tmp_path)
        out, err = again.communicate(timeout=300)
        assert again.returncode == 0, err
        study = optuna.load_study(study_name="lost", storage=url)
        lost = [t for t in study.trials if t.user_attrs.get("hammerstudy.lost")]
        assert not [t for t in study.trials if t.state == optuna.trial.TrialState.RUNNING]
        assert len(study.trials) - len(lost) == 4
        frame = pd.read_parquet(tmp_path / "s" / "lost" / "results.parquet")
        assert frame["sample_index"].is_unique
        assert set(frame["sample_index"]) == {t.number for t in study.trials
                                              if t not in lost}
        # a password in the URL: hidden in the store (Hydra's run directory keeps the
        # command line: the page says to use ~/.pgpass)
        for path in (tmp_path / "s").rglob("*"):
            assert not path.is_file() or b"lost-pw-1" not in path.read_bytes(), path
        assert "postgresql+psycopg://lost:***@" in (tmp_path / "s" / "lost" /
                                                     "report.md").read_text()
    finally:
        server.stop()


# ------------------------------------------------------------------ bad URLs

@pytest.fixture
def silent_port():
    """A loopback port that accepts TCP connections and never answers (a server that
    hangs, or a firewall that lets the handshake through)."""
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        sock.listen(8)
        yield sock.getsockname()[1]


SECRET = "s3cret-Not-This-One"


@pytest.mark.slow
def test_a_wrong_password_is_one_line_exit_2_and_stores_nothing(hammer_db, tmp_path):
    """The command line: one line naming the URL with the password as ***, the server's
    reason and what to check; exit code 2, no traceback, the password nowhere, nothing
    stored that a later collect would take for a result."""
    url = hammer_db.url(password=SECRET)
    proc = _hammerstudy(_args(_search_file(tmp_path), tmp_path / "s", "bad", url,
                              tmp_path / "run"), {**os.environ, "PGPASSFILE": os.devnull},
                        tmp_path)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 2, (out, err)
    (line,) = err.strip().splitlines()
    assert "Traceback" not in out + err and SECRET not in out + err
    shown = url.replace(f":{SECRET}@", ":***@")
    assert line == (f"hammerstudy: error: study.optuna_storage = {shown!r} cannot be opened: "
                    f'connection failed: connection to server at "127.0.0.1", port '
                    f"{hammer_db.server.port} failed: password authentication failed for "
                    f'user "{hammer_db.user}"; check the user name and password in the URL')
    assert not list(tmp_path.rglob("*.parquet"))
    assert not (tmp_path / "s" / "bad" / OWNER_FILE).exists()


def test_an_override_that_hydra_cannot_read_does_not_repeat_the_password():
    """A URL with options (``?connect_timeout=5``) must be quoted for Hydra; the line
    that says so shows the password as ***."""
    from hammerstudy.app.errors import check_override_syntax

    with pytest.raises(ValueError) as raised:
        check_override_syntax(f"study.optuna_storage=postgresql+psycopg://u:{SECRET}@h:5/d"
                              "?connect_timeout=5")
    assert SECRET not in str(raised.value) and "u:***@h:5/d" in str(raised.value)
    check_override_syntax(f"study.optuna_storage='postgresql+psycopg://u:{SECRET}@h:5/d"
                          "?connect_timeout=5'")  # quoted: readable


@pytest.mark.parametrize("what", ["host", "database", "port", "silent", "driver", "text"])
def test_a_bad_storage_url_is_one_line_with_the_password_hidden(hammer_db, what,
                                                                silent_port):
    """What the command line prints (its precheck calls :func:`open_storage`, whose
    ValueError is the line): a wrong host, database name or port, a server that never
    answers, a driver that is not installed (``postgresql+psycopg2://``, the old
    recipe's), a value that is no URL. One line, the password hidden, the reason and
    what to check, within the connection timeout."""
    import importlib.util

    from hammerstudy.study.search import open_storage

    db = hammer_db
    url, reason = {
        "host": (db.url(password=SECRET, host="no-such-host.invalid"),
                 "failed to resolve host 'no-such-host.invalid'"),
        "database": (db.server.url(db.user, db.password, "no_such_db"),
                     'database "no_such_db" does not exist; check the name'),
        "port": (db.url(password=SECRET, port=1), "Connection refused"),
        "silent": (db.url(password=SECRET, port=silent_port) + "?connect_timeout=2",
                   "timeout expired"),
        "driver": (db.url(password=SECRET).replace("+psycopg:", "+psycopg2:"),
                   "No module named 'psycopg2'; install that database driver, or use "
                   "the one hammerstudy's postgres extra installs: postgresql+psycopg://"),
        "text": (f"postgresql+psycopg://u:{SECRET}@host:port/x", "is not a database URL"),
    }[what]
    if what == "driver" and importlib.util.find_spec("psycopg2") is not None:
        pytest.skip("psycopg2 is installed here: postgresql+psycopg2:// has its driver")
    secret = db.password if what == "database" else SECRET
    start = time.monotonic()
    with pytest.raises(ValueError) as raised:
        open_storage(url)
    line = str(raised.value)
    assert time.monotonic() - start < 30
    assert "\n" not in line and secret not in line, line
    assert line.startswith(f"study.optuna_storage = {url.replace(secret, '***')!r} "), line
    assert reason in line, line
    assert "check" in line or "install" in line or "write" in line, line


def test_the_postgres_extra_is_in_the_dev_extra():
    """The page's ``pip install -e ".[postgres]"`` installs the driver CI installs with
    the dev extra (CI runs these tests with it)."""
    import tomllib

    extras = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"][
        "optional-dependencies"]
    assert extras["postgres"] and all(r in extras["dev"] for r in extras["postgres"])
    assert any(r.startswith("psycopg[binary]") for r in extras["postgres"])
    assert 'pip install -e ".[postgres]"' in _section()


def test_safe_url_hides_the_password_even_of_a_url_it_cannot_parse():
    from hammerstudy.study.search import safe_url

    assert safe_url("postgresql+psycopg://u:p%40ss@h:5/d") == "postgresql+psycopg://u:***@h:5/d"
    assert "hunter2" not in safe_url("postgresql+psycopg://u:hunter2@h:notaport/d")
