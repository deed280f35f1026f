"""``study=optimize``: a multi-objective design search with Optuna inside one job.

The study file names the objectives, the constraints, the factors and the sampler
(``docs/studies.md``). Trials are asked from Optuna in rounds of ``search.batch`` (a
fixed number, so the search is the same whatever the number of workers), their rows run
on the design workers (:func:`hammerstudy.study.runner.run_design`, each row applied to
the composed case), stored in the run store like any design row (``sample_index`` =
trial number) and told back to Optuna. The trials live in an Optuna storage: an SQLite
database inside the store directory (``optuna.db``), or ``study.optuna_storage`` (any
RDB URL, e.g. PostgreSQL, so that several machines share one search). Killing the job
and running it again resumes: a trial a killed job left running gets its stored row's
outcome where its run finished, else it is failed, marked lost and replaced by a new
trial; the new sampler's seed moves on by the number of stored trials, so that it does
not propose the first trials again.

The nominal design (every factor at the case's own value) is the first trial, so the
front can be read against it.
"""

from __future__ import annotations

import contextlib
import fcntl
import functools
import hashlib
import json
import logging
import math
import re
import uuid
import zlib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from ..sim.case import Case
from .design import Factor, row_overrides
from .search_spec import SearchSpec
from .session import StudySession, evaluate_row
from .settings import StudySettings
from .store import RunStore
from .study_file import StudyFile, typed_row

__all__ = ["SearchRun", "StorageLost", "run_search", "pareto_front", "sampler_of",
           "import_optuna", "open_storage", "safe_url", "storage_lock", "OPTUNA_FILE"]

log = logging.getLogger("hammerstudy")

#: The Optuna database inside the store directory.
OPTUNA_FILE = "optuna.db"
#: A random id written once into the store: who ran a trial in a shared storage. It
#: moves with the store directory, not with the host (a requeued job lands elsewhere).
OWNER_FILE = ".search-owner"
#: Trial user attributes: the store that ran a trial, a trial lost to a kill, and the
#: nominal design.
OWNER_ATTR = "hammerstudy.store"
LOST_ATTR = "hammerstudy.lost"
NOMINAL_ATTR = "hammerstudy.nominal"


def import_optuna():
    """Optuna, imported when a search starts (it costs ~0.5 s), its per-trial log off."""
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    return optuna


@dataclass
class SearchRun:
    """A search that has run: its store, the Optuna study, the rows (one per trial)."""

    study_id: str
    root: Path
    study_file: StudyFile
    factors: list[Factor]
    storage_url: str
    frame: pd.DataFrame
    #: the trial that ran the nominal design (None if it is not in the store)
    nominal_index: int | None = None


class StorageLost(ValueError):
    """The Optuna storage stopped answering mid-search (the database server went away,
    the network dropped). The rows stored before stay valid; the message says how to
    resume."""

    def __init__(self, url: str, error: BaseException, stored: int | str, total: int,
                 root: Path) -> None:
        super().__init__(
            f"lost the Optuna storage {safe_url(url)!r} ({storage_reason(error, url)}): "
            f"{stored} of {total} trials stored in {root} are kept; when the database "
            "answers again, run the same command to resume")


def _storage_errors() -> tuple[type[BaseException], ...]:
    import optuna
    import sqlalchemy.exc

    return (optuna.exceptions.StorageInternalError, sqlalchemy.exc.SQLAlchemyError)


def _storage_url(settings: StudySettings, root: Path) -> str:
    return settings.optuna_storage or f"sqlite:///{(root / OPTUNA_FILE).resolve()}"


#: Seconds to wait for a PostgreSQL server that does not answer (a wrong host that drops
#: packets would otherwise hang the command), unless the URL sets ``connect_timeout``.
CONNECT_TIMEOUT_S = 20


def _engine_kwargs(url: str) -> dict:
    """SQLAlchemy engine options for a server database: ``pool_pre_ping`` (a connection
    left idle over a long batch may have been closed by the server, a proxy or a
    firewall) and, for PostgreSQL, a connection timeout."""
    from sqlalchemy.engine import make_url

    parsed = make_url(url)
    if parsed.get_backend_name() == "sqlite":
        return {}
    kwargs: dict = {"pool_pre_ping": True}
    if parsed.get_backend_name() == "postgresql" and "connect_timeout" not in parsed.query:
        kwargs["connect_args"] = {"connect_timeout": CONNECT_TIMEOUT_S}
    return kwargs


def open_storage(url: str, *, shared: bool = True):
    """The Optuna storage at ``url``; a one-line ValueError, the password hidden, when it
    cannot be opened. Processes starting at once on a new ``shared`` database take turns
    to create Optuna's tables (each would create them: optuna/optuna#1092)."""
    optuna = import_optuna()
    import sqlalchemy

    where = f"study.optuna_storage = {safe_url(url)!r}"
    try:
        kwargs = _engine_kwargs(url)
    except Exception as error:  # noqa: BLE001 - SQLAlchemy's URL parser raises many kinds
        raise ValueError(f"{where} is not a database URL ({storage_reason(error, url)}): "
                         "write dialect+driver://user:password@host:port/database, e.g. "
                         "postgresql+psycopg://hammer:PASSWORD@dbhost/hammer") from None
    try:
        engine = sqlalchemy.create_engine(url, poolclass=sqlalchemy.pool.NullPool, **kwargs)
        try:
            with storage_lock(engine, "schema") if shared else contextlib.nullcontext():
                return optuna.storages.RDBStorage(url, engine_kwargs=kwargs)
        finally:
            engine.dispose()
    except Exception as error:  # noqa: BLE001 - SQLAlchemy and the drivers raise many kinds
        raise ValueError(f"{where} cannot be opened: {storage_reason(error, url)}") from None


#: What to check, by what the driver says (the first match is given).
_HINTS = (
    ("No module named", "install that database driver, or use the one hammerstudy's "
                        "postgres extra installs: postgresql+psycopg://... with "
                        "pip install 'psycopg[binary]'"),
    ("password authentication failed", "check the user name and password in the URL"),
    ("does not exist", "check the name, or create it on the server first"),
    ("resolve host", "check the host name"),
    ("Connection refused", "check the host and port, and that the server listens there"),
    ("timeout expired", "check the host and port, and that a firewall lets this machine "
                        "reach the server"),
)


def storage_reason(error: BaseException, url: str) -> str:
    """The driver's own reason for ``error`` on one line, any password of ``url`` hidden,
    with what to check."""
    inner = error
    for _ in range(8):  # optuna wraps SQLAlchemy's error, which wraps the driver's
        nested = getattr(inner, "orig", None) or inner.__cause__
        if not isinstance(nested, BaseException):
            break
        inner = nested
    lines = [" ".join(line.split()) for line in str(inner).splitlines()]
    text = "; ".join(line for line in lines
                     if line and not line.startswith("(Background on this error")) \
        or type(inner).__name__
    text = text.replace("FATAL: ", "")
    password = _password_of(url)
    if password:
        text = text.replace(password, "***")
    hint = next((h for key, h in _HINTS if key in text), None)
    return f"{text}; {hint}" if hint else text


def _password_of(url: str) -> str | None:
    try:
        from sqlalchemy.engine import make_url

        return make_url(url).password
    except Exception:  # noqa: BLE001 - not a URL: the pattern below hides it in safe_url
        match = _USERINFO.search(url)
        return match.group(2) if match else None


#: ``scheme://user:password@``: the part of a URL :func:`safe_url` hides when SQLAlchemy
#: cannot parse it.
_USERINFO = re.compile(r"(://[^:/@\s]*:)([^@\s]*)@")


def safe_url(url: str) -> str:
    """``url`` with its password hidden (for reports and messages)."""
    try:
        from sqlalchemy.engine import make_url

        return make_url(url).render_as_string(hide_password=True)
    except Exception:  # noqa: BLE001 - not a URL SQLAlchemy can parse: hide what may be
        return _USERINFO.sub(r"\1***@", url)


@contextlib.contextmanager
def storage_lock(engine, name: str):
    """Hold a lock named ``name`` among every process sharing the database of
    ``engine``: PostgreSQL's advisory lock, MySQL's GET_LOCK, for SQLite an flock on a
    file beside the database. The database (or the kernel) releases it when its holder
    dies, so a job killed while holding it blocks nobody. A database of another kind
    gets no lock."""
    backend = engine.dialect.name
    key = f"hammerstudy:{name}"
    if backend == "sqlite":
        database = engine.url.database
        if not database or database == ":memory:":
            yield
            return
        try:
            handle = open(f"{database}.hammerstudy-lock", "a")  # noqa: SIM115
        except OSError:  # the directory is not there: RDBStorage says why
            yield
            return
        with handle:
            fcntl.flock(handle, fcntl.LOCK_EX)
            yield
        return
    if backend == "postgresql":
        number = int.from_bytes(hashlib.blake2b(key.encode(), digest_size=8).digest(),
                                "big", signed=True)
        take, give = "SELECT pg_advisory_lock(:k)", "SELECT pg_advisory_unlock(:k)"
        args: dict = {"k": number}
    elif backend in ("mysql", "mariadb"):
        take, give = "SELECT GET_LOCK(:k, -1)", "SELECT RELEASE_LOCK(:k)"
        args = {"k": hashlib.blake2b(key.encode(), digest_size=24).hexdigest()}
    else:
        yield
        return
    from sqlalchemy import text

    with engine.connect() as connection:
        connection.execute(text(take), args)
        connection.commit()  # a session lock: it outlives the transaction
        try:
            yield
        finally:
            try:
                connection.execute(text(give), args)
                connection.commit()
            except Exception:  # noqa: BLE001 - the connection died, and its lock with it
                log.debug("storage lock %s: released with its lost connection", name)


def sampler_of(spec: SearchSpec, seed: int | None = None):
    """The Optuna sampler the study file names (seeded with ``seed``, by default the
    file's); constrained samplers read the violations each trial records with
    ``Trial.set_constraint``."""
    optuna = import_optuna()
    seed = spec.seed if seed is None else seed
    if spec.sampler == "nsga2":
        return optuna.samplers.NSGAIISampler(seed=seed, population_size=spec.population)
    if spec.sampler == "tpe":
        return optuna.samplers.TPESampler(seed=seed, multivariate=True)
    if spec.sampler == "qmc":
        return optuna.samplers.QMCSampler(seed=seed, scramble=True)
    return optuna.samplers.RandomSampler(seed=seed)


def _suggest(trial, factors: Sequence[Factor], case: Case) -> dict[str, float]:
    row = {}
    for f in factors:
        if case.field_type(f.name) is int:
            row[f.name] = float(trial.suggest_int(f.name, math.ceil(f.low), math.floor(f.high),
                                                  log=f.scale == "log"))
        else:
            row[f.name] = trial.suggest_float(f.name, f.low, f.high, log=f.scale == "log")
    return row


def _outcome(record: dict, study_file: StudyFile):
    """(objective values, constraint violations) of a stored row, or None (failed)."""
    if record.get("status") == "failed":
        return None
    values = []
    for objective in study_file.objectives:
        value = record.get(objective.metric)
        if value is None or not isinstance(value, int | float) or not math.isfinite(value):
            return None
        values.append(float(value))
    violations = {c.text: min(c.violation(record), 1e12) for c in study_file.constraints}
    return values, violations


def _tell(study, trial, record: dict, study_file: StudyFile) -> None:
    """Tell Optuna a trial's outcome, its constraint violations (≤ 0 is feasible)
    set on the trial first so that the sampler ranks infeasible designs last."""
    optuna = import_optuna()
    outcome = _outcome(record, study_file)
    if outcome is None:
        study.tell(trial, state=optuna.trial.TrialState.FAIL)
        return
    values, violations = outcome
    for name, violation in violations.items():
        trial.set_constraint(name, violation)
    study.tell(trial, values)


def run_search(
    case: Case,
    settings: StudySettings,
    study_file: StudyFile,
    factors: list[Factor],
    *,
    study_id: str,
    base_overrides: Sequence[str],
    group_choices: dict[str, str],
    resume: bool,
    force: bool,
    config_yaml: str | None = None,
) -> SearchRun:
    """Run (or resume) the search of ``study_file`` around ``case``."""
    optuna = import_optuna()
    # the resolved configuration goes into every part: not the storage URL's password
    config_yaml = _USERINFO.sub(r"\1***@", config_yaml) if config_yaml else config_yaml
    session = StudySession.open(settings, study_id, group_choices=group_choices,
                                config_yaml=config_yaml)
    root, store = session.root, session.store
    url = _storage_url(settings, root)
    shared = bool(settings.optuna_storage)
    storage = open_storage(url, shared=shared)

    def one_at_a_time():
        """The study's lock: processes sharing it set it up, and count and ask each
        round's trials, one at a time (else two could both take the last trials, or
        both queue the nominal design)."""
        return storage_lock(storage.engine, f"study:{study_id}") if shared \
            else contextlib.nullcontext()

    trials = settings.trials or study_file.search.trials
    owner = _store_owner(root)
    try:
        with one_at_a_time():
            if force or not resume:
                try:
                    optuna.delete_study(study_name=study_id, storage=storage)
                except KeyError:
                    pass
                _discard_rows(store)  # trial numbers restart: old rows would be taken for new
            study = optuna.create_study(
                study_name=study_id, storage=storage, load_if_exists=True,
                directions=[o.direction for o in study_file.objectives],
            )
            # the store's own optuna.db is this store's alone: every trial left running
            # is ours
            _reconcile_killed_trials(study, session, study_file, owner if shared else None)
            study.sampler = sampler_of(
                study_file.search, seed=_resumed_seed(study_file.search, study, owner, shared))
            if _nominal_trial(study) is None:  # a fresh study, or its nominal trial was lost
                study.enqueue_trial({f.name: case.numeric(f.name) for f in factors},
                                    user_attrs={NOMINAL_ATTR: True})
    except _storage_errors() as error:
        raise StorageLost(url, error, len(session.stored_indices()), trials, root) from None
    done = _trials_done(study)
    if done:
        log.info("study %s: resuming, %d of %d trials done", study_id, done, trials)
    evaluate = functools.partial(evaluate_row, base_case=case, base_overrides=tuple(base_overrides),
                                 study_id=study_id, group_choices=group_choices)
    try:
        with session.guard(total=trials, stored=lambda: _trials_done(study), unit="trials"):
            while True:
                with one_at_a_time():
                    # counted afresh each round: other machines sharing the study add trials
                    done, running = _trials_taken(study)
                    left = trials - done - running
                    if left <= 0:
                        break
                    batch = []
                    for _ in range(min(study_file.search.batch, left)):
                        trial = study.ask()
                        trial.set_user_attr(OWNER_ATTR, owner)  # at once: a kill may come next
                        batch.append(trial)
                rows = [_suggest(t, factors, case) for t in batch]
                numbers = [t.number for t in batch]

                def overrides_of(index: int, rows=rows, numbers=numbers) -> list[str]:
                    row = rows[numbers.index(index)]
                    return [*base_overrides, *row_overrides(typed_row(case, row))]

                records = session.run(
                    rows, evaluate, sample_indices=numbers, overrides_of=overrides_of,
                    desc=f"{study_id} trials {done + 1}-{done + len(batch)} of {trials}")
                for trial, record in zip(batch, records, strict=True):
                    _tell(study, trial, record, study_file)
            frame = session.collect()
    except _storage_errors() as error:
        raise StorageLost(url, error, len(session.stored_indices()), trials, root) from None
    nominal = _nominal_trial(study)
    if nominal is not None and (frame.empty or nominal not in set(frame["sample_index"])):
        nominal = None  # run by another store sharing the storage: not one of these rows
    return SearchRun(study_id, root, study_file, factors, url, frame, nominal)


def _store_owner(root: Path) -> str:
    """The store's id in a shared storage (:data:`OWNER_FILE`, made on first use)."""
    path = root / OWNER_FILE
    try:
        return path.read_text().strip()
    except FileNotFoundError:
        owner = uuid.uuid4().hex
        path.write_text(owner + "\n")
        return owner


def _resumed_seed(spec: SearchSpec, study, owner: str, shared: bool) -> int:
    """The sampler's seed on a (re)start: the file's, moved on by the trials already in
    the study (the same seed again would propose the first trials again) and, in a
    shared storage, by the store. Not for ``qmc``: the QMC sampler keeps its place in
    its sequence in the study itself, and every process of one QMC study must use the
    same seed."""
    if spec.sampler == "qmc":
        return spec.seed
    seed = spec.seed + len(study.trials)
    if shared:
        seed += zlib.crc32(owner.encode())
    return seed % 2**32


def _nominal_trial(study) -> int | None:
    """The number of the trial that runs (or ran) the nominal design; None when there is
    none, or it was lost to a kill before its run was stored."""
    trials = study.get_trials(deepcopy=False)
    for trial in trials:
        if trial.user_attrs.get(NOMINAL_ATTR) and not trial.user_attrs.get(LOST_ATTR):
            return trial.number
    if trials and not any(t.user_attrs.get(NOMINAL_ATTR) for t in trials) \
            and not trials[0].user_attrs.get(LOST_ATTR):
        return 0  # a study from before the attribute: trial 0 was the nominal design
    return None


def _trials_taken(study) -> tuple[int, int]:
    """``(done, running)``: the trials finished (:func:`_trials_done`) and those running
    now (in a shared storage, also other machines'), counted from one read of the
    study. Two reads would let another machine's trial finish between them (its tell
    needs no lock) and be counted in neither, so one trial too many would be asked."""
    trials = study.get_trials(deepcopy=False)
    running = import_optuna().trial.TrialState.RUNNING
    return _done_of(trials), sum(t.state == running for t in trials)


def _discard_rows(store: RunStore) -> None:
    """Remove a search's stored rows (``force=true`` / ``resume=false``)."""
    for path in [*store.part_paths(), store.results_path]:
        path.unlink(missing_ok=True)


def _reconcile_killed_trials(study, session: StudySession, study_file: StudyFile,
                             owner: str | None) -> None:
    """Trials a killed job of this store left running: told the outcome of their stored
    row where the run finished before the kill, else failed and marked lost (not counted,
    so a new trial replaces them). ``owner`` None: every running trial is this store's
    (its own optuna.db); else only those with this owner are (a shared storage), and
    other machines' trials are left alone."""
    optuna = import_optuna()
    running = [t for t in study.get_trials(deepcopy=False,
                                           states=(optuna.trial.TrialState.RUNNING,))
               if owner is None or t.user_attrs.get(OWNER_ATTR) == owner]
    if not running:
        return
    stored = {int(r["sample_index"]): r for r in session.frame().to_dict("records")}
    for frozen in running:
        trial = optuna.trial.Trial(study, frozen._trial_id)  # to set its attributes
        if frozen.number in stored:
            _tell(study, trial, stored[frozen.number], study_file)
        else:
            trial.set_user_attr(LOST_ATTR, True)
            study.tell(trial, state=optuna.trial.TrialState.FAIL)


def _trials_done(study) -> int:
    """Finished trials: complete, or failed with a run (not lost to a kill)."""
    return _done_of(study.get_trials(deepcopy=False))


def _done_of(trials) -> int:
    states = import_optuna().trial.TrialState
    return sum(t.state == states.COMPLETE or (t.state == states.FAIL
                                               and not t.user_attrs.get(LOST_ATTR))
               for t in trials)


def pareto_front(frame: pd.DataFrame, study_file: StudyFile) -> pd.DataFrame:
    """The feasible, non-dominated rows of a search (every objective as the study file
    directs), each design once (its first trial), sorted by the first objective."""
    if frame.empty:
        return frame
    feasible = frame[frame["status"] != "failed"].copy()
    for constraint in study_file.constraints:
        feasible = feasible[[constraint.holds(r) for r in feasible.to_dict("records")]]
    if feasible.empty:
        return feasible
    signs = np.array([1.0 if o.direction == "minimize" else -1.0
                      for o in study_file.objectives])
    values = feasible[[o.metric for o in study_file.objectives]].to_numpy(float) * signs
    finite = np.isfinite(values).all(axis=1)  # what Optuna was told was a failure
    feasible, values = feasible[finite], values[finite]
    keep = np.ones(len(values), dtype=bool)
    for i in range(len(values)):
        dominated = np.all(values <= values[i], axis=1) & np.any(values < values[i], axis=1)
        keep[i] = not dominated.any()
    front = feasible[keep]
    # a sampler may propose a design again: the same run (run id), listed once
    if "run_id" in front.columns:
        front = front.sort_values("sample_index").drop_duplicates("run_id")
    return front.sort_values(study_file.objectives[0].metric).reset_index(drop=True)


def designs_of(front: pd.DataFrame) -> list[list[str]]:
    """The override strings that re-run each row of ``front``."""
    return [json.loads(text) for text in front["overrides"]]
