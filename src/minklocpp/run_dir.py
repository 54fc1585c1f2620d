"""The run directory's one owner: the name of every file a run writes, and the writer of each.

:class:`RunDir` is the specification of ``docs/run_directory.md`` in code: each file of a run directory is named
once here (class attributes, paths relative to the run directory, collected in :attr:`RunDir.FILES`), and every
write of the suite into a run directory goes through a method here: claim and release (:meth:`RunDir.claim`, the
lock file), refusing a directory that already holds a run (:meth:`RunDir.refuse_existing`), the results
(:meth:`RunDir.write_results`, :meth:`RunDir.patch_results`), the end of training (:meth:`RunDir.mark_finished`),
the checkpoint selection (:func:`write_selection`), the resume record (:meth:`RunDir.record_resume`), the learning
curves, diagnostics and sparse backend. Every file is written atomically (:mod:`minklocpp.io`); the formats are
those runs have always had, so older run directories read and resume as before.

The lock: Hydra names a sweep's folder after the second it started, so two sweeps started in the same second get
the same run directories. A run therefore claims its directory with a lock file created exclusively
(``O_CREAT | O_EXCL``) that names the process; a second live process is refused at start with the holder's pid.
A lock left by a process that no longer runs (a killed run, then resumed) is taken over, and so is one written on
another host (a requeued cluster job resumes on another node; its process cannot be checked from here).
"""

from __future__ import annotations

import datetime as _dt
import json
import logging
import os
import socket
from collections.abc import Mapping
from pathlib import Path, PurePosixPath
from typing import Any, ClassVar

import numpy as np
import yaml

from minklocpp.io import (
    ARTEFACT_MARKER,
    MARKER_FORMAT,
    atomic_write,
    atomic_write_json,
    atomic_write_text,
    write_marker,
)

log = logging.getLogger(__name__)


class RunDirError(RuntimeError):
    """A run directory that cannot be used as asked: it is in use by another process, or already holds a run."""


class RunDir:
    """One run directory (``logs/<task>/runs/<date>/``); it need not exist yet.

    The upper-case class attributes are the files (and folders) of a run directory, relative to it, with
    ``/`` between folders; :attr:`FILES` maps each attribute's name to its path. ``run / RunDir.RESULTS`` is
    the path of one of them.

    Args:
        path: the run directory.
    """

    HYDRA_DIR = ".hydra"
    CONFIG = ".hydra/config.yaml"
    CONFIG_INITIAL = ".hydra/config.initial.yaml"
    OVERRIDES = ".hydra/overrides.yaml"
    HYDRA_CONFIG = ".hydra/hydra.yaml"
    MARKER = ARTEFACT_MARKER  # the artefact marker of every folder the suite writes (minklocpp.io)
    LOCK = ".run.lock"
    CHECKPOINTS = "checkpoints"
    LAST = "checkpoints/last.ckpt"
    SELECTION = "checkpoints/selection.json"
    FINISHED = "finished.json"
    RESUME_RECORD = "resume_overrides.yaml"
    RESULTS = "results.json"
    DESCRIPTORS = "descriptors.npz"
    HISTORY = "history.json"
    DIAGNOSTICS = "diagnostics.json"
    SPARSE_BACKEND = "sparse_backend.json"

    FILES: ClassVar[dict[str, str]]  # attribute name -> path, filled below the class

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)

    def __truediv__(self, name: str) -> Path:
        return self.path / name

    def __fspath__(self) -> str:
        return os.fspath(self.path)

    def __repr__(self) -> str:
        return f"RunDir({str(self.path)!r})"

    # ------------------------------------------------------------------------- state

    def finished_by(self) -> str | None:
        """The file that makes the run finished (``results.json`` of a test, else ``finished.json`` of the end of
        train.py), or None: a finished run is never resumed, so its results are never overwritten."""
        return next((name for name in (self.RESULTS, self.FINISHED) if (self / name).is_file()), None)

    def is_finished(self) -> bool:
        return self.finished_by() is not None

    def refuse_existing(self, option: str = "hydra.run.dir") -> None:
        """A new run never writes into a directory that already holds a run (its results or checkpoints):
        raises :class:`RunDirError`; ``option``: the setting that chose the directory, for the message."""
        held = [n for n in (self.RESULTS, self.FINISHED) if (self / n).is_file()]
        held += [p.name for p in sorted((self / self.CHECKPOINTS).glob("*.ckpt"))][:3]
        if held:
            raise RunDirError(
                f"{option}={self.path} already holds a run ({', '.join(held)}); a new run does not write "
                f"over it. Choose another directory, or resume an unfinished run with ckpt_path={self.path}."
            )

    # ------------------------------------------------------------------------- claim

    def check_claim(self) -> None:
        """Raise :class:`RunDirError` if a live process on this host holds the directory; reads only (a launch is
        refused before it writes anything, :mod:`minklocpp.tasks.launch`)."""
        RunLock(self.path).check()

    def claim(self) -> RunLock:
        """Claim the directory for this process (the lock file; a stale one is taken over); ``release()`` or the
        context's exit gives it back. Raises :class:`RunDirError` if a live process holds it."""
        return RunLock(self.path).acquire()

    # ------------------------------------------------------------------------- writers

    def mark(self, kind: str) -> Path:
        """Mark the directory as the suite's ``kind`` run (``minklocpp_artefact.json``, :func:`io.write_marker`)."""
        return write_marker(self.path, kind, MARKER_FORMAT)

    def write_files(self, files: Mapping[str, str]) -> None:
        """Text files (a path of :attr:`FILES` -> text; Hydra's files of a launch), each written atomically."""
        unknown = sorted(set(files) - set(self.FILES.values()))
        if unknown:
            raise ValueError(f"{self.path}: {unknown} are not files of a run directory (RunDir.FILES)")
        for name, text in files.items():
            atomic_write_text(self / name, text)

    def read_results(self) -> dict[str, Any]:
        return json.loads((self / self.RESULTS).read_text())

    def write_results(self, doc: Mapping[str, Any]) -> Path:
        """``results.json`` (schema in docs/run_directory.md)."""
        return atomic_write_json(self / self.RESULTS, dict(doc))

    def patch_results(self, patch: Mapping[str, Any]) -> Path:
        """Add or replace top-level entries of ``results.json``: one read, one merge, one atomic write (the keys
        already there keep their place, new ones follow)."""
        return self.write_results({**self.read_results(), **patch})

    def write_descriptors(self, arrays: Mapping[str, np.ndarray]) -> Path:
        """``descriptors.npz``: the arrays of docs/run_directory.md, compressed."""
        return atomic_write(self / self.DESCRIPTORS, lambda f: np.savez_compressed(f, **arrays))

    def mark_finished(self, stage: str, checkpoint: str | None) -> Path:
        """``finished.json``: the run is complete and is not resumed by ``ckpt_path=last``."""
        return atomic_write_json(
            self / self.FINISHED,
            {"stage": stage, "checkpoint": checkpoint, "time": _dt.datetime.now().isoformat(timespec="seconds")},
        )

    def write_history(self, rows: list[dict[str, Any]]) -> Path:
        """``history.json``: one row per training epoch (``{"epochs": rows}``)."""
        return atomic_write_json(self / self.HISTORY, {"epochs": rows}, indent=1)

    def write_diagnostics(self, doc: Mapping[str, Any]) -> Path:
        """``diagnostics.json``: the dominating-modality diagnosis and its history."""
        return atomic_write_json(self / self.DIAGNOSTICS, dict(doc))

    def write_sparse_backend(self, record: Mapping[str, Any]) -> Path:
        """``sparse_backend.json``: which sparse backend ran the cloud branch."""
        self.path.mkdir(parents=True, exist_ok=True)
        return atomic_write_json(self / self.SPARSE_BACKEND, dict(record))

    def record_resume(self, entry: Mapping[str, Any], config: str, overrides: str) -> None:
        """A resume that changed the run's config: ``entry`` (``{time, overrides, changes}``) appended to
        ``resume_overrides.yaml``, ``config`` (YAML) the new ``.hydra/config.yaml`` (the first one kept as
        ``.hydra/config.initial.yaml``), ``overrides`` (YAML) the new ``.hydra/overrides.yaml``."""
        initial = self / self.CONFIG_INITIAL
        if not initial.is_file():
            atomic_write_text(initial, (self / self.CONFIG).read_text())
        record = self / self.RESUME_RECORD
        history = yaml.safe_load(record.read_text()) if record.is_file() else None
        history = history if isinstance(history, list) else []
        history.append(dict(entry))
        atomic_write_text(record, yaml.safe_dump(history, sort_keys=False))
        atomic_write_text(self / self.CONFIG, config)
        atomic_write_text(self / self.OVERRIDES, overrides)


RunDir.FILES = {k: v for k, v in vars(RunDir).items() if k.isupper() and isinstance(v, str)}

# names inside a checkpoint folder (the run's checkpoints/, or wherever the callbacks' dirpath puts them)
LAST_NAME = PurePosixPath(RunDir.LAST).name
SELECTION_NAME = PurePosixPath(RunDir.SELECTION).name


def write_selection(ckpt_dir: str | os.PathLike, selection: Mapping[str, Any]) -> Path:
    """``selection.json`` beside the checkpoints in ``ckpt_dir``: ``{**selection, "last": "last.ckpt"}``."""
    return atomic_write_json(Path(ckpt_dir) / SELECTION_NAME, {**selection, "last": LAST_NAME})


# --------------------------------------------------------------------------- the lock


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
    """The claim of one process on a run directory (:meth:`RunDir.claim`); ``release()`` (or the context's exit)
    removes it."""

    def __init__(self, run_dir: str | os.PathLike) -> None:
        self.path = Path(run_dir) / RunDir.LOCK
        self.held = False

    def check(self) -> None:
        """Raise :class:`RunDirError` if a live process on this host holds the lock; reads only."""
        holder = _holder(self.path) if self.path.is_file() else None
        if holder is not None and holder.get("host") == socket.gethostname() and _alive(int(holder.get("pid", -1))):
            raise self._in_use(holder)

    def _in_use(self, holder: dict) -> RunDirError:
        return RunDirError(
            f"run directory {self.path.parent} is in use by process {holder['pid']} ({self.path}); two runs must not "
            "share a directory. Two sweeps started in the same second get the same hydra.sweep.dir: give each its "
            "own (hydra.sweep.dir=logs/train/multiruns/<name>)."
        )

    def acquire(self) -> RunLock:
        """Create the lock file, or take over a stale one; raises :class:`RunDirError` if a live process holds it."""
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
                    log.warning(
                        "taking over %s, left by process %s on %s", self.path, holder.get("pid"), holder.get("host")
                    )
                # stale: its process is gone (killed run, now resumed); take it over
                self.path.unlink(missing_ok=True)
                continue
            with os.fdopen(fd, "w") as f:
                json.dump(me, f)
            self.held = True
            return self
        raise RunDirError(f"could not claim the run directory {self.path.parent}: {self.path} keeps reappearing")

    def release(self) -> None:
        """Remove the lock if this process holds it."""
        if self.held:
            holder = _holder(self.path)
            if holder is not None and holder.get("pid") == os.getpid():
                self.path.unlink(missing_ok=True)
            self.held = False

    def __enter__(self) -> RunLock:
        return self if self.held else self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()
