"""What a study's report ran from, as its last section (every kind's, one function).

A report is read later, away from the command that wrote it; its "Inputs" section
says which study (kind, id, store), which study file, which ``study.*`` settings and
which overrides every row started from, and the command that runs it again (which
resumes it: its rows are stored).
"""

from __future__ import annotations

import re
import shlex
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from .common import md

__all__ = ["INPUTS_HEADING", "append_inputs"]

#: The heading of the section (one per report).
INPUTS_HEADING = "## Inputs"
#: ``scheme://user:password@`` (an Optuna storage URL): the password is not written.
_URL_PASSWORD = re.compile(r"(://[^:/@\s]*:)[^@\s]*@")


def _code(text: str) -> str:
    return f"`{md(text)}`"


def _safe(value: Any) -> str:
    return _URL_PASSWORD.sub(r"\1***@", str(value))


def append_inputs(report: Path, *, kind: str, study_id: str, store: Path, study_file: str,
                  design: str, description: str, settings: Mapping[str, Any],
                  base_overrides: Sequence[str], command_overrides: Sequence[str]) -> Path:
    """Add the "Inputs" section to ``report`` (``report.md``, written by the kind's
    report); ``study_file`` is where its study file was found, ``design`` how the
    command named it (``study.design``). ``settings`` are the ``study.*`` values the
    kind reads beyond where and how its rows run; ``base_overrides`` what every row
    starts from (the study file's overrides, then ``command_overrides``, the command
    line's). Returns ``report``."""
    settings = {k: _safe(v) for k, v in settings.items()}
    values = ", ".join(f"`study.{k}={v}`" for k, v in settings.items()) or "none of its own"
    base = " ".join(base_overrides)
    command = shlex.join(["python", "-m", "hammerstudy", f"study={kind}",
                          f"study.design={design}", f"study.name={study_id}",
                          f"study.store_dir={store.parent}",
                          *[f"study.{k}={v}" for k, v in settings.items()],
                          *command_overrides])
    lines = [
        "", INPUTS_HEADING, "",
        f"- **Study:** `study={kind}`, id {_code(study_id)}; its rows are in "
        f"{_code(str(store))} (`results.parquet`).",
        f"- **Study file:** {_code(study_file)}" + (f" ({md(description)})." if description
                                                   else "."),
        f"- **Settings:** {values}.",
        "- **Every row starts from:** " + (f"{_code(base)} (the study file's overrides, then "
                                           "the command line's)" if base else
                                           "the package's configuration (no overrides)")
        + ".",
        f"- **To run it again** (stored rows are not run again): {_code(command)}",
        "",
    ]
    text = report.read_text()
    report.write_text(text.rstrip("\n") + "\n" + "\n".join(lines))
    return report
