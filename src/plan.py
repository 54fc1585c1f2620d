"""Carry out the plans of claims tables: train every planned run not done yet, archive it, record it.

    python src/plan.py docs/results/modality_converged/plan.yaml                  # one run at a time, 1 thread
    python src/plan.py docs/results/*_converged/plan.yaml --jobs 2 --commit       # 2 runs at once, each committed
    python src/plan.py docs/results/modality_converged/plan.yaml --list           # what is left, no training

Runs train under ``--runs`` (default ``logs/plans/<table>/<row>_s<seed>``); a cut session resumes them with
the same command. Details: ``minklocpp.tasks.run_plan`` and docs/statistics.md ("A plan before the runs").
"""

import argparse
import logging
import shlex
import sys
from pathlib import Path

from minklocpp.reporting.plans import load_plan
from minklocpp.tasks.run_plan import Runner, jobs, train_command


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("plans", nargs="+", help="plan files (docs/results/<table>/plan.yaml)")
    ap.add_argument("--runs", default="logs/plans", help="where the planned runs train (default: logs/plans)")
    ap.add_argument("--threads", default="1", help="threads= of each run (default 1; 'auto' for the suite's choice)")
    ap.add_argument("--jobs", type=int, default=1, help="runs trained at once (default 1)")
    ap.add_argument("--max-runs", type=int, help="stop after this many runs")
    ap.add_argument("--commit", action="store_true", help="git-commit each archived run and its plan update")
    ap.add_argument("--list", action="store_true", help="print the pending runs and their commands, train nothing")
    args = ap.parse_args()
    if args.jobs < 1 or (args.max_runs is not None and args.max_runs < 1):
        ap.error("--jobs and --max-runs must be at least 1")
    logging.basicConfig(level=logging.INFO, format="[%(asctime)s] plan: %(message)s", datefmt="%H:%M:%S")
    try:
        plans = [load_plan(p) for p in args.plans]
    except (OSError, ValueError) as e:
        print(f"plan: {e}", file=sys.stderr)
        return 1
    todo = [j for p in plans for j in jobs(p, Path(args.runs))][: args.max_runs]  # plan by plan, as given
    for p in plans:
        print(f"{p.path}: {p.progress}, {len(p.pending())} to train here")
    if args.list:
        for j in todo:
            print(f"  {j.name}: {shlex.join(train_command(j, args.threads))}")
        return 0
    failed = Runner(args.threads, args.jobs, args.commit, repo=Path.cwd()).run(todo)
    if failed:
        print("plan: failed (not archived): " + "; ".join(failed), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
