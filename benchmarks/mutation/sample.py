"""Thin a cosmic-ray session to what the benchmark's CPU budget can run.

Two steps, both recorded in the session as SKIPPED work items (``cr-report`` lists
them as skipped, so the share covered stays visible):

1. operator exclusion: a binary operator is replaced only by ``+ - * /`` (not by
   ``// % ** << >> & | ^ @``), a comparison only by another ordering or equality
   (not by ``is``/``in``), and ``NumberReplacer`` is kept. The excluded replacements
   are almost always killed by the same tests as the kept ones, or are equivalent;
2. a seeded random sample of ``--keep`` of the remaining work items.

    python sample.py SESSION.sqlite --keep 40 --seed 18
"""

from __future__ import annotations

import argparse
import random
import re

from cosmic_ray.work_db import WorkDB, use_db
from cosmic_ray.work_item import WorkerOutcome, WorkResult

EXCLUDED = re.compile(
    r".*ReplaceBinaryOperator_\w+_(FloorDiv|Mod|Pow|LShift|RShift|BitAnd|BitOr|BitXor|MatMult)$"
    r"|.*ReplaceComparisonOperator_\w+_(Is|IsNot|In|NotIn)$"
    r"|.*ReplaceBinaryOperator_(BitOr|BitAnd|BitXor|LShift|RShift)_\w+$"
)


def _where(item) -> tuple:
    m = item.mutations[0]
    return (str(m.module_path), tuple(m.start_pos), m.operator_name, m.occurrence)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("session")
    parser.add_argument("--keep", type=int, required=True)
    parser.add_argument("--seed", type=int, default=18)
    args = parser.parse_args(argv)
    with use_db(args.session, WorkDB.Mode.open) as db:
        # in source order (job ids are random), so a seed picks the same mutants again
        pending = sorted(db.pending_work_items, key=_where)
        total = len(pending)
        excluded = {w.job_id for w in pending
                    if any(EXCLUDED.match(m.operator_name) for m in w.mutations)}
        db.set_multiple_results(sorted(excluded), WorkResult(
            output="excluded operator", worker_outcome=WorkerOutcome.SKIPPED))
        left = [w for w in pending if w.job_id not in excluded]
        rng = random.Random(args.seed)
        kept = set(w.job_id for w in rng.sample(left, min(args.keep, len(left))))
        db.set_multiple_results([w.job_id for w in left if w.job_id not in kept], WorkResult(
            output="not sampled", worker_outcome=WorkerOutcome.SKIPPED))
    print(f"{args.session}: {total} mutants, {len(excluded)} excluded operators, "
          f"{len(left)} left, {len(kept)} sampled ({100 * len(kept) / max(total, 1):.1f} %)")


if __name__ == "__main__":
    main()
