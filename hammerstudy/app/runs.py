"""Browse stored runs and export them to MLflow: ``python -m hammerstudy.app.runs COMMAND``.

``list [DIR]``
    every run store under DIR (default ``outputs/``), one line each: kind, date, rows,
    counts by status, regime and orbit, git revision, path; oldest first.
``show RUN_ID|DIR [--store DIR]``
    one run (a run id, or a unique prefix of at least 6 hex digits, searched in the
    stores under ``outputs/``; or a single-run directory) with its config by group and
    unit, metrics with labels and units, outcome and provenance; a store of several
    runs (a study or a sweep) as a summary. A run id stored in several stores (the same
    configuration run twice) is the latest successful row, and a line on stderr says
    which and where the others are; ``--store DIR`` takes it from that store.
``diff A B [--store DIR [--store DIR]]``
    two runs (ids or single-run directories): the config values that differ, with
    units, and each metric's change in %, largest first. ``--store`` once chooses the
    store of both run ids, twice the store of A and of B.
``export --mlflow URI DIR``
    every row of the stores under DIR as one MLflow run (needs the ``mlflow`` extra),
    see :func:`export_to_mlflow`.

Bad input (a missing directory, an unreadable or foreign Parquet file, an unknown or
ambiguous run id, a bad tracking URI) ends with one line on stderr,
``hammerstudy runs: error: ...``, and exit code 2.

MLflow export
-------------
Each row becomes one run in the experiment named after its study id (``--experiment
NAME``: all of them in NAME):

* params: every ``cfg.*`` value, keyed by its config path without ``cfg.``, list
  items with a dotted index because MLflow keys cannot hold brackets:
  ``cfg.tool.speed_bpm`` -> ``tool.speed_bpm``, ``cfg.hav.masses_kg[0]`` ->
  ``hav.masses_kg.0`` (:func:`param_key`; :func:`column_of_param` maps back, as no
  config field name is a number). Values as text: numbers by ``repr`` (``float()``
  reads them back exactly), flags ``true`` / ``false``.
* metrics: every finite metric column, plus ``wall_time_s`` and the integrator
  statistics ``stat.*``, at step 0 and the row's ``finished_at``.
* tags: ``status``, ``regime``, ``orbit``, ``study_id``, ``run_id`` (the hammerstudy
  run id), ``sample_index``, ``git_revision``, ``git_dirty``, ``version``,
  ``finished_at``, ``store``, ``kind``, ``overrides``, ``group.<g>`` and, for failed
  rows, ``error`` and ``error_kind``; the run ends ``FINISHED`` (``FAILED`` for a
  failed row).
* artifact: ``run.rrd`` beside a single-run store.

Idempotent: each exported run carries ``hammerstudy.key`` = ``<study id>/<sample
index>/<run id>``; a row whose key is already in the experiment is skipped, unless the
store now holds a newer attempt of it (a failed run rerun successfully), which then
replaces the old MLflow run (deleted). A run left half-written by an interrupted
export has no key and is deleted and written again.

Tracking URIs: ``sqlite:///relative.db`` or ``sqlite:////absolute/path.db`` (artifacts
in ``mlartifacts/`` beside the database), ``file:/path/mlruns`` or a bare directory
path. MLflow 3 keeps its file store in maintenance mode and refuses it unless
``MLFLOW_ALLOW_FILE_STORE=true``; asking for a ``file:`` URI here is taken as that
opt-in (for this process only). ``sqlite:`` is the recommended backend. MLflow's
telemetry is switched off for the export (``MLFLOW_DISABLE_TELEMETRY``) unless set.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import sys
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, NoReturn
from urllib.parse import unquote, urlparse

import pandas as pd

if TYPE_CHECKING:
    from ..report.runs import Run, Store

# The browser (report.runs: pandas, pyarrow, the store) is imported by each command
# once its arguments are checked, so --help and bad arguments answer at once.

__all__ = [
    "main",
    "export_to_mlflow",
    "ExportSummary",
    "param_key",
    "column_of_param",
    "param_value",
    "tracking_uri",
    "EXPORT_KEY_TAG",
    "MISSING_MLFLOW",
]

PROG = "hammerstudy runs"
DEFAULT_ROOT = "outputs"
#: The tag that makes an export idempotent: ``<study id>/<sample index>/<run id>``.
EXPORT_KEY_TAG = "hammerstudy.key"
_PENDING_TAG = "hammerstudy.pending"
MISSING_MLFLOW = "install the mlflow extra: pip install -e '.[mlflow]'"
# MLflow's request limits (mlflow.utils.validation): per log_batch call
_MAX_PARAMS_TAGS = 100
_MAX_METRICS = 1000
_MAX_TAG_VALUE = 8000
_MAX_PARAM_VALUE = 6000


class UsageError(ValueError):
    """Bad input at the command line (one line)."""


# --------------------------------------------------------------------------- CLI plumbing


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (``hammerstudy runs: error: ...``, exit 2)."""

    def error(self, message: str) -> NoReturn:
        hint = f" (see {self.prog} --help)"
        self.exit(2, f"{PROG}: error: {message}{hint}\n")


def _fail(message: str) -> int:
    text = " ".join(str(message).split()) or "failed"
    print(f"{PROG}: error: {text}", file=sys.stderr)
    return 2


def _first_line(error: BaseException) -> str:
    text = str(error).strip()
    return text.splitlines()[0] if text else type(error).__name__


def _directory(text: str) -> Path:
    path = Path(text)
    if not path.exists():
        raise UsageError(f"{text}: no such directory")
    if not path.is_dir():
        raise UsageError(f"{text}: not a directory (give a store directory or a directory of "
                         "stores)")
    return path


def _all_stores(root: Path, searched: str) -> list[Store]:
    """Every readable store under ``root``; unreadable ones only matter when nothing
    is found, so their first error is kept for that message."""
    from ..report.runs import scan

    stores, errors = scan(root)
    if errors and not stores:
        raise errors[0]
    return stores


def _check_ref(ref: str, root: Path, store: str | None = None) -> None:
    """Refuse, before anything is read, a run reference that cannot be one."""
    path = Path(ref)
    if path.is_dir():
        return
    if path.suffix == ".parquet" or os.sep in ref:
        raise UsageError(f"{ref}: no such store directory")
    if store is None and not root.is_dir():
        raise UsageError(f"no {root}/ directory here to search for run ids (run from the "
                         "project directory, give --outputs DIR, or a store directory)")


def _resolve_run(ref: str, root: Path, stores_cache: dict, store: str | None = None) -> Run:
    """The run ``ref`` names: a single-run directory, or a run id searched in the one
    store ``store`` when given, else in every store under ``root``. When the id is
    stored more than once, one line on stderr says which row is shown."""
    from ..report.runs import choice_note, find_run, open_store, run_of_store

    if Path(ref).is_dir():
        if store is not None:
            raise UsageError(f"--store {store}: {ref} is a store directory already; --store "
                             "chooses the store of a run id")
        return run_of_store(open_store(Path(ref)))
    if store is not None:
        if not Path(store).is_dir():
            raise UsageError(f"--store {store}: no such directory")
        key = f"store:{os.path.realpath(store)}"
        if key not in stores_cache:
            try:
                stores_cache[key] = [open_store(Path(store))]
            except ValueError as error:  # not a store: say which option named it
                raise UsageError(f"--store {_first_line(error)}") from None
        run = find_run(ref, stores_cache[key], searched=store)
    else:
        if "stores" not in stores_cache:
            stores_cache["stores"] = _all_stores(root, f"{root}/")
        run = find_run(ref, stores_cache["stores"], searched=f"{root}/")
    note = choice_note(run)
    noted = stores_cache.setdefault("noted", set())
    if note and note not in noted:  # diff of one id twice: say it once
        noted.add(note)
        print(f"{PROG}: note: {note}", file=sys.stderr)
    return run


# --------------------------------------------------------------------------- commands


def _cmd_list(args: argparse.Namespace) -> int:
    root = _directory(args.directory)
    from ..report.runs import format_list, scan

    stores, errors = scan(root)
    if stores or not errors:
        print(format_list(stores, args.directory))
    for error in errors:
        _fail(error)
    return 2 if errors else 0


def _cmd_show(args: argparse.Namespace) -> int:
    _check_ref(args.target, Path(args.outputs), args.store)
    from ..report.runs import format_run, format_store, open_store, run_of_store

    path = Path(args.target)
    if path.is_dir() and args.store is None:
        store = open_store(path)
        print(format_run(run_of_store(store)) if len(store.frame) == 1 else format_store(store))
        return 0
    print(format_run(_resolve_run(args.target, Path(args.outputs), {}, args.store)))
    return 0


def _diff_stores(given: list[str] | None) -> tuple[str | None, str | None]:
    """``--store`` of ``diff``: none, one for both runs, or one for A and one for B."""
    given = given or []
    if len(given) > 2:
        raise UsageError(f"--store given {len(given)} times: give it once (the store of "
                         "both runs) or twice (the store of A, then of B)")
    if len(given) == 2:
        return given[0], given[1]
    return (given[0], given[0]) if given else (None, None)


def _cmd_diff(args: argparse.Namespace) -> int:
    store_a, store_b = _diff_stores(args.store)
    if len(args.store or []) == 1:  # one store for both: only for the run ids
        store_a = None if Path(args.a).is_dir() else store_a
        store_b = None if Path(args.b).is_dir() else store_b
        if store_a is None and store_b is None:
            raise UsageError(f"--store {args.store[0]}: A and B are store directories "
                             "already; --store chooses the store of a run id")
    _check_ref(args.a, Path(args.outputs), store_a)
    _check_ref(args.b, Path(args.outputs), store_b)
    from ..report.runs import format_diff

    cache: dict = {}
    a = _resolve_run(args.a, Path(args.outputs), cache, store_a)
    b = _resolve_run(args.b, Path(args.outputs), cache, store_b)
    print(format_diff(a, b))
    return 0


def _cmd_export(args: argparse.Namespace) -> int:
    uri = tracking_uri(args.mlflow)
    root = _directory(args.directory)
    from ..report.runs import find_store_dirs, open_store

    stores = [open_store(p) for p in find_store_dirs(root)]
    if not any(len(s.frame) for s in stores):
        raise UsageError(f"no stored runs under {args.directory} to export")
    # a bar for people at a terminal; a pipe or a log gets the summary lines only
    summary = export_to_mlflow(uri, stores, experiment=args.experiment,
                               progress=sys.stderr.isatty())
    for name, counts in summary.experiments.items():
        print(f"experiment {name!r}: {counts['new']} new, {counts['updated']} updated, "
              f"{counts['skipped']} already there")
    print(f"exported {summary.total} rows of {len(stores)} store"
          f"{'s' if len(stores) != 1 else ''} to {uri}")
    return 0


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="python -m hammerstudy.app.runs",
                     description="Browse stored runs and export them to MLflow.",
                     epilog="Run ids: the run_id column (a hash of the configuration); a "
                            "unique prefix of at least 6 hex digits is enough.")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND",
                                     parser_class=_Parser)

    p = commands.add_parser("list", help="every run store under DIR, one line each",
                            description="Every run store under DIR (a directory with "
                            "results.parquet or parts/*.parquet): kind, date, rows, counts by "
                            "status, regime and orbit, git revision, path; oldest first.")
    p.add_argument("directory", nargs="?", default=f"{DEFAULT_ROOT}/", metavar="DIR",
                   help="directory to search (default: outputs/)")
    p.set_defaults(func=_cmd_list)

    p = commands.add_parser("show", help="one run, or a summary of a store",
                            description="One run (a run id or prefix searched under "
                            "--outputs, or a single-run directory): config with units, "
                            "metrics with labels and units, outcome, provenance. A store "
                            "directory of several runs is shown as a summary.")
    p.add_argument("target", metavar="RUN_ID|DIR")
    p.add_argument("--outputs", default=DEFAULT_ROOT, metavar="DIR",
                   help="where run ids are searched (default: outputs)")
    p.add_argument("--store", metavar="DIR",
                   help="the store directory to take the run id from, when it is stored in "
                        "several (default: the latest successful row of every store under "
                        "--outputs, named on stderr)")
    p.set_defaults(func=_cmd_show)

    p = commands.add_parser("diff", help="two runs compared",
                            description="Two runs (ids or single-run directories): the config "
                            "values that differ, with units, and every metric's change from A "
                            "to B in %%, largest first.")
    p.add_argument("a", metavar="A", help="run id (or prefix) or single-run directory")
    p.add_argument("b", metavar="B", help="run id (or prefix) or single-run directory")
    p.add_argument("--outputs", default=DEFAULT_ROOT, metavar="DIR",
                   help="where run ids are searched (default: outputs)")
    p.add_argument("--store", metavar="DIR", action="append",
                   help="the store directory to take the run ids from: once for both, or "
                        "twice, for A then B (e.g. the same run id in two stores)")
    p.set_defaults(func=_cmd_diff)

    p = commands.add_parser(
        "export", help="the stores under DIR as MLflow runs",
        description="Every row of the stores under DIR as one MLflow run, in the experiment "
        "named after its study id: params = the cfg.* values (cfg.hav.masses_kg[0] -> "
        "hav.masses_kg.0), metrics = the finite metrics, wall_time_s and stat.*, tags = "
        "status, regime, orbit, study_id, run_id, sample_index, git_revision, version, error, "
        "...; run.rrd as an artifact. Exporting again skips the runs already there. Needs "
        "the mlflow extra (pip install -e '.[mlflow]').",
        epilog="URI: sqlite:///relative.db, sqlite:////absolute.db (recommended), "
        "file:/path/mlruns or a directory path (MLflow 3's file store is in maintenance "
        "mode; asking for it here sets MLFLOW_ALLOW_FILE_STORE=true for this process).")
    p.add_argument("--mlflow", required=True, metavar="URI", help="tracking URI")
    p.add_argument("--experiment", metavar="NAME",
                   help="one experiment for every row (default: the study id of each row)")
    p.add_argument("directory", metavar="DIR", help="a store directory or a directory of them")
    p.set_defaults(func=_cmd_export)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run a command; returns the exit code (2 for bad input, with one line on stderr)."""
    for stream in (sys.stdout, sys.stderr):
        if hasattr(stream, "reconfigure"):
            stream.reconfigure(errors="replace")
    args = _parser().parse_args(argv)
    try:
        return args.func(args)
    except BrokenPipeError:  # `... | head`: the reader has gone; nothing more to say
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0
    except _MlflowMissing:
        return _fail(MISSING_MLFLOW)
    except OSError as error:
        return _fail(f"{error.filename}: {error.strerror or _first_line(error)}"
                     if error.filename else _first_line(error))
    except Exception as error:
        if isinstance(error, _user_errors()):
            return _fail(_first_line(error))
        if type(error).__module__.startswith("mlflow"):
            return _fail(f"MLflow: {_first_line(error)}")
        raise


def _user_errors() -> tuple[type[BaseException], ...]:
    """The one-line error types: ours, and the store's and the browser's when they
    are loaded (they are imported lazily; one not loaded cannot have been raised)."""
    kinds: list[type[BaseException]] = [UsageError]
    for module, name in (("hammerstudy.study.store", "StoreError"),
                         ("hammerstudy.report.runs", "RunLookupError")):
        if module in sys.modules:
            kinds.append(getattr(sys.modules[module], name))
    return tuple(kinds)


# --------------------------------------------------------------------------- MLflow mapping


_INDEX = re.compile(r"\[(\d+)\]")
_DOTTED_INDEX = re.compile(r"\.(\d+)(?=\.|$)")


def param_key(column: str) -> str:
    """The MLflow param key of a config column: ``cfg.tool.speed_bpm`` ->
    ``tool.speed_bpm``, ``cfg.hav.masses_kg[0]`` -> ``hav.masses_kg.0``."""
    if not column.startswith("cfg."):
        raise ValueError(f"{column!r} is not a config column")
    return _INDEX.sub(r".\1", column[4:])


def column_of_param(key: str) -> str:
    """The config column of an MLflow param key (the inverse of :func:`param_key`)."""
    return "cfg." + _DOTTED_INDEX.sub(r"[\1]", key)


def param_value(value: Any) -> str | None:
    """A stored config value as MLflow param text (``None``: no value stored)."""
    if value is None or value is pd.NA or (isinstance(value, float) and math.isnan(value)):
        return None
    if isinstance(value, bool) or type(value).__name__ == "bool_":
        return "true" if value else "false"
    if isinstance(value, int | float) or hasattr(value, "dtype"):
        return repr(float(value))
    return str(value)


def tracking_uri(text: str) -> str:
    """A local ``file:`` or ``sqlite:`` tracking URI from the command line (a bare path
    is a ``file:`` URI); anything else raises :class:`UsageError`."""
    text = text.strip()
    if not text:
        raise UsageError("--mlflow: empty tracking URI")
    parsed = urlparse(text)
    scheme = parsed.scheme.lower()
    if scheme == "" or (len(scheme) == 1 and text[1:2] == ":"):  # a path (or a drive letter)
        path = str(Path(text).expanduser())
    elif scheme == "file":
        if parsed.netloc not in ("", "localhost"):
            raise UsageError(f"--mlflow {text}: a file: URI must be local (file:/path or "
                             "file:///path), not on host " + repr(parsed.netloc))
        path = unquote(parsed.path)
        if not path:
            raise UsageError(f"--mlflow {text}: a file: URI needs a directory path")
    else:
        path = None
    if path is not None:
        target = Path(path)
        if target.is_file() or (not target.exists() and target.suffix in (".db", ".sqlite")):
            raise UsageError(f"--mlflow {text}: a file: store is a directory; for a database "
                             f"write sqlite:///{path}")
        return target.resolve().as_uri()
    if scheme == "sqlite":
        if not text.startswith("sqlite:///") or len(text) == len("sqlite:///"):
            raise UsageError(f"--mlflow {text}: write sqlite:///relative/path.db or "
                             "sqlite:////absolute/path.db")
        path = text[len("sqlite:///"):]
        if path == ":memory:":
            raise UsageError(f"--mlflow {text}: an in-memory database keeps nothing")
        db = Path(path)
        if not db.parent.is_dir():
            raise UsageError(f"--mlflow {text}: directory {db.parent} does not exist")
        if db.is_dir():
            raise UsageError(f"--mlflow {text}: {db} is a directory, not a database file")
        return "sqlite:///" + str(db.resolve())
    raise UsageError(f"--mlflow {text}: unsupported tracking URI scheme {scheme!r}; use a "
                     "local sqlite:///path.db or file:/path (or a directory path)")


# --------------------------------------------------------------------------- MLflow export


class _MlflowMissing(ImportError):
    pass


@dataclass
class ExportSummary:
    """What :func:`export_to_mlflow` did: per experiment, runs ``new``, ``updated``
    (a newer attempt replaced the old run) and ``skipped`` (already there)."""

    uri: str
    experiments: dict[str, dict[str, int]] = field(default_factory=dict)

    @property
    def total(self) -> int:
        return sum(sum(c.values()) for c in self.experiments.values())


def _import_mlflow(uri: str):
    os.environ.setdefault("MLFLOW_DISABLE_TELEMETRY", "true")
    if uri.startswith("file:"):
        os.environ["MLFLOW_ALLOW_FILE_STORE"] = "true"
    try:
        import logging

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            import mlflow  # noqa: F401
            from mlflow.entities import Metric, Param, RunTag, ViewType
            from mlflow.tracking import MlflowClient
    except ImportError as error:
        raise _MlflowMissing(str(error)) from None
    for name in ("mlflow", "alembic"):  # "Creating initial MLflow database tables..."
        logging.getLogger(name).setLevel(logging.WARNING)
    return MlflowClient, Metric, Param, RunTag, ViewType


def _key(row: pd.Series) -> str:
    return f"{row['study_id']}/{int(row['sample_index'])}/{row['run_id']}"


def _millis(stamp: Any) -> int | None:
    if stamp is None or stamp is pd.NaT or pd.isna(stamp):
        return None
    return int(pd.Timestamp(stamp).value // 1_000_000)


def _rank(row: pd.Series) -> tuple[bool, int]:
    """The store's own order of attempts: a successful one first, then the latest."""
    from ..study.store import SUCCESS_STATUSES

    return (row["status"] in SUCCESS_STATUSES, _millis(row.get("finished_at")) or -1)


def _finished_text(row: pd.Series) -> str:
    stamp = row.get("finished_at")
    return "" if stamp is None or pd.isna(stamp) else pd.Timestamp(stamp).isoformat()


def _row_payload(store: Store, row: pd.Series, columns: dict[str, list[str]]):
    """(params, metrics, tags) of one row as plain dicts."""
    params = {}
    for column in columns["config"]:
        value = param_value(row.get(column))
        if value is not None:
            params[param_key(column)] = value[:_MAX_PARAM_VALUE]
    metrics = {}
    for column in columns["metrics"]:
        value = row.get(column)
        if value is None or pd.isna(value):
            continue
        number = float(value)
        if math.isfinite(number):
            metrics[column] = number
    prov = store.provenance
    tags: dict[str, str] = {
        "status": str(row["status"]),
        "study_id": str(row["study_id"]),
        "run_id": str(row["run_id"]),
        "sample_index": str(int(row["sample_index"])),
        "git_revision": prov.get("git_revision", "unknown"),
        "git_dirty": prov.get("git_dirty", "unknown"),
        "version": prov.get("version", "unknown"),
        "finished_at": _finished_text(row),
        "store": str(store.path.resolve()),
        "kind": store.kind,
    }
    optional = ["regime", "orbit", "overrides", "variant"]  # variant: study=compare
    if row["status"] == "failed":
        optional += ["error", "error_kind"]
    for name in optional:
        value = row.get(name)
        if value is not None and not pd.isna(value) and str(value) != "":
            tags[name] = str(value)
    for column in columns["groups"]:
        value = row.get(column)
        if value is not None and not pd.isna(value):
            tags[column] = str(value)
    tags = {k: v[:_MAX_TAG_VALUE] for k, v in tags.items()}
    tags[EXPORT_KEY_TAG] = _key(row)
    return params, metrics, tags


def _batches(params: dict, metrics: dict, tags: dict, timestamp: int, Metric, Param, RunTag):
    """log_batch arguments within MLflow's limits; the key tag goes in the last batch,
    so a run is marked exported only once everything is written."""
    key = tags.pop(EXPORT_KEY_TAG)
    p = [Param(k, v) for k, v in params.items()]
    m = [Metric(k, v, timestamp, 0) for k, v in metrics.items()]
    t = [RunTag(k, v) for k, v in tags.items()]
    batches = []
    while p or m or t:
        bp, p = p[:_MAX_PARAMS_TAGS], p[_MAX_PARAMS_TAGS:]
        bt, t = t[:_MAX_PARAMS_TAGS], t[_MAX_PARAMS_TAGS:]
        room = _MAX_METRICS - len(bp) - len(bt)
        bm, m = m[:room], m[room:]
        batches.append([bp, bm, bt])
    if not batches or len(batches[-1][2]) >= _MAX_PARAMS_TAGS:
        batches.append([[], [], []])
    batches[-1][2].append(RunTag(EXPORT_KEY_TAG, key))
    return batches


def _experiment_id(client, name: str, uri: str, study_ids: set[str]) -> str:
    found = client.get_experiment_by_name(name)
    if found is not None:
        if found.lifecycle_stage != "active":
            raise UsageError(f"experiment {name!r} is deleted in {uri}: restore it in MLflow "
                             "or give --experiment NAME")
        return found.experiment_id
    from ..report.common import slug

    location = None
    if uri.startswith("sqlite:"):
        db = Path(uri[len("sqlite:///"):])
        location = (db.parent / "mlartifacts" / slug(name)).as_uri()
    tags = {"hammerstudy.study_ids": ", ".join(sorted(study_ids))[:_MAX_TAG_VALUE]}
    return client.create_experiment(name, artifact_location=location, tags=tags)


def _existing_runs(client, experiment_id: str, ViewType) -> tuple[dict[str, Any], list[str]]:
    """``{key: run}`` of the runs exported before, and the ids of half-written ones."""
    done: dict[str, Any] = {}
    broken: list[str] = []
    token = None
    while True:
        page = client.search_runs([experiment_id], filter_string="",
                                  run_view_type=ViewType.ACTIVE_ONLY, max_results=5000,
                                  page_token=token)
        for run in page:
            tags = run.data.tags
            key = tags.get(EXPORT_KEY_TAG)
            if key is None:
                if _PENDING_TAG in tags:
                    broken.append(run.info.run_id)
            elif run.info.status == "RUNNING":
                broken.append(run.info.run_id)
            else:
                done[key] = run
        token = page.token
        if not token:
            return done, broken


def _newer(row: pd.Series, run) -> bool:
    """Whether the store's row is a later attempt than the exported run."""
    from ..study.store import SUCCESS_STATUSES

    tags = run.data.tags
    if tags.get("finished_at") == _finished_text(row):
        return False
    exported = (tags.get("status") in SUCCESS_STATUSES,
                _millis(pd.Timestamp(tags["finished_at"])) if tags.get("finished_at") else -1)
    return _rank(row) > exported


def export_to_mlflow(uri: str, stores: Sequence[Store], *, experiment: str | None = None,
                     progress: bool = False) -> ExportSummary:
    """Every row of ``stores`` as one MLflow run at the tracking ``uri`` (see the
    module docstring for the mapping and the idempotence rule), with a progress bar on
    stderr when ``progress``. Imports MLflow here, so the rest of the module works
    without it."""
    from ..study.runner import Progress

    MlflowClient, Metric, Param, RunTag, ViewType = _import_mlflow(uri)
    from ..results import config_columns, group_columns, metric_columns
    # one row per key over every store, by the store's own rule (success, then latest)
    rows: dict[str, tuple[Store, pd.Series]] = {}
    for store in stores:
        for _, row in store.frame.iterrows():
            key = _key(row)
            if key not in rows or _rank(row) > _rank(rows[key][1]):
                rows[key] = (store, row)
    by_experiment: dict[str, list[tuple[Store, pd.Series]]] = {}
    for store, row in rows.values():
        by_experiment.setdefault(experiment or str(row["study_id"]), []).append((store, row))

    summary = ExportSummary(uri)
    bar = Progress(len(rows), progress, "export to MLflow")
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", module=r"mlflow(\.|$)")
        client = MlflowClient(tracking_uri=uri)
        for name, items in by_experiment.items():
            counts = summary.experiments.setdefault(name, {"new": 0, "updated": 0,
                                                           "skipped": 0})
            eid = _experiment_id(client, name, uri, {str(r["study_id"]) for _, r in items})
            done, broken = _existing_runs(client, eid, ViewType)
            for run_id in broken:
                client.delete_run(run_id)
            columns_of: dict[int, dict[str, list[str]]] = {}
            for store, row in items:
                bar.update(1)
                old = done.get(_key(row))
                if old is not None and not _newer(row, old):
                    counts["skipped"] += 1
                    continue
                columns = columns_of.get(id(store))
                if columns is None:
                    frame = store.frame
                    columns = {
                        "config": config_columns(frame),
                        "metrics": [*metric_columns(frame), "wall_time_s",
                                    *[c for c in frame.columns if c.startswith("stat.")]],
                        "groups": group_columns(frame),
                    }
                    columns_of[id(store)] = columns
                _export_row(client, eid, store, row, columns, Metric, Param, RunTag)
                if old is not None:
                    client.delete_run(old.info.run_id)
                    counts["updated"] += 1
                else:
                    counts["new"] += 1
    bar.close()
    return summary


def _run_name(store: Store, row: pd.Series) -> str:
    if store.kind == "single":
        parts = store.path.resolve().parts
        stamp = " ".join(parts[-2:]) if len(parts) >= 2 else store.path.name
        return f"single {stamp}"
    return f"{row['study_id']} #{int(row['sample_index'])}"


def _export_row(client, experiment_id, store, row, columns, Metric, Param, RunTag) -> None:
    params, metrics, tags = _row_payload(store, row, columns)
    end = _millis(row.get("finished_at"))
    wall = row.get("wall_time_s")
    start = end
    if end is not None and wall is not None and not pd.isna(wall) and math.isfinite(wall):
        start = end - int(float(wall) * 1000)
    run = client.create_run(experiment_id, start_time=start, run_name=_run_name(store, row),
                            tags={_PENDING_TAG: tags[EXPORT_KEY_TAG]})
    run_id = run.info.run_id
    if store.recording is not None:
        client.log_artifact(run_id, str(store.recording))
    for bp, bm, bt in _batches(params, metrics, tags, end or 0, Metric, Param, RunTag):
        client.log_batch(run_id, metrics=bm, params=bp, tags=bt)
    client.delete_tag(run_id, _PENDING_TAG)
    status = "FAILED" if row["status"] == "failed" else "FINISHED"
    client.set_terminated(run_id, status=status, end_time=end)


if __name__ == "__main__":
    raise SystemExit(main())
