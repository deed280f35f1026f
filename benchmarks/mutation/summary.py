"""Counts of every cosmic-ray session under a directory, and the surviving mutants.

    python summary.py SESSIONS_DIR
"""

from __future__ import annotations

import sqlite3
import sys
from pathlib import Path


def main(folder: str) -> None:
    rows = []
    survivors = []
    for path in sorted(Path(folder).glob("*.sqlite")):
        db = sqlite3.connect(path)
        total = db.execute("select count(*) from work_items").fetchone()[0]
        results = [(str(w).lower(), str(t).lower(), o, j) for w, t, o, j in db.execute(
            "select worker_outcome, test_outcome, output, job_id from work_results")]
        skipped = sum(r[0] == "skipped" for r in results)
        ran = [r for r in results if r[0] != "skipped"]
        timeout = sum(r[1] == "killed" and r[2] == "timeout" for r in ran)
        killed = sum(r[1] == "killed" for r in ran) - timeout
        survived = [r for r in ran if r[1] == "survived"]
        incompetent = sum(r[1] == "incompetent" or r[0] in ("exception", "abnormal")
                          for r in ran)
        pending = total - len(results)
        rows.append((path.stem, total, skipped, len(ran), killed, timeout, len(survived),
                     incompetent, pending))
        for r in survived:
            spec = db.execute("select module_path, operator_name, occurrence, start_pos_row, "
                              "start_pos_col from mutation_specs where job_id = ?",
                              (r[3],)).fetchone()
            survivors.append((path.stem, *spec))
    head = ("module", "mutants", "skipped", "run", "killed", "timeout", "survived",
            "incompetent", "pending")
    print(" | ".join(head))
    for row in rows:
        print(" | ".join(str(v) for v in row))
    sums = [sum(r[i] for r in rows) for i in range(1, len(head))]
    print(" | ".join(["all", *map(str, sums)]))
    print()
    print("survivors (module, file, operator, occurrence, line, column):")
    for s in survivors:
        print("  " + " ".join(str(v) for v in s))


if __name__ == "__main__":
    main(sys.argv[1])
