"""Carry out a plan (``docs/results/<table>/plan.yaml``): train its runs not done yet, archive each the moment
it finishes, record its seed in the plan's ``done`` list, and optionally commit both (with the tables ``make tables``
regenerates from them).

Each planned run trains in its own folder, ``<runs root>/<table>/<row>_s<seed>`` (``src/train.py`` with the
arm's overrides, ``seed=`` and ``threads=``; the run's config is the arm's, nothing else is added). A folder
that already holds a finished run is archived without training; one that holds an interrupted run with a
checkpoint is resumed (``ckpt_path=<folder>``); one without a checkpoint is moved aside to
``<folder>.interrupted-<n>`` (never deleted) and the run starts again. A failed run stops nothing else but is
neither archived nor recorded; the command exits non-zero at the end. Arms whose runs come ``from`` another
table are not trained here: archiving a run of that table's arm records the seed in both plans.

Under a plan's ``plateau`` rule a finished run that misses the plateau is continued before it is filed: its
summaries move to ``<folder>/budget_<epochs>/`` (kept) and it resumes from its last checkpoint with
``trainer.max_epochs`` raised by the rule's step (``resume_allow_overrides=true``, recorded in the run's
``resume_overrides.yaml``), until it meets the criterion or reaches the rule's ``max_epochs``. Done runs the rule
continues (archived before the rule applied to them) come first, as jobs of their own; their archive is replaced.
"""

from __future__ import annotations

import logging
import re
import shlex
import shutil
import subprocess
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

from minklocpp.reporting.archive import archive_name, archive_runs
from minklocpp.reporting.plans import Plan, PlannedRun, load_plan, record_done
from minklocpp.reporting.runs import find_runs, load_run

log = logging.getLogger(__name__)

TRAIN_SCRIPT = Path(__file__).resolve().parents[2] / "train.py"


def slug(row: str) -> str:
    """A row label as a folder name: 'RGB + 3D' -> 'rgb_3d', 'α = 0.5, β = 0' -> 'alpha_0.5_beta_0'."""
    text = row.replace("α", "alpha").replace("β", "beta").lower()
    return re.sub(r"[^a-z0-9.]+", "_", text).strip("_")


@dataclass(frozen=True)
class Job:
    """One planned run and where it trains."""

    plan: Plan
    planned: PlannedRun
    run_dir: Path

    @property
    def name(self) -> str:
        return f"{self.plan.table}: {self.planned.arm.row}, seed {self.planned.seed}"


def jobs(plan: Plan, runs_root: Path) -> list[Job]:
    """The plan's done runs to train longer (its ``plateau`` rule), then its pending runs (seed-major), each with
    its run folder under ``runs_root``."""
    longer = [PlannedRun(plan.arm(row), seed) for row, seed, _ in plan.to_extend if plan.arm(row).source is None]
    return [Job(plan, p, runs_root / plan.table / f"{slug(p.arm.row)}_s{p.seed}") for p in [*longer, *plan.pending()]]


def _finished(run_dir: Path) -> bool:
    return (run_dir / "finished.json").is_file() and (run_dir / "results.json").is_file()


def train_command(job: Job, threads: int | str, python: str = sys.executable) -> list[str]:
    """The command that trains (or resumes) ``job`` in its folder."""
    if (job.run_dir / "checkpoints" / "last.ckpt").is_file():
        return [python, str(TRAIN_SCRIPT), f"ckpt_path={job.run_dir}", f"threads={threads}"]
    return [
        python,
        str(TRAIN_SCRIPT),
        *shlex.split(job.planned.arm.overrides),
        f"seed={job.planned.seed}",
        f"threads={threads}",
        f"hydra.run.dir={job.run_dir}",
    ]


def continue_command(job: Job, epochs: int, threads: int | str, python: str = sys.executable) -> list[str]:
    """The command that continues ``job``'s finished (reopened) run to ``epochs`` epochs."""
    return [
        python,
        str(TRAIN_SCRIPT),
        f"ckpt_path={job.run_dir}",
        f"trainer.max_epochs={epochs}",
        "resume_allow_overrides=true",
        f"threads={threads}",
    ]


REOPENED = ("results.json", "finished.json", "diagnostics.json", "descriptors.npz")


def reopen(run_dir: Path, epochs: int) -> Path:
    """Move a finished run's summaries (``REOPENED``) to ``<run_dir>/budget_<epochs>/`` (``budget_<epochs>.<n>``
    when that exists: a continuation that was interrupted) so that it can be resumed; returns that folder."""
    kept, n = run_dir / f"budget_{epochs}", 1
    while kept.exists():
        kept, n = run_dir / f"budget_{epochs}.{n}", n + 1
    kept.mkdir()
    for name in REOPENED:
        if (run_dir / name).is_file():
            (run_dir / name).rename(kept / name)
    return kept


def _set_aside(run_dir: Path) -> Path:
    n = 1
    while (aside := run_dir.with_name(f"{run_dir.name}.interrupted-{n}")).exists():
        n += 1
    run_dir.rename(aside)
    return aside


def plans_sharing(plan: Plan, row: str, results_root: Path) -> list[tuple[Path, str]]:
    """(plan file, row) of every arm under ``results_root`` whose runs come from ``plan``'s arm ``row``."""
    out = []
    for path in sorted(results_root.glob("*/plan.yaml")):
        other = load_plan(path)
        out += [(path, a.row) for a in other.arms if a.source == (plan.table, row)]
    return out


class Runner:
    """Trains jobs (``jobs_at_once`` in parallel, each at ``threads``) and files each finished run."""

    def __init__(
        self,
        threads: int | str = 1,
        jobs_at_once: int = 1,
        commit: bool = False,
        repo: Path | None = None,
        python: str = sys.executable,
    ) -> None:
        self.threads, self.jobs_at_once, self.commit, self.python = threads, jobs_at_once, commit, python
        self.repo = repo
        self._lock = threading.Lock()  # one archive / plan edit / commit at a time

    def run(self, todo: list[Job]) -> list[str]:
        """Train and file every job; returns the names of the jobs that failed."""
        with ThreadPoolExecutor(max_workers=max(1, self.jobs_at_once)) as pool:
            results = list(pool.map(self._one, todo))
        return [j.name for j, ok in zip(todo, results) if not ok]

    def _one(self, job: Job) -> bool:
        if not _finished(job.run_dir):
            if job.run_dir.exists() and not (job.run_dir / "checkpoints" / "last.ckpt").is_file():
                log.warning("%s: %s holds no checkpoint; moved to %s", job.name, job.run_dir, _set_aside(job.run_dir))
            if not self._train(job, train_command(job, self.threads, self.python)):
                return False
        while job.plan.plateau is not None and (epochs := job.plan.plateau.next_budget(run := load_run(job.run_dir))):
            if not (job.run_dir / "checkpoints" / "last.ckpt").is_file():
                log.error(
                    "%s: the plateau rule continues it to %d epochs, but %s has no checkpoints/last.ckpt",
                    job.name,
                    epochs,
                    job.run_dir,
                )
                return False
            done = int(run.config.trainer.max_epochs)
            log.info(
                "%s: plateau missed at %d epochs; continuing to %d (summaries kept in %s)",
                job.name,
                done,
                epochs,
                reopen(job.run_dir, done),
            )
            if not self._train(job, continue_command(job, epochs, self.threads, self.python)):
                return False
        with self._lock:
            self.file(job)
        return True

    def _train(self, job: Job, cmd: list[str]) -> bool:
        """Run ``cmd`` (its output appended to ``<folder>.out``); True when the run is finished."""
        job.run_dir.parent.mkdir(parents=True, exist_ok=True)
        log.info("%s: %s", job.name, shlex.join(cmd))
        start = time.monotonic()
        with open(job.run_dir.parent / f"{job.run_dir.name}.out", "a") as out:
            rc = subprocess.call(cmd, stdout=out, stderr=subprocess.STDOUT, cwd=TRAIN_SCRIPT.parents[1])
        minutes = (time.monotonic() - start) / 60
        if rc != 0 or not _finished(job.run_dir):
            log.error("%s failed (exit %d after %.1f min); see %s.out", job.name, rc, minutes, job.run_dir)
            return False
        log.info("%s finished in %.1f min", job.name, minutes)
        return True

    def file(self, job: Job) -> list[Path]:
        """Archive the finished run into its plan's folder and record its seed (in every plan sharing the arm);
        commit those paths when asked. Returns the paths written."""
        folder = job.plan.path.parent
        runs = [r for r in find_runs([job.run_dir]) if r.path.resolve() == job.run_dir.resolve()]
        if len(runs) != 1:
            raise ValueError(f"{job.run_dir}: expected one finished run, found {len(runs)}")
        target = folder / archive_name(runs[0])
        if target.exists() and (target / "results.json").read_bytes() != (job.run_dir / "results.json").read_bytes():
            # the run trained longer since it was archived (plateau rule): its new summaries replace the old
            # (which stay in the git history and in the run's budget_<epochs>/ folder)
            old = target.with_name(target.name + ".replaced")
            target.rename(old)
            try:
                written = archive_runs(runs, folder)
            except BaseException:
                old.rename(target)
                raise
            shutil.rmtree(old)
        else:
            written = [target] if target.exists() else archive_runs(runs, folder)
        plans = [(job.plan.path, job.planned.arm.row), *plans_sharing(job.plan, job.planned.arm.row, folder.parent)]
        for path, row in plans:
            record_done(path, row, job.planned.seed)
        paths = [*written, *(p for p, _ in plans)]
        if self.commit:
            paths += self._regenerate_tables(job)
            self._commit(job, paths)
        return paths

    def _regenerate_tables(self, job: Job) -> list[Path]:
        """``make tables`` in the repository, so the committed tables and their copies follow each archived run
        (tests/reporting/test_committed_results.py holds them to it); the files it may change, or none."""
        repo = self.repo or Path.cwd()
        if not (repo / "Makefile").is_file() or not re.search(r"^tables:", (repo / "Makefile").read_text(), re.M):
            return []
        out = subprocess.run(["make", "-s", "tables"], cwd=repo, capture_output=True, text=True)
        if out.returncode != 0:
            log.error(
                "%s: make tables failed (the run is archived; regenerate by hand): %s", job.name, out.stderr[-500:]
            )
            return []
        return [
            repo / "docs" / "results" / "tables.md",
            repo / "docs" / "results" / "claims.md",
            repo / "docs" / "results.md",
        ]

    def _commit(self, job: Job, paths: list[Path]) -> None:
        rel = [str(p) for p in paths]
        code = subprocess.run(["git", "rev-parse", "HEAD"], cwd=TRAIN_SCRIPT.parents[1], capture_output=True, text=True)
        epochs = load_run(job.run_dir).config.trainer.max_epochs
        longer = f" ({epochs} epochs)" if (job.run_dir / "resume_overrides.yaml").is_file() else ""
        message = (
            f"results: {job.plan.table} {job.planned.arm.row}, seed {job.planned.seed}{longer}\n\n"
            f"Planned run of {job.plan.path} ({job.plan.budget}), trained by src/plan.py in {job.run_dir}\n"
            f"with the code of commit {code.stdout.strip() or 'unknown (not a git checkout)'}."
        )
        for attempt in range(5):  # another git command may hold the index lock for a moment
            add = subprocess.run(["git", "add", "--", *rel], cwd=self.repo, capture_output=True, text=True)
            done = (
                add.returncode == 0
                and subprocess.run(
                    ["git", "commit", "-q", "-m", message, "--", *rel], cwd=self.repo, capture_output=True, text=True
                ).returncode
                == 0
            )
            if done:
                log.info("%s: committed %s", job.name, ", ".join(rel))
                return
            time.sleep(2 + 3 * attempt)
        log.error("%s: archived and recorded, but the commit failed; commit %s by hand", job.name, " ".join(rel))
