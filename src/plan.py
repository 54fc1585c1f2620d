"""Carry out the plans of claims tables: train every planned run not done yet, archive it, record it.

    python src/plan.py docs/results/modality_converged/plan.yaml                  # one run at a time, 1 thread
    python src/plan.py docs/results/*_converged/plan.yaml --jobs 2 --commit       # 2 runs at once, each committed
    python src/plan.py docs/results/modality_converged/plan.yaml --list           # what is left, no training

Runs train under ``--runs`` (default ``logs/plans/<table>/<row>_s<seed>``); a cut session resumes them with
the same command. ``--freeze`` trains with the code of the commit at HEAD, checked out once into
``<runs>/.code/<commit>``, so that the working tree can be edited while a plan runs (each new run would
otherwise import the code as it is at its start). Details: ``minklocpp.tasks.run_plan`` and
docs/statistics.md ("A plan before the runs").
"""

import argparse
import logging
import os
import shlex
import subprocess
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
    ap.add_argument("--freeze", action="store_true", help="train with HEAD's code checked out under <runs>/.code/")
    args = ap.parse_args()
    if args.jobs < 1 or (args.max_runs is not None and args.max_runs < 1):
        ap.error("--jobs and --max-runs must be at least 1")
    logging.basicConfig(level=logging.INFO, format="[%(asctime)s] plan: %(message)s", datefmt="%H:%M:%S")
    if args.freeze:
        try:
            return freeze(args)
        except (OSError, RuntimeError) as e:
            print(f"plan: --freeze: {e}", file=sys.stderr)
            return 1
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


def _git(*argv: str) -> str:
    out = subprocess.run(["git", *argv], capture_output=True, text=True)
    if out.returncode != 0:
        raise RuntimeError(f"git {' '.join(argv)}: {out.stderr.strip() or 'failed'}")
    return out.stdout.strip()


def freeze(args: argparse.Namespace) -> int:
    """Check out HEAD into ``<runs>/.code/<commit>`` (once) and run this command again from there, without
    --freeze, with absolute paths and ``MINKLOCPP_ROOT`` at this checkout (data, logs and the results folders
    stay here). Refuses while src/ or conf/ have uncommitted changes: a plan's runs come from one commit."""
    root = Path(_git("rev-parse", "--show-toplevel"))
    dirty = _git("status", "--porcelain", "--", str(root / "src"), str(root / "conf"))
    if dirty:
        raise RuntimeError(
            "src/ or conf/ has uncommitted changes, which the frozen code would not have; commit them first:\n" + dirty
        )
    commit = _git("rev-parse", "HEAD")
    runs = Path(args.runs).resolve()
    code = runs / ".code" / commit[:12]
    if not (code / "src" / "plan.py").is_file():
        code.parent.mkdir(parents=True, exist_ok=True)
        _git("worktree", "add", "--detach", str(code), commit)
    argv = [
        sys.executable,
        str(code / "src" / "plan.py"),
        *(str(Path(p).resolve()) for p in args.plans),
        "--runs",
        str(runs),
        "--threads",
        str(args.threads),
        "--jobs",
        str(args.jobs),
    ]
    argv += ["--max-runs", str(args.max_runs)] * (args.max_runs is not None) + ["--commit"] * args.commit
    argv += ["--list"] * args.list
    logging.getLogger("plan").info("code of %s from %s", commit[:12], code)
    os.execve(sys.executable, argv, {**os.environ, "MINKLOCPP_ROOT": os.environ.get("MINKLOCPP_ROOT", str(root))})
    return 0  # not reached


if __name__ == "__main__":
    sys.exit(main())
