"""Content fingerprints of a benchmark's source files (scans, pose files, images), recorded in its prepared
manifest so that a changed source makes the prepared files stale instead of silently serving the old ones.

Each source gets a record ``{"size", "mtime_ns", "sha256"}`` (the SHA-256 of the whole file). Two checks:

* ``full``: every source is hashed again and compared (what ``prepare.py`` and ``validate.py`` do);
* quick: a source whose size and modification time equal the record is taken as unchanged (one ``stat``);
  any other is hashed and compared. This is what the data module does on every run; it misses only an
  edit that keeps the size and puts the old modification time back (``touch -d``), which the full check finds.

A new or removed source counts as a change too (the listing is part of the fingerprint).
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Mapping
from pathlib import Path

CHUNK = 1 << 20


def sha256_file(path: str | os.PathLike) -> str:
    """SHA-256 of the whole file, read in 1 MiB chunks."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while chunk := f.read(CHUNK):
            h.update(chunk)
    return h.hexdigest()


def file_record(path: str | os.PathLike) -> dict:
    """``{"size", "mtime_ns", "sha256"}`` of one source file."""
    st = os.stat(path)
    return {"size": int(st.st_size), "mtime_ns": int(st.st_mtime_ns), "sha256": sha256_file(path)}


def record_sources(files: Mapping[str, Path]) -> dict[str, dict]:
    """The manifest's ``sources``: name (a path relative to the data root, ``/``-separated) -> :func:`file_record`."""
    return {name: file_record(path) for name, path in sorted(files.items())}


def changed_sources(recorded: Mapping[str, dict], files: Mapping[str, Path], full: bool) -> list[tuple[str, str]]:
    """``(path, what changed)`` for every source that differs from ``recorded`` (empty: none did).

    Args:
        recorded: the manifest's ``sources`` (:func:`record_sources` at prepare time).
        files: the sources now, name -> path.
        full: hash every source; else trust an unchanged size and modification time (see the module docstring).
    """
    out = []
    for name in sorted(set(files) - set(recorded)):
        out.append((str(files[name]), "new since the last prepare"))
    for name in sorted(set(recorded) - set(files)):
        out.append((name, "removed since the last prepare"))
    for name in sorted(set(files) & set(recorded)):
        rec, path = recorded[name], files[name]
        try:
            st = os.stat(path)
        except OSError as e:
            out.append((str(path), f"unreadable ({e.strerror})"))
            continue
        if st.st_size != rec.get("size"):
            out.append((str(path), f"changed since the last prepare ({rec.get('size')} -> {st.st_size} bytes)"))
            continue
        if not full and st.st_mtime_ns == rec.get("mtime_ns"):
            continue
        try:
            digest = sha256_file(path)
        except OSError as e:
            out.append((str(path), f"unreadable ({e.strerror})"))
            continue
        if digest != rec.get("sha256"):
            out.append((str(path), "changed since the last prepare (same size, different content: SHA-256 differs)"))
    return out


def relative_name(path: Path, root: Path) -> str:
    """``path`` relative to ``root``, ``/``-separated (a manifest key)."""
    return Path(os.path.relpath(path, root)).as_posix()
