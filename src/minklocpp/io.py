"""File I/O the whole suite shares: atomic writes and a restricted unpickler.

* :func:`atomic_write` (and :func:`atomic_write_bytes` / :func:`atomic_write_text` /
  :func:`atomic_write_json` on top of it) writes a temporary file beside the target, flushes it to disk
  and renames it over the target, so a reader (or a crash) never sees a half-written file. Every file the
  suite writes goes through it. The temporary name starts with a dot and ends in ``.tmp`` (no glob of
  ``*.png`` / ``*.bin`` / ``*.pickle`` ever matches it) and is removed if the write fails.
* :func:`load_restricted_pickle` reads a pickle that may come from a stranger: only plain data
  (dict, list, tuple, set, str, bytes, numbers, numpy arrays and scalars) and the classes the
  caller names can be built. Anything else (``os.system``, ``builtins.exec``, any other callable) is
  refused before it runs, with :class:`ForbiddenPickleError`.
* :func:`check_output_folder` is the one rule for every folder the suite writes (run directories, place
  indexes, exports): new, empty, or the suite's own artefact of the same kind, named by
  its marker :data:`ARTEFACT_MARKER` (``{"kind", "format", "files"}``); anything else (user files, a
  training run) is refused with :class:`OutputFolderError` before anything is written.
  :func:`write_artefact_folder` writes a folder artefact beside its place and swaps it in, and removes
  the artefact it replaced file by file as its marker lists them, never anything else. A folder filled
  piece by piece (report figures; prepared data beside its sources) is refused if it is a run directory or
  another artefact (:func:`refuse_other_artefact`), and a file there is replaced only if its marker lists
  it (:func:`write_into_shared_folder`).
"""

from __future__ import annotations

import _compat_pickle
import importlib
import json
import os
import pickle
import secrets
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import IO, Any


# --------------------------------------------------------------------------- atomic writes


def atomic_write(
    path: str | os.PathLike,
    write: Callable[[IO[bytes]], object],
    fsync: bool = True,
    verify: Callable[[Path], object] | None = None,
) -> Path:
    """Write ``path`` atomically: ``write(f)`` fills a temporary file in the same folder (an open binary
    file), which is flushed to disk, checked by ``verify(temporary path)`` if given, then renamed over ``path``.

    Args:
        fsync: flush the file to disk before the rename (manifests, pickles, checkpoints); bulk writers
            of many small files (the synthetic generator) pass False.
        verify: reads the written file back; an exception from it leaves ``path`` as it was.

    Returns:
        ``path`` as a Path. The parent folder is created if needed; the temporary file is removed if
        anything fails.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")
    try:
        with open(tmp, "xb") as f:
            write(f)
            if fsync:
                f.flush()
                os.fsync(f.fileno())
        if verify is not None:
            verify(tmp)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def atomic_write_bytes(path: str | os.PathLike, data: bytes, fsync: bool = True) -> Path:
    """:func:`atomic_write` of ``data``."""
    return atomic_write(path, lambda f: f.write(data), fsync=fsync)


def atomic_write_text(path: str | os.PathLike, text: str, fsync: bool = True) -> Path:
    """:func:`atomic_write_bytes` of UTF-8 ``text``."""
    return atomic_write_bytes(path, text.encode("utf-8"), fsync=fsync)


def atomic_write_json(path: str | os.PathLike, obj: Any, indent: int | None = 2) -> Path:
    """:func:`atomic_write_text` of ``obj`` as JSON (serialised fully before anything is written)."""
    return atomic_write_text(path, json.dumps(obj, indent=indent))


# --------------------------------------------------------------------------- restricted unpickling


class ForbiddenPickleError(pickle.UnpicklingError):
    """A pickle asks for a global (a class or function) that is not on the allow-list."""

    def __init__(self, module: str, name: str) -> None:
        super().__init__(
            f"refusing to load {module}.{name}: this pickle may hold only plain data (dicts, lists, numbers, "
            f"strings, numpy arrays) and the suite's own record classes, and {module}.{name} could run code"
        )
        self.module, self.name = module, name


def _numpy_core(sub: str, name: str) -> Any:
    """``numpy._core.<sub>.<name>`` (numpy 2), or ``numpy.core.<sub>.<name>`` (numpy 1)."""
    try:
        mod = importlib.import_module(f"numpy._core.{sub}")
    except ImportError:
        mod = importlib.import_module(f"numpy.core.{sub}")
    return getattr(mod, name)


def _builtin(name: str) -> Any:
    import builtins

    return getattr(builtins, name)


def _plain_data_globals() -> dict[tuple[str, str], Any]:
    """(module, name) -> object for every global plain data needs, in any pickle protocol."""
    import collections
    import copyreg

    import numpy as np

    table: dict[tuple[str, str], Any] = {
        ("numpy", "ndarray"): np.ndarray,
        ("numpy", "dtype"): np.dtype,
        ("collections", "OrderedDict"): collections.OrderedDict,
        # protocols 0/1 build objects with copyreg._reconstructor(cls, base, state); cls and base are
        # themselves looked up here, so only allowed classes can be constructed
        ("copyreg", "_reconstructor"): copyreg._reconstructor,
        ("_codecs", "encode"): __import__("_codecs").encode,  # bytes in protocols 0-2
    }
    for name in (
        "object",
        "set",
        "frozenset",
        "list",
        "dict",
        "tuple",
        "int",
        "float",
        "complex",
        "str",
        "bytes",
        "bytearray",
        "bool",
    ):
        table[("builtins", name)] = _builtin(name)
    for prefix in ("numpy._core", "numpy.core"):
        table[(f"{prefix}.multiarray", "_reconstruct")] = _numpy_core("multiarray", "_reconstruct")
        table[(f"{prefix}.multiarray", "scalar")] = _numpy_core("multiarray", "scalar")
        table[(f"{prefix}.numeric", "_frombuffer")] = _numpy_core("numeric", "_frombuffer")
    return table


class RestrictedUnpickler(pickle.Unpickler):
    """An unpickler that resolves only plain-data globals and the ``classes`` it is given.

    Args:
        file: a binary file object.
        classes: extra (module, name) -> class mappings, e.g. the authors' ``datasets.oxford.TrainingTuple``
            -> this suite's record class. Everything else raises :class:`ForbiddenPickleError`.
    """

    _PLAIN: dict[tuple[str, str], Any] | None = None

    def __init__(self, file: Any, classes: Mapping[tuple[str, str], type] | None = None) -> None:
        super().__init__(file)
        if RestrictedUnpickler._PLAIN is None:
            RestrictedUnpickler._PLAIN = _plain_data_globals()
        self._allowed = {**RestrictedUnpickler._PLAIN, **dict(classes or {})}

    def find_class(self, module: str, name: str) -> Any:  # noqa: D401 - the pickle API
        # Python 2 names (__builtin__.set, copy_reg._reconstructor) as the standard unpickler maps them
        if (module, name) in _compat_pickle.NAME_MAPPING:
            module, name = _compat_pickle.NAME_MAPPING[(module, name)]
        module = _compat_pickle.IMPORT_MAPPING.get(module, module)
        try:
            return self._allowed[(module, name)]
        except KeyError:
            raise ForbiddenPickleError(module, name) from None

    def persistent_load(self, pid: Any) -> Any:
        raise pickle.UnpicklingError("persistent ids are not supported in a data pickle")


def load_restricted_pickle(path: str | os.PathLike, classes: Mapping[tuple[str, str], type] | None = None) -> Any:
    """Unpickle ``path`` with :class:`RestrictedUnpickler`. Errors are those of ``pickle`` (the
    caller names the file); :class:`ForbiddenPickleError` means the file tried to build a global
    that is not plain data, and nothing of it ran."""
    with open(path, "rb") as f:
        return RestrictedUnpickler(f, classes).load()


# --------------------------------------------------------------------------- fingerprints


def file_fingerprint(path: str | os.PathLike, head: int = 8 << 20, tail: int = 1 << 20) -> dict[str, Any]:
    """``{"size", "sha256"}`` of a file: the hash covers the whole file up to ``head + tail`` bytes,
    else its first ``head`` and last ``tail`` bytes (cheap on large files, and still changes with any
    edit that changes the size or either end)."""
    import hashlib

    path = Path(path)
    size = path.stat().st_size
    h = hashlib.sha256()
    with open(path, "rb") as f:
        if size <= head + tail:
            h.update(f.read())
        else:
            h.update(f.read(head))
            f.seek(size - tail)
            h.update(f.read(tail))
    return {"size": size, "sha256": h.hexdigest()}


def bytes_fingerprint(data: bytes) -> dict[str, Any]:
    """``{"size", "sha256"}`` of ``data`` hashed whole (what a prepared output's manifest entry records)."""
    import hashlib

    return {"size": len(data), "sha256": hashlib.sha256(data).hexdigest()}


# --------------------------------------------------------------------------- output folders

ARTEFACT_MARKER = "minklocpp_artefact.json"
MARKER_FORMAT = 1
# what a folder holds, recognised by its files, for the messages of a refusal (names of minklocpp.run_dir.RunDir,
# which writes through this module; tests/test_layering.py lists them as its exception)
_RUN_FILES = ("checkpoints", "results.json", "finished.json", "descriptors.npz", ".run.lock", ".hydra")


class OutputFolderError(FileExistsError):
    """An output folder holds something the suite did not write there as the artefact being written (user
    files, a training run, an artefact of another kind); nothing was changed."""


def read_marker(folder: str | os.PathLike) -> dict[str, Any] | None:
    """The artefact marker of ``folder`` (``{"kind", "format", "files"?, ...}``), or None (absent, unreadable)."""
    try:
        marker = json.loads((Path(folder) / ARTEFACT_MARKER).read_text())
    except (OSError, ValueError):
        return None
    return marker if isinstance(marker, dict) and isinstance(marker.get("kind"), str) else None


def write_marker(folder: str | os.PathLike, kind: str, fmt: int | str, files: list[str] | None = None) -> Path:
    """Mark ``folder`` as the suite's ``kind`` artefact (``files``: the files it consists of, for a folder
    that is replaced as a whole; None for a run directory, which grows while its command runs)."""
    import time

    doc: dict[str, Any] = {
        "kind": kind,
        "format": fmt,
        "written_by": "minklocpp",
        "created": time.strftime("%Y-%m-%dT%H:%M:%S"),
    }
    if files is not None:
        doc["files"] = sorted(files)
    return atomic_write_json(Path(folder) / ARTEFACT_MARKER, doc)


def _files_under(folder: Path) -> list[str]:
    """Relative paths of every file (and symlink) under ``folder``, the marker excluded."""
    out = []
    for dirpath, dirnames, filenames in os.walk(folder):
        base = Path(dirpath)
        for name in filenames + [d for d in dirnames if (base / d).is_symlink()]:
            rel = (base / name).relative_to(folder).as_posix()
            if rel != ARTEFACT_MARKER:
                out.append(rel)
    return sorted(out)


def describe_folder(folder: str | os.PathLike, limit: int = 4) -> str:
    """What ``folder`` holds, in words: the artefact its marker names, a run directory, or its first entries."""
    folder = Path(folder)
    marker = read_marker(folder)
    entries = sorted(p.name + ("/" if p.is_dir() else "") for p in folder.iterdir())
    shown = ", ".join(entries[:limit]) + (f" and {len(entries) - limit} more" if len(entries) > limit else "")
    if marker is not None:
        return f"a minklocpp {marker['kind']} ({ARTEFACT_MARKER}: {shown})"
    run_files = [n for n in _RUN_FILES if (folder / n).exists()]
    if (folder / ".hydra" / "config.yaml").is_file() or run_files:
        training = any((folder / n).exists() for n in ("checkpoints", "finished.json", ".run.lock"))
        what = "a training run" if training else "a run directory"
        return f"{what} ({', '.join(n + ('/' if (folder / n).is_dir() else '') for n in run_files) or shown})"
    return f"files and folders the suite did not write ({shown})"


def check_output_folder(folder: str | os.PathLike, kind: str, option: str = "out") -> bool:
    """The one rule for every folder the suite writes: ``folder`` may be new, empty, or the suite's own
    ``kind`` artefact (its :data:`ARTEFACT_MARKER` names ``kind``; a folder artefact must hold nothing
    but the files its marker lists). Anything else raises :class:`OutputFolderError` naming the folder
    (``option``: the setting that chose it) and what is there.

    Returns:
        True if ``folder`` holds a ``kind`` artefact (which a write replaces), False if it is new or empty.
    """
    folder = Path(folder)
    refusal = (
        f"; {option} is written only into a new or empty folder, or over the suite's own {kind} "
        f"({ARTEFACT_MARKER}), so nothing was changed. Choose another {option}"
    )
    if not folder.exists() and not folder.is_symlink():
        return False
    if not folder.is_dir():
        raise OutputFolderError(f"{option}={folder}: is a file, not a folder" + refusal)
    if not any(folder.iterdir()):
        return False
    marker = read_marker(folder)
    if marker is None or marker["kind"] != kind:
        raise OutputFolderError(f"{option}={folder}: holds {describe_folder(folder)}" + refusal)
    listed = marker.get("files")
    if listed is not None:
        extra = sorted(set(_files_under(folder)) - set(listed))
        if extra:
            raise OutputFolderError(
                f"{option}={folder}: holds files that are not part of its {kind} "
                f"({', '.join(extra[:4])}{' ...' if len(extra) > 4 else ''})" + refusal
            )
    return True


def refuse_other_artefact(folder: str | os.PathLike, kind: str, option: str) -> None:
    """For a folder the suite writes files into beside others (prepared data beside its sources): refuse it
    if it is a run directory or an artefact of another kind (:class:`OutputFolderError`)."""
    folder = Path(folder)
    if not folder.is_dir():
        return
    marker = read_marker(folder)
    run_dir = marker is None and (folder / ".hydra" / "config.yaml").is_file()
    if run_dir or (marker is not None and marker["kind"] != kind):
        raise OutputFolderError(
            f"{option}={folder}: holds {describe_folder(folder)}; the {kind} is never written "
            f"into it, so nothing was changed. Choose another {option}"
        )


def write_into_shared_folder(
    folder: str | os.PathLike, kind: str, fmt: int | str, fill: Callable[[Path], object], option: str
) -> list[Path]:
    """Add files to a folder that is filled piece by piece (report figures drawn from different runs): the
    folder is refused if it is a run directory or another artefact (:func:`refuse_other_artefact`);
    ``fill(staging)`` writes the new files into a folder beside it; if one of them exists in ``folder`` and
    the folder's marker does not list it as the suite's, nothing is moved (:class:`OutputFolderError`);
    else each is moved in (one rename each) and the marker lists it. Other files there are never touched.
    Returns the files written, in ``folder``."""
    import shutil

    folder = Path(folder)
    refuse_other_artefact(folder, kind, option)
    folder.parent.mkdir(parents=True, exist_ok=True)
    staging = folder.with_name(f".{folder.name}.{os.getpid()}.{secrets.token_hex(4)}.new")
    staging.mkdir()
    try:
        fill(staging)
        new = _files_under(staging)
        marker = read_marker(folder) if folder.is_dir() else None
        own = set((marker or {}).get("files") or []) if marker is not None and marker["kind"] == kind else set()
        clash = [rel for rel in new if (folder / rel).exists() and rel not in own]
        if clash:
            raise OutputFolderError(
                f"{option}={folder}: {', '.join(clash[:4])} exist{'s' if len(clash) == 1 else ''} and "
                f"{'was' if len(clash) == 1 else 'were'} not written there by the suite ({ARTEFACT_MARKER} "
                f"does not list {'it' if len(clash) == 1 else 'them'}), so nothing was changed. "
                f"Choose another {option}"
            )
        for rel in new:
            (folder / rel).parent.mkdir(parents=True, exist_ok=True)
            os.replace(staging / rel, folder / rel)
        write_marker(folder, kind, fmt, sorted(own | set(new)))
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return [folder / rel for rel in new]


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths in one step (Linux ``renameat2(RENAME_EXCHANGE)``); False where it is not available."""
    import ctypes
    import errno

    try:
        fn = ctypes.CDLL(None, use_errno=True).renameat2
    except (OSError, AttributeError):
        return False
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    at_fdcwd, rename_exchange = -100, 2
    if fn(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.EINVAL, errno.ENOSYS, errno.EOPNOTSUPP, errno.EXDEV):
        return False
    raise OSError(err, os.strerror(err), str(b))


def _remove_artefact(folder: Path) -> None:
    """Delete the files ``folder``'s marker lists, the marker and the folders they leave empty; anything
    else (a file put there since the check) stays, with the folder."""
    import logging

    listed = (read_marker(folder) or {}).get("files") or []
    for rel in listed:
        (folder / rel).unlink(missing_ok=True)
    (folder / ARTEFACT_MARKER).unlink(missing_ok=True)
    for dirpath, _, _ in sorted(os.walk(folder), key=lambda t: -len(t[0])):
        try:
            os.rmdir(dirpath)
        except OSError:
            pass
    if folder.exists():
        logging.getLogger(__name__).warning(
            "%s: kept, it holds files that were not part of the replaced artefact", folder
        )


def write_artefact_folder(
    folder: str | os.PathLike, kind: str, fmt: int | str, fill: Callable[[Path], object], option: str = "out"
) -> Path:
    """Write the folder artefact ``kind`` at ``folder`` as a whole: :func:`check_output_folder` first (before
    any work), ``fill(staging)`` writes the files into a new folder beside it, which is marked and then
    swapped in (one ``renameat2`` exchange where the system has it). A ``kind`` artefact that was there is
    removed file by file as its marker lists them, never anything else. Returns ``folder``."""
    import shutil

    folder = Path(folder)
    check_output_folder(folder, kind, option)
    folder.parent.mkdir(parents=True, exist_ok=True)
    token = f"{os.getpid()}.{secrets.token_hex(4)}"
    staging = folder.with_name(f".{folder.name}.{token}.new")
    staging.mkdir()
    try:
        fill(staging)
        write_marker(staging, kind, fmt, _files_under(staging))
        had = check_output_folder(folder, kind, option)  # again: the folder may have changed while fill ran
        if not had:
            if folder.is_dir():
                folder.rmdir()  # empty
            os.rename(staging, folder)
            return folder
        if _exchange(staging, folder):
            old = staging
        else:
            old = folder.with_name(f".{folder.name}.{token}.old")
            os.rename(folder, old)
            try:
                os.rename(staging, folder)
            except BaseException:
                os.rename(old, folder)
                raise
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    _remove_artefact(old)
    return folder


# --------------------------------------------------------------------------- process identity


def _proc_start_ticks(pid: int) -> int | None:
    """Start time of ``pid`` in clock ticks since boot (Linux ``/proc/<pid>/stat`` field 22), or None."""
    try:
        return int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[19])
    except (OSError, ValueError, IndexError):
        return None


def _boot_id() -> str | None:
    try:
        return Path("/proc/sys/kernel/random/boot_id").read_text().strip()
    except OSError:
        return None


def process_identity(pid: int | None = None) -> dict[str, Any]:
    """``{"host", "pid", "boot", "start"}`` naming a process (this one by default) across PID reuse: the host
    name, the PID, the kernel's boot id and the process start time (None where the system does not tell)."""
    import socket

    pid = os.getpid() if pid is None else int(pid)
    return {"host": socket.gethostname(), "pid": pid, "boot": _boot_id(), "start": _proc_start_ticks(pid)}


def process_is_gone(identity: Mapping[str, Any]) -> bool | None:
    """Whether the process an :func:`process_identity` names has ended: True (same host, and the PID is free,
    belongs to a later process, or the machine rebooted), False (it still runs), None (another host: unknown)."""
    import socket

    if identity.get("host") != socket.gethostname():
        return None
    boot = _boot_id()
    if identity.get("boot") and boot and identity["boot"] != boot:
        return True
    try:
        pid = int(identity["pid"])
    except (KeyError, TypeError, ValueError):
        return None
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    except PermissionError:  # alive, another user's
        pass
    start = _proc_start_ticks(pid)
    if identity.get("start") is not None and start is not None and start != identity["start"]:
        return True  # the PID was reused
    state = None
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        pass
    return state == "Z"  # a zombie has ended; it only waits for its parent
