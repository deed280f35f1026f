"""Run the surviving mutants of cosmic-ray sessions again, one at a time, against a
test command (after new tests were written): which of them the tests now kill.

    python recheck.py CLONE SESSION.sqlite [SESSION.sqlite ...] -- TEST COMMAND ...

CLONE is a git clone of the project (each mutant is applied there with ``git apply``
and reverted with ``git checkout``); never the working checkout.
"""

from __future__ import annotations

import os
import re
import signal
import sqlite3
import subprocess
import sys
from pathlib import Path

#: A test run longer than this is a mutant that loops [s].
TIMEOUT_S = 300.0


def survivors(session: Path) -> list[tuple[str, str]]:
    db = sqlite3.connect(session)
    rows = db.execute("select job_id, diff from work_results "
                      "where lower(test_outcome) = 'survived'").fetchall()
    return [(job, diff) for job, diff in rows]


def main(argv: list[str]) -> int:
    split = argv.index("--")
    clone, sessions, command = Path(argv[0]), argv[1:split], argv[split + 1:]
    status = 0
    for session in sessions:
        for job, diff in survivors(Path(session)):
            patch = diff[diff.index("--- a/"):] if "--- a/" in diff else diff
            # cosmic-ray's diff closes with an empty context line past the end of the file
            patch = re.sub(r"(\n \n?)+$", "\n", patch.rstrip("\n") + "\n")
            where = re.search(r"@@ -(\d+)", patch)
            subprocess.run(["git", "checkout", "-q", "--", "hammerstudy"], cwd=clone, check=True)
            applied = subprocess.run(["git", "apply", "--recount", "-"], cwd=clone,
                                     input=patch, text=True, capture_output=True)
            if applied.returncode:
                print(f"{Path(session).stem} {job[:8]}: the diff does not apply: "
                      f"{applied.stderr.strip()}")
                status = 1
                continue
            proc = subprocess.Popen(command, cwd=clone, stdout=subprocess.DEVNULL,
                                    stderr=subprocess.DEVNULL, start_new_session=True)
            try:
                verdict = "killed" if proc.wait(timeout=TIMEOUT_S) else "SURVIVES"
            except subprocess.TimeoutExpired:  # a mutant that loops: killed, as cosmic-ray says
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
                verdict = "killed (timeout)"
            first = next((line for line in patch.splitlines()
                          if line.startswith("+") and not line.startswith("+++")), "")
            print(f"{Path(session).stem} {job[:8]} line {where.group(1) if where else '?'}: "
                  f"{verdict}: {first.strip()}")
            subprocess.run(["git", "checkout", "-q", "--", "hammerstudy"], cwd=clone, check=True)
    return status


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
