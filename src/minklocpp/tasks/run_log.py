"""A resumed run keeps logging into its own ``train.log``.

Hydra opens the job's log file in the launch's output directory; a resume launched elsewhere
(``ckpt_path=<run>`` with the default ``hydra.run.dir``) would log its epochs there, away from the run.
:func:`follow_run_log` adds a handler that appends the same records to ``<run>/<log name>``.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path


class RunDirLog(logging.FileHandler):
    """The log file of the run a launch resumes (appended to, opened on the first record)."""


def follow_run_log(run_dir: str | os.PathLike, name: str | None = None) -> Path | None:
    """From now on every record the root logger's file handlers write also goes to ``<run_dir>/<name>``
    (``name``: the basename of Hydra's job log, e.g. ``train.log``), appended, with the same format and level.

    Returns the file, or None where the root logger has no file handler (outside Hydra) or one of them
    already writes that file (the resume was launched into its run directory)."""
    root = logging.getLogger()
    files = [h for h in root.handlers if isinstance(h, logging.FileHandler)]
    if not files:
        return None
    template = next((h for h in files if not isinstance(h, RunDirLog)), files[0])
    target = Path(run_dir).absolute() / (name or Path(template.baseFilename).name)
    if any(os.path.realpath(h.baseFilename) == os.path.realpath(target) for h in files):
        return None
    handler = RunDirLog(target, mode="a", encoding=getattr(template, "encoding", None) or "utf-8", delay=True)
    handler.setLevel(template.level)
    handler.setFormatter(template.formatter)
    for f in template.filters:
        handler.addFilter(f)
    root.addHandler(handler)
    return target
