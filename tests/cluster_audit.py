"""``dask worker --preload tests/cluster_audit.py``: record every file-system call of
the worker process that names a path under ``$HAMMERSTUDY_WATCH_DIR`` (the study's
store), for tests/test_cluster.py.

A Python audit hook (PEP 578) sees every ``open`` (``builtins.open``, ``io.open``,
``os.open``, so every Parquet part the store writes: it writes through ``open``), and
the directory calls (listing, creating, renaming, removing), whoever makes them. It
does not see a C library opening a path by itself (pyarrow reading a file given by its
name): a test that relies on this module also checks that the hook does see what the
store's own code does (a positive control).

The record is ``worker.hammerstudy_touches``: ``[(event, path), ...]``.
"""

from __future__ import annotations

import os
import sys

#: The audit events whose arguments name paths (CPython's audit events table).
PATH_EVENTS = frozenset({
    "open", "os.listdir", "os.scandir", "os.mkdir", "os.rename", "os.remove", "os.rmdir",
    "os.chmod", "os.chown", "os.truncate", "os.utime", "os.link", "os.symlink", "os.chdir",
    "os.chflags", "os.setxattr", "os.removexattr", "os.listxattr", "shutil.rmtree",
    "shutil.copyfile", "shutil.copymode", "shutil.copystat", "shutil.move", "glob.glob",
    "glob.glob/2", "os.walk", "os.fwalk", "pathlib.Path.glob", "pathlib.Path.rglob",
    "tempfile.mkstemp", "tempfile.mkdtemp",
})

TOUCHES: list[tuple[str, str]] = []


def _watch(root: str):
    prefix = root.rstrip(os.sep) + os.sep

    def hook(event: str, args: tuple) -> None:
        if event not in PATH_EVENTS:
            return
        for arg in args:
            if not isinstance(arg, str | bytes | os.PathLike):
                continue
            try:
                path = os.path.realpath(os.fsdecode(arg))
            except (TypeError, ValueError, OSError):
                continue
            if path == root or path.startswith(prefix):
                TOUCHES.append((event, path))

    return hook


def dask_setup(worker) -> None:
    """dask's preload entry point: install the hook, expose the record on ``worker``."""
    root = os.path.realpath(os.environ["HAMMERSTUDY_WATCH_DIR"])
    sys.addaudithook(_watch(root))
    worker.hammerstudy_touches = TOUCHES
