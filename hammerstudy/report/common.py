"""Helpers shared by the reports: Markdown tables, number formatting, figures, the
factor table, metric checks.

Every report writes into one output directory and returns the path of its
``report.md``, whose images are linked relatively, so the directory can be moved or
published as a whole. No report module knows Hydra or the model: they take analysis
results of :mod:`hammerstudy.study.sensitivity` or a plain results frame.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

__all__ = [
    "check_metrics", "META_COLUMNS", "PLOTTED_STATUSES", "DIGITS", "factor_info", "factor_lines",
    "finite", "fmt_g", "md", "md_table", "fmt_num", "pyplot", "save_figure", "select_rows", "slug",
    "unique_slugs",
]

#: Record columns that are bookkeeping, never metrics (see the runner).
META_COLUMNS = ("sample_index", "status", "error", "kind")
#: Row statuses whose metrics a grid report plots (the store's ``ok`` and
#: ``weak-regime``; ``failed`` rows have none).
PLOTTED_STATUSES = ("ok", "weak-regime")

DIGITS = 3


# --------------------------------------------------------------------------------------
# small helpers
# --------------------------------------------------------------------------------------
def check_metrics(requested: Iterable[str], available: Iterable[str]) -> None:
    """Raise a one-line ``ValueError`` if any of ``requested`` is not in ``available``.

    ``unknown metric 'x' in report: available metrics are a, b, c``.
    """
    available = list(available)
    unknown = [m for m in requested if m not in available]
    if not unknown:
        return
    avail = ", ".join(map(str, available)) if available else "(none)"
    if len(unknown) == 1:
        head = f"unknown metric {unknown[0]!r}"
    else:
        head = "unknown metrics " + ", ".join(repr(m) for m in unknown)
    raise ValueError(f"{head} in report: available metrics are {avail}")


def select_rows(
    requested: Sequence[str] | None, available: Sequence[str], what: str = "metrics"
) -> list[str]:
    if requested is None:
        return list(available)
    if isinstance(requested, str):
        requested = [requested]
    requested = list(requested)
    if not requested:
        raise ValueError(f"{what}: no metric requested")
    check_metrics(requested, available)
    return list(dict.fromkeys(requested))


def slug(name: str) -> str:
    """A file-name-safe form of a metric/factor name (dots and dashes kept)."""
    s = re.sub(r"[^\w.\-]+", "_", str(name)).strip("._")
    return s or "unnamed"


def unique_slugs(names: Sequence[str]) -> dict[str, str]:
    out: dict[str, str] = {}
    used: set[str] = set()
    for n in names:
        base = s = slug(n)
        k = 2
        while s in used:
            s = f"{base}_{k}"
            k += 1
        used.add(s)
        out[n] = s
    return out


def md(text: Any) -> str:
    """Escape a value for a Markdown table cell."""
    return str(text).replace("|", r"\|").replace("\n", " ")


def md_table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> list[str]:
    lines = ["| " + " | ".join(md(h) for h in header) + " |"]
    lines.append("|" + "|".join("---" for _ in header) + "|")
    lines += ["| " + " | ".join(md(c) for c in row) + " |" for row in rows]
    return lines


def finite(x: Any) -> bool:
    try:
        return math.isfinite(float(x))
    except (TypeError, ValueError):
        return False


def fmt_num(x: Any, digits: int = DIGITS) -> str:
    return f"{float(x):.{digits}f}" if finite(x) else "n/a"


def fmt_g(x: Any) -> str:
    return f"{float(x):.4g}" if finite(x) else "n/a"


def pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig: Any, path: Path) -> Path:
    plt = pyplot()
    fig.tight_layout()
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)
    return path


def factor_info(factors: Iterable[Any] | None) -> list[dict[str, Any]]:
    """Factors given as :class:`~hammerstudy.study.design.Factor`, mappings
    (``name, low, high[, scale, units]``), ``(name, low, high[, units])`` tuples or
    bare names → uniform dicts."""
    out = []
    for i, f in enumerate(factors or ()):
        if isinstance(f, str):
            d: dict[str, Any] = {"name": f}
        elif isinstance(f, Mapping):
            d = dict(f)
        elif isinstance(f, tuple | list):
            d = dict(zip(("name", "low", "high", "units"), f, strict=False))
        elif hasattr(f, "name"):
            d = {
                k: getattr(f, k)
                for k in ("name", "low", "high", "scale", "units", "unit")
                if hasattr(f, k)
            }
        else:
            raise ValueError(f"factors[{i}]: expected a Factor, mapping or name, got {f!r}")
        if "name" not in d:
            raise ValueError(f"factors[{i}]: no 'name' in {f!r}")
        if "units" not in d and "unit" in d:
            d["units"] = d.pop("unit")
        out.append(d)
    return out


def factor_lines(factors: list[dict[str, Any]]) -> list[str]:
    if not factors:
        return []
    rows = []
    for d in factors:
        rows.append(
            (
                f"`{d['name']}`",
                fmt_g(d["low"]) if "low" in d else "",
                fmt_g(d["high"]) if "high" in d else "",
                d.get("scale", "linear") if "low" in d else "",
                d.get("units") or "",
            )
        )
    return [
        "",
        "Factors (sampled uniformly on [low, high]; log: uniform in log10):",
        "",
        *md_table(("factor", "low", "high", "scale", "units"), rows),
    ]
