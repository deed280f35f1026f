"""``python -m hammerstudy.app.collect DIR``: gather a sweep's or a study's Parquet parts
into ``DIR/results.parquet`` (the end of a multirun does this by itself)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..study.store import StoreError
from .callbacks import collect_sweep


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("directory", type=Path, help="a sweep or study store directory")
    args = parser.parse_args(argv)
    if not args.directory.is_dir():
        print(f"hammerstudy collect: error: {args.directory} is not a directory", file=sys.stderr)
        return 2
    try:
        path = collect_sweep(args.directory)
    except StoreError as error:
        print(f"hammerstudy collect: error: {error}", file=sys.stderr)
        return 2
    print(f"collected into {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
