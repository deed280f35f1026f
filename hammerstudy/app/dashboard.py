"""A live dashboard of the run stores: ``python -m hammerstudy.app.dashboard [OUTPUTS_DIR]
[--port N] [--host H]``.

A local web server over every study, sweep and run store under ``OUTPUTS_DIR``
(default ``outputs/``): the store list with each study's progress, rate and ETA; a
study page that follows the study while it runs (progress, regime and orbit shares,
its kind's analysis recomputed as rows arrive, the regime map, the rows table); a run
page (config by group with units, metrics with CIs, labels and their evidence,
provenance, the steady-state series, the commands that open it again) and two runs
side by side. The pages are plain HTML and JavaScript drawing with Plotly.js (the
bundle of the ``plotly`` package, served from this machine: nothing is fetched from the
network); the server is the standard library's threading HTTP server, answering GET
with JSON that :mod:`hammerstudy.report.live` and :mod:`hammerstudy.report.live_run`
compute from :mod:`hammerstudy.study.watch`'s reading of the stores.

Harmless by construction:

* read-only: nothing is written under ``OUTPUTS_DIR`` (a run's series is simulated
  again with the continuation cache in a temporary directory of its own, not in
  ``outputs/.cache``); only GET and HEAD are answered, every other method gets 405;
* it binds 127.0.0.1 unless ``--host`` says otherwise (``--host 0.0.0.0`` shows the
  stores to the network, and a line says so);
* it serves only its own page files and the stores it found under ``OUTPUTS_DIR``: a
  store is named by its path relative to ``OUTPUTS_DIR`` and looked up among the
  stores found there; a path with ``..``, an absolute path, or a store reached through
  a symbolic link that leads out of ``OUTPUTS_DIR`` is 404, and nothing is read for it;
* a file that cannot be read (a damaged part) is a line on the study page, and the
  other files' rows are shown;
* cheap to poll: a store is read again file by file, only what is new
  (:class:`~hammerstudy.study.watch.LiveStore`); a study's analysis (Sobol' indices
  with bootstrap CIs, ...) is recomputed when its rows changed and at most
  :data:`ANALYSIS_SHARE` of the time (after an analysis of t seconds the next waits
  t / ANALYSIS_SHARE), so a browser watching a study takes little from its workers
  (README "Watching a study" has the measured figures).

Bad input (a missing directory, a port out of range or in use) ends with one line
``hammerstudy dashboard: error: ...`` and exit code 2.
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import sys
import tempfile
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass, field
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib import resources
from pathlib import Path
from typing import Any, NoReturn
from urllib.parse import parse_qs, urlsplit

__all__ = ["main", "Dashboard", "make_server", "DEFAULT_HOST", "DEFAULT_PORT",
           "ANALYSIS_SHARE", "SCAN_S", "safe_store_name"]

PROG = "hammerstudy dashboard"
DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8765
#: The share of the time a study's analysis may take while the study runs (of one
#: thread; numpy may use a second core).
ANALYSIS_SHARE = 0.005
#: The store list is looked for again at most this often [s].
SCAN_S = 5.0
#: Series simulated again that are kept (the last ones asked for).
SERIES_CACHE = 16
#: The page files: URL path -> (file in hammerstudy/app/dashboard_static, content type).
STATIC = {
    "/": ("index.html", "text/html; charset=utf-8"),
    "/static/app.js": ("app.js", "text/javascript; charset=utf-8"),
    "/static/app.css": ("app.css", "text/css; charset=utf-8"),
}
PLOTLY_URL = "/static/plotly.min.js"


class UsageError(ValueError):
    """Bad input at the command line (one line)."""


class NotFound(LookupError):
    """What a request names is not served (404): the reason stays in the server."""


# --------------------------------------------------------------------------- the stores


def safe_store_name(name: str) -> bool:
    """Whether ``name`` can name a store at all: a relative path without ``..``, ``.``,
    empty parts, backslashes or NUL (whether it is one is decided by the store list)."""
    if not name or "\x00" in name or "\\" in name or name.startswith("/"):
        return False
    parts = name.split("/")
    return all(p not in ("", ".", "..") for p in parts) or name == "."


@dataclass
class _Entry:
    """One store: its reader, and the last analysis with when and how long it took."""

    path: Path
    live: Any
    #: held while the store is read (short), and while its analysis is computed (long)
    lock: threading.Lock = field(default_factory=threading.Lock)
    analysis_lock: threading.Lock = field(default_factory=threading.Lock)
    analysis: dict | None = None
    analysed_keys: Any = None
    analysed_at: float = 0.0
    analysis_cost_s: float = 0.0
    #: whether the columns to read were chosen (from the study's plan)
    columns_chosen: bool = False
    #: (what the plan was made from, the plan)
    plan: tuple | None = None


class Dashboard:
    """The dashboard's state over one outputs directory: the stores found there, their
    readers and cached analyses. Every method takes a store by its name (its path
    relative to the root, ``/``-separated; ``.`` for the root itself) and raises
    :class:`NotFound` for any name that is not a store found under the root."""

    def __init__(self, root: str | os.PathLike) -> None:
        self.root = Path(root)
        self.real_root = os.path.realpath(self.root)
        self._lock = threading.Lock()
        self._entries: dict[str, _Entry] = {}
        self._scanned_at = -1e9
        self._series: OrderedDict[tuple[str, str], dict] = OrderedDict()
        self._series_lock = threading.Lock()
        self._cache_dir: str | None = None

    # -- which stores there are

    def store_names(self) -> list[str]:
        """The stores under the root (looked for again at most every :data:`SCAN_S`)."""
        from ..report.runs import find_store_dirs
        from ..study.watch import LiveStore

        with self._lock:
            now = time.monotonic()
            if now - self._scanned_at >= SCAN_S:
                found: dict[str, Path] = {}
                for path in find_store_dirs(self.root):
                    real = os.path.realpath(path)
                    if real != self.real_root and not real.startswith(
                            self.real_root.rstrip(os.sep) + os.sep):
                        continue  # a link out of the directory: not served
                    name = path.relative_to(self.root).as_posix() or "."
                    found[name] = path
                self._entries = {n: self._entries.get(n) or _Entry(p, LiveStore(p))
                                 for n, p in found.items()}
                self._scanned_at = now
            return sorted(self._entries)

    def _entry(self, name: str | None) -> _Entry:
        if name is None or not safe_store_name(name):
            raise NotFound(name)
        if name not in self.store_names():
            raise NotFound(name)
        return self._entries[name]

    def _read(self, name: str):
        """``(entry, snapshot, plan, progress, store kind)`` of a store, read now."""
        from ..kinds import planned_rows, registered
        from ..report.live import live_columns
        from ..report.runs import store_kind
        from ..study.watch import check_factors, parse_config, study_plan, study_progress

        # the study-file fields of a kind's own (a comparison's variants), read as
        # the kind reads them
        parsers = {f: parse for k in registered() for f, parse in k.parsers.items()}
        entry = self._entry(name)
        with entry.lock:
            if not entry.columns_chosen:  # the plan, from the provenance alone
                config = parse_config(entry.live.peek_provenance().get("config_yaml"))
                entry.live.set_columns(live_columns(study_plan(config, planned_rows, parsers)))
                entry.columns_chosen = bool(config)
            snapshot = entry.live.snapshot()
        frame = snapshot.frame
        ids = sorted({str(s) for s in frame["study_id"].dropna()}) if len(frame) else []
        kind = store_kind(entry.path, ids)
        key = (snapshot.provenance.get("config_yaml"), tuple(frame.columns))
        if entry.plan is None or entry.plan[0] != key:  # the study file is read once
            entry.plan = (key, check_factors(study_plan(snapshot.config, planned_rows, parsers),
                                             frame.columns))
        plan = copy.copy(entry.plan[1])
        if not plan.kind and kind == "single":
            plan.kind, plan.planned = "single", 1
        progress = study_progress(snapshot, plan.planned, now=time.time())
        return entry, snapshot, plan, progress, kind

    def warm(self) -> None:
        """Read every store once (in the background at start, so that the first page
        does not wait for the first reading of a large store)."""
        for name in self.store_names():
            try:
                self._read(name)
            except (NotFound, OSError):
                continue

    # -- what the pages ask for

    def stores(self) -> dict:
        from ..report.live import overview

        out = []
        for name in self.store_names():
            try:
                _, snapshot, plan, progress, kind = self._read(name)
            except NotFound:
                continue  # gone since the scan
            out.append(overview(name, kind, snapshot, plan, progress, shares=False))
        return {"root": str(self.root), "stores": out}

    def overview(self, name: str) -> dict:
        from ..report.live import overview

        _, snapshot, plan, progress, kind = self._read(name)
        return overview(name, kind, snapshot, plan, progress)

    def analysis(self, name: str) -> dict:
        """The study's analysis, recomputed when its rows changed, at most
        :data:`ANALYSIS_SHARE` of the time while it runs (at once when it has ended)."""
        from ..report.live import analyses
        from ..study.watch import RUNNING

        entry, snapshot, plan, progress, _ = self._read(name)
        keys = (snapshot.files, snapshot.table.num_rows, snapshot.newest_write)
        with entry.analysis_lock:  # not the reading lock: the page's other answers go on
            now = time.monotonic()
            due = entry.analysed_at + entry.analysis_cost_s / ANALYSIS_SHARE
            fresh = entry.analysis is not None and (
                entry.analysed_keys == keys or (progress.state == RUNNING and now < due))
            if not fresh:
                started = time.perf_counter()
                entry.analysis = analyses(snapshot, plan)
                entry.analysis_cost_s = time.perf_counter() - started
                entry.analysed_at, entry.analysed_keys = time.monotonic(), keys
                entry.analysis["computed_at"] = time.strftime("%H:%M:%S")
                entry.analysis["cost_s"] = round(entry.analysis_cost_s, 3)
            return entry.analysis  # the same until recomputed: a page redraws nothing

    def rows(self, name: str, query: dict[str, str]) -> dict:
        from ..report.live import rows_page

        _, snapshot, plan, _, _ = self._read(name)
        filters = {k: query[k] for k in ("status", "regime", "orbit", "variant", "run_id",
                                         "orbit_borderline") if query.get(k)}
        try:
            page = int(query.get("page", "0"))
        except ValueError:
            page = 0
        return rows_page(snapshot, plan, sort=query.get("sort", "sample_index"),
                         descending=query.get("desc") == "1", filters=filters, page=page)

    def _run(self, name: str, run_id: str | None):
        from ..report.runs import Run, Store

        _, snapshot, _, _, kind = self._read(name)
        frame = snapshot.frame
        if not run_id or frame.empty:
            raise NotFound(run_id)
        hits = frame[frame["run_id"].astype(str) == run_id]
        if hits.empty:
            raise NotFound(run_id)
        entry = self._entries[name]
        with entry.lock:  # the row with every column, not only those the study page reads
            from ..study.store import to_frame

            whole = to_frame(entry.live.full_rows(run_id))
        row = whole.iloc[-1] if len(whole) else hits.iloc[-1]
        store = Store(entry.path, frame, snapshot.provenance, kind)
        return Run(store, row)

    def run(self, name: str, run_id: str | None) -> dict:
        from ..report.live_run import run_page

        return run_page(self._run(name, run_id), name)

    def diff(self, query: dict[str, str]) -> dict:
        from ..report.live_run import diff_page

        a = self._run(query.get("a_store", ""), query.get("a"))
        b = self._run(query.get("b_store", ""), query.get("b"))
        return diff_page(a, b, query.get("a_store", ""), query.get("b_store", ""))

    def series(self, name: str, run_id: str | None) -> dict:
        """The run's steady state simulated again from its stored overrides (one at a
        time; the last :data:`SERIES_CACHE` kept)."""
        from ..report.live_run import overrides_of, series_panel

        run = self._run(name, run_id)
        key = (name, run.run_id)
        with self._series_lock:
            if key in self._series:
                self._series.move_to_end(key)
                return self._series[key]
            overrides = overrides_of(run.row)
            if overrides is None:
                return {"error": "the row has no stored overrides: its series cannot be "
                                 "simulated again"}
            try:
                result = self._simulate(overrides)
            except Exception as error:  # noqa: BLE001 - a failed rerun is a line on the page
                text = str(error).strip().splitlines()
                return {"error": f"simulating it again failed: {type(error).__name__}: "
                                 f"{text[0] if text else ''}"}
            panel = series_panel(result, run.row)
            self._series[key] = panel
            while len(self._series) > SERIES_CACHE:
                self._series.popitem(last=False)
            return panel

    def _simulate(self, overrides: list[str]):
        from ..sim.run import set_cache_dir, simulate_case
        from .build import case_from_overrides

        if self._cache_dir is None:  # never outputs/.cache: the dashboard writes nothing there
            self._cache_dir = tempfile.mkdtemp(prefix="hammerstudy-dashboard-")
        case, _ = case_from_overrides(overrides)
        set_cache_dir(self._cache_dir)
        return simulate_case(case)


# --------------------------------------------------------------------------- HTTP


def _static_bytes(filename: str) -> bytes:
    return resources.files("hammerstudy.app").joinpath("dashboard_static", filename).read_bytes()


def _plotly_path() -> Path | None:
    try:
        import plotly
    except ImportError:
        return None
    path = Path(plotly.__file__).parent / "package_data" / "plotly.min.js"
    return path if path.is_file() else None


class _Handler(BaseHTTPRequestHandler):
    server_version = "hammerstudy-dashboard"
    dashboard: Dashboard  # set on the subclass made by make_server
    quiet = True

    def log_message(self, format: str, *args: Any) -> None:  # noqa: A002
        if not self.quiet:
            super().log_message(format, *args)

    def _send(self, status: int, body: bytes, content_type: str, *,
              cache: str = "no-store") -> None:
        self.send_response(status)
        self.send_header("Content-Type", content_type)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", cache)
        self.send_header("X-Content-Type-Options", "nosniff")
        self.end_headers()
        if self.command != "HEAD":
            self.wfile.write(body)

    def _json(self, payload: Any, status: int = 200) -> None:
        body = json.dumps(payload, allow_nan=False, separators=(",", ":")).encode()
        self._send(status, body, "application/json")

    def _not_found(self) -> None:
        self._json({"error": "not found"}, HTTPStatus.NOT_FOUND)

    def do_HEAD(self) -> None:  # noqa: N802
        self.do_GET()

    def do_GET(self) -> None:  # noqa: N802
        url = urlsplit(self.path)
        query = {k: v[-1] for k, v in parse_qs(url.query, keep_blank_values=True).items()}
        try:
            self._route(url.path, query)
        except NotFound:
            self._not_found()
        except (BrokenPipeError, ConnectionResetError):
            pass

    def _route(self, path: str, query: dict[str, str]) -> None:
        board = self.dashboard
        if path in STATIC:
            filename, kind = STATIC[path]
            self._send(200, _static_bytes(filename), kind)
            return
        if path == PLOTLY_URL:
            plotly = _plotly_path()
            if plotly is None:
                raise NotFound(path)
            self._send(200, plotly.read_bytes(), "text/javascript; charset=utf-8",
                       cache="max-age=86400")
            return
        store = query.get("store")
        routes = {
            "/api/stores": lambda: board.stores(),
            "/api/overview": lambda: board.overview(store),
            "/api/analysis": lambda: board.analysis(store),
            "/api/rows": lambda: board.rows(store, query),
            "/api/run": lambda: board.run(store, query.get("run")),
            "/api/series": lambda: board.series(store, query.get("run")),
            "/api/diff": lambda: board.diff(query),
        }
        if path not in routes:
            raise NotFound(path)
        self._json(routes[path]())

    def _refuse(self) -> None:
        body = json.dumps({"error": "read-only: only GET and HEAD"}).encode()
        self.send_response(HTTPStatus.METHOD_NOT_ALLOWED)
        self.send_header("Allow", "GET, HEAD")
        self.send_header("Content-Type", "application/json")
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        self.wfile.write(body)

    do_POST = do_PUT = do_DELETE = do_PATCH = do_OPTIONS = _refuse  # noqa: N815


def make_server(root: str | os.PathLike, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT,
                *, quiet: bool = True) -> ThreadingHTTPServer:
    """The dashboard's HTTP server over ``root``, bound (port 0: a free port; read it
    from ``server.server_address``); run it with ``serve_forever``."""
    handler = type("Handler", (_Handler,), {"dashboard": Dashboard(root), "quiet": quiet})
    server = ThreadingHTTPServer((host, port), handler)
    server.daemon_threads = True
    return server


# --------------------------------------------------------------------------- CLI


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{PROG}: error: {message} (see {self.prog} --help)\n")


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="python -m hammerstudy.app.dashboard",
                     description="A live, read-only dashboard of the run stores under "
                     "OUTPUTS_DIR in the browser: studies as they run, runs, differences.")
    parser.add_argument("outputs", nargs="?", default="outputs", metavar="OUTPUTS_DIR",
                        help="directory of the stores (default: outputs)")
    parser.add_argument("--port", type=int, default=DEFAULT_PORT,
                        help=f"port (default {DEFAULT_PORT}; 0: a free one)")
    parser.add_argument("--host", default=DEFAULT_HOST,
                        help=f"address to bind (default {DEFAULT_HOST}: this machine only)")
    parser.add_argument("--log", action="store_true", help="log every request on stderr")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        root = Path(args.outputs)
        if not root.is_dir():
            raise UsageError(f"{args.outputs}: no such directory (give the directory of "
                             "the stores, e.g. outputs)")
        if not 0 <= args.port <= 65535:
            raise UsageError(f"--port {args.port}: must be in 0..65535")
        if _plotly_path() is None:
            raise UsageError("the pages draw with Plotly.js from the plotly package, which "
                             "is not installed: pip install -e '.[dashboard]'")
        try:
            server = make_server(root, args.host, args.port, quiet=not args.log)
        except OSError as error:
            raise UsageError(f"cannot listen on {args.host}:{args.port} "
                             f"({error.strerror or error})") from None
    except UsageError as error:
        print(f"{PROG}: error: {error}", file=sys.stderr)
        return 2
    # what every answer needs, imported before the first request rather than during it
    import matplotlib.colors  # noqa: F401

    from ..report import live, live_run  # noqa: F401
    threading.Thread(target=server.RequestHandlerClass.dashboard.warm, daemon=True).start()
    host, port = server.server_address[:2]
    shown = f"[{host}]" if ":" in str(host) else host
    print(f"serving the stores under {root} at http://{shown}:{port}/ (read-only; Ctrl-C "
          "stops)", flush=True)
    if host not in ("127.0.0.1", "::1", "localhost"):
        print(f"{PROG}: note: bound to {host}: other machines can read these stores",
              file=sys.stderr, flush=True)
    try:
        server.serve_forever(poll_interval=0.5)
    except KeyboardInterrupt:
        pass
    finally:
        server.server_close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
