"""A command's run directory is checked before anything is written into it.

Hydra saves the composed config (``.hydra/config.yaml``, ``hydra.yaml``, ``overrides.yaml``) into the run
directory before the task runs, so a launch the suite refuses afterwards (a finished run, a live one, a
training run given to eval.py) would still relabel that directory. The configs therefore set
``hydra.output_subdir: null`` and hold the log file's records until the directory is claimed
(:class:`RunLogHandler`, ``hydra/job_logging: minklocpp``); each task captures Hydra's files at its start
(:meth:`Launch.start`), checks its run directory
(:meth:`Launch.check`, :func:`minklocpp.io.check_output_folder`: new, empty, or a run directory of the
same command) and writes the files itself (:meth:`Launch.record`) once every check passed. The same holds
for every job of a multirun (``hydra.sweep.dir/<subdir>``): each job checks its own directory.
"""

from __future__ import annotations

import collections
import logging
import os
from dataclasses import dataclass, field
from pathlib import Path

from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from omegaconf import DictConfig, OmegaConf

from minklocpp.io import check_output_folder
from minklocpp.run_dir import RunDir

# the run directories this process has claimed (checked, then recorded): only these get log lines
_CLAIMED: set[str] = set()


def _key(folder: str | os.PathLike) -> str:
    return os.path.realpath(folder)


class RunLogHandler(logging.FileHandler):
    """Hydra's job log file (``<run>/<task>.log``; conf/hydra/job_logging/minklocpp.yaml) that holds
    its records in memory until the task claimed the run directory (:meth:`Launch.record`), then writes them
    and everything after. A refused launch (a finished or live run, a training run given to eval.py) thus
    never opens, let alone appends to, the log file of the directory it was refused. ``delay`` is always on;
    at most ``held`` records wait (the oldest are dropped beyond)."""

    def __init__(
        self,
        filename: str,
        mode: str = "a",
        encoding: str | None = None,
        delay: bool = True,
        errors: str | None = None,
        held: int = 10_000,
    ) -> None:
        super().__init__(filename, mode, encoding, delay=True, errors=errors)
        self._held: collections.deque[logging.LogRecord] | None = collections.deque(maxlen=held)

    def emit(self, record: logging.LogRecord) -> None:
        if self._held is not None:
            if _key(os.path.dirname(self.baseFilename)) not in _CLAIMED:
                self._held.append(record)
                return
            held, self._held = self._held, None
            for r in held:
                super().emit(r)
        super().emit(record)


_RUN_KINDS = {"train": "training run", "eval": "evaluation run"}


def run_kind(task_name: str) -> str:
    """The artefact kind of a command's run directory: ``training run``, ``evaluation run``, else
    ``"<task_name> run"`` (``index run``, ``baseline run``, ``prepare run``, ...)."""
    return _RUN_KINDS.get(task_name, f"{task_name} run")


@dataclass
class Launch:
    """The run directory of one job and Hydra's files of its launch, captured before anything is written.

    Attributes:
        run_dir: Hydra's output directory of this job (None outside a Hydra app).
        kind: the artefact kind the directory is marked with (:func:`run_kind`).
        option: the setting that chose the directory, for messages.
        files: path in the run directory (``RunDir.CONFIG``, ``RunDir.HYDRA_CONFIG``, ``RunDir.OVERRIDES``) -> text,
            the files Hydra would have written (empty where Hydra wrote them: ``hydra.output_subdir`` set on the
            command line).
    """

    run_dir: Path | None
    kind: str
    option: str = "hydra.run.dir"
    files: dict[str, str] = field(default_factory=dict)
    # paths.output_dir where it is not the run directory (set on the command line): the task writes there too
    output_dir: Path | None = None
    holds_run: dict[Path, bool] = field(default_factory=dict)

    @classmethod
    def start(cls, cfg: DictConfig) -> Launch:
        """Capture the job's run directory and Hydra's files from the task's config (call first in a task)."""
        kind = run_kind(str(cfg.get("task_name") or "run"))
        if not HydraConfig.initialized():
            return cls(None, kind)
        hc = HydraConfig.get()
        option = "hydra.sweep.dir/hydra.sweep.subdir" if hc.mode == RunMode.MULTIRUN else "hydra.run.dir"
        files = {}
        if hc.output_subdir is None:
            files = {
                RunDir.CONFIG: OmegaConf.to_yaml(cfg),
                RunDir.HYDRA_CONFIG: OmegaConf.to_yaml(HydraConfig.instance().cfg),
                RunDir.OVERRIDES: OmegaConf.to_yaml(hc.overrides.task),
            }
        run_dir = Path(hc.runtime.output_dir)
        output_dir = OmegaConf.select(cfg, "paths.output_dir", default=None)
        output_dir = Path(output_dir) if output_dir and Path(output_dir).absolute() != run_dir.absolute() else None
        return cls(run_dir, kind, option, files, output_dir)

    def folders(self) -> dict[Path, str]:
        """The folders this launch writes as its run directory, with the setting that chose each."""
        out = {self.run_dir: self.option} if self.run_dir is not None else {}
        if self.output_dir is not None:
            out[self.output_dir] = "paths.output_dir"
        return out

    def check(self) -> Launch:
        """Refuse (:class:`minklocpp.io.OutputFolderError`) a run directory that holds anything but a run
        directory of this command; nothing is written."""
        for folder, option in self.folders().items():
            self.holds_run[folder] = check_output_folder(folder, self.kind, option)
        return self

    def claim(self) -> None:
        """From now on the log file of the run directory is written (:class:`RunLogHandler`); :meth:`record`
        claims, a process that writes no files of its own there (a DDP child, a resume launched into its own
        run directory) calls this alone."""
        for folder in self.folders():
            _CLAIMED.add(_key(folder))

    def record(self) -> None:
        """Mark the run directory (:meth:`RunDir.mark`), write Hydra's files into its ``.hydra/``
        (:meth:`RunDir.write_files`), each atomically, and claim it (after :meth:`check` and every other check of the
        task)."""
        for folder in self.folders():
            if folder not in self.holds_run:
                raise RuntimeError(f"{folder}: Launch.record() before Launch.check()")
            if not self.holds_run[folder]:
                RunDir(folder).mark(self.kind)
        if self.run_dir is not None:
            RunDir(self.run_dir).write_files(self.files)
        self.claim()
