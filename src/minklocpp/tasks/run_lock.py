"""One process per run directory.

Hydra names a sweep's folder after the second it started (``logs/train/multiruns/<date>_<time>``), so two
sweeps started in the same second get the same folder and their jobs ``0, 1, ...`` the same run
directories: both would write checkpoints, histories and results into one place, each over the other.
A run therefore claims its directory with a lock file created exclusively (``O_CREAT | O_EXCL``) that names
the process; a second live process is refused at start with the holder's pid. A lock left by a process
that no longer runs (a killed run, then resumed) is taken over, and so is one written on another host (a
requeued cluster job resumes on another node; its process cannot be checked from here).
"""

from __future__ import annotations

import json
import logging
import os
import socket
from pathlib import Path

from minklocpp.tasks.resume import ResumeError

LOCK_FILE = ".run.lock"
log = logging.getLogger(__name__)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _holder(lock: Path) -> dict | None:
    try:
        return json.loads(lock.read_text())
    except (OSError, ValueError):
        return None


class RunLock:
    """The claim of one process on a run directory; ``release()`` (or the context's exit) removes it."""

    def __init__(self, run_dir: Path) -> None:
        self.path = Path(run_dir) / LOCK_FILE
        self.held = False

    def check(self) -> None:
        """Raise :class:`ResumeError` if a live process on this host holds the lock; reads only (a launch is
        refused before it writes anything, :mod:`minklocpp.tasks.launch`)."""
        holder = _holder(self.path) if self.path.is_file() else None
        if holder is not None and holder.get("host") == socket.gethostname() and _alive(int(holder.get("pid", -1))):
            raise self._in_use(holder)

    def _in_use(self, holder: dict) -> ResumeError:
        return ResumeError(
            f"run directory {self.path.parent} is in use by process {holder['pid']} ({self.path}); two runs must not "
            "share a directory. Two sweeps started in the same second get the same hydra.sweep.dir: give each its "
            "own (hydra.sweep.dir=logs/train/multiruns/<name>).")

    def acquire(self) -> RunLock:
        """Create the lock file, or take over a stale one; raises :class:`ResumeError` if a live process holds it."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        me = {"pid": os.getpid(), "host": socket.gethostname()}
        for _ in range(2):
            try:
                fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                holder = _holder(self.path)
                if holder is not None and holder.get("host") == me["host"] and _alive(int(holder.get("pid", -1))):
                    raise self._in_use(holder) from None
                if holder is not None and holder.get("host") != me["host"]:
                    # a requeued cluster job resumes on another node: its process cannot be checked from here
                    log.warning("taking over %s, left by process %s on %s", self.path, holder.get("pid"), holder.get("host"))
                # stale: its process is gone (killed run, now resumed); take it over
                self.path.unlink(missing_ok=True)
                continue
            with os.fdopen(fd, "w") as f:
                json.dump(me, f)
            self.held = True
            return self
        raise ResumeError(f"could not claim the run directory {self.path.parent}: {self.path} keeps reappearing")

    def release(self) -> None:
        """Remove the lock if this process holds it."""
        if self.held:
            holder = _holder(self.path)
            if holder is not None and holder.get("pid") == os.getpid():
                self.path.unlink(missing_ok=True)
            self.held = False

    def __enter__(self) -> RunLock:
        return self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()
