"""The staging folder of a custom prepare: the submaps are built in ``<prepared_dir>/.staging-<pid>/`` and
moved into place only once every scan made one; :func:`clean_staging` removes what a killed prepare left."""

from __future__ import annotations

import json
import logging
import os
import re
import shutil
from pathlib import Path

from minklocpp.io import process_identity, process_is_gone

log = logging.getLogger(__name__)

# the submaps are built in <prepared_dir>/.staging-<pid>/, which holds STAGING_MARKER (who builds it) first
STAGING_PREFIX = ".staging-"
STAGING_MARKER = "minklocpp_staging.json"
# .<name>.<pid>.<8 hex>.tmp: the temporary name of minklocpp.io.atomic_write
_ATOMIC_TMP = re.compile(r"^\..+\.(\d+)\.[0-9a-f]{8}\.tmp$")


def clean_staging(out: Path) -> list[Path]:
    """Remove what a killed prepare left in ``out``: every ``.staging-<pid>`` folder whose marker names a
    process of this host that has ended (a folder of the old, markerless scheme: its PID is free here and it
    holds nothing but ``.bin`` submaps), and the temporary files of its atomic writes (the PID in their name
    is free here) in ``out`` and ``out/images/<run>/``. Returns what was removed; raises ``FileExistsError``
    naming a staging folder that a running prepare (or one on another host, which cannot be checked) still owns."""
    removed: list[Path] = []
    if not out.is_dir():
        return removed
    for folder in sorted(out.glob(f"{STAGING_PREFIX}*")):
        if not folder.is_dir() or not folder.name[len(STAGING_PREFIX) :].isdigit():
            continue
        marker = folder / STAGING_MARKER
        try:
            owner = json.loads(marker.read_text()) if marker.is_file() else None
        except (OSError, json.JSONDecodeError):
            owner = None
        if not isinstance(owner, dict):
            pid = int(folder.name[len(STAGING_PREFIX) :])
            files = [f for f in folder.rglob("*") if f.is_file()]
            ours = all(
                f.suffix == ".bin" or (f.name.startswith(".") and f.name.endswith(".tmp"))
                for f in files
                if f.name != STAGING_MARKER
            )
            if not ours or process_is_gone(process_identity(pid)) is not True or pid == os.getpid():
                continue  # not recognisably a dead prepare's: left alone (the next check names the folder)
        else:
            gone = process_is_gone(owner)
            if gone is not True:
                who = f"pid {owner.get('pid')} on host {owner.get('host')}"
                why = (
                    "is preparing this folder now; wait for it to finish"
                    if gone is False
                    else "may still be preparing this folder (another host: it cannot be checked from here); "
                    "delete the folder if that prepare is gone"
                )
                raise FileExistsError(f"{folder}: a prepare ({who}) {why}")
        shutil.rmtree(folder, ignore_errors=True)
        log.warning(
            "%s: removed the staging folder of a prepare that was killed (%s)",
            folder,
            f"pid {owner.get('pid')}" if isinstance(owner, dict) else "no marker",
        )
        removed.append(folder)
    # the temporary files of atomic writes (minklocpp.io.atomic_write) a killed prepare was making
    for folder in [out, *sorted(p for p in (out / "images").glob("*") if p.is_dir())]:
        for f in folder.glob(".*.tmp") if folder.is_dir() else []:
            m = _ATOMIC_TMP.match(f.name)
            if m and f.is_file() and process_is_gone(process_identity(int(m.group(1)))) is True:
                f.unlink(missing_ok=True)
                removed.append(f)
    return removed
