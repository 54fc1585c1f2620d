"""What every benchmark kind gives the data module and ``prepare.py`` / ``validate.py``: the paths of its
prepared files (:class:`PreparedFiles`) and the :class:`Benchmark` protocol.

A benchmark object knows where its raw files are, how to build the prepared files, and returns
their paths as :class:`PreparedFiles`; the data module only ever reads :class:`PreparedFiles`.
"""

from __future__ import annotations

import json
import logging
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

#: the manifest every kind writes last into its prepared folder (what it was prepared from, and how)
MANIFEST = "minklocpp_prepared.json"
#: its ``format`` tag, by the layout that writes it. PointNetVLAD layouts (``pnv``, ``synthetic``), 2: paths
#: relative to the dataset, source fingerprints, the list of files written. Custom layouts (``custom``),
#: "custom-3": sources fingerprinted by content (a SHA-256 per scan, pose file and image). KITTI writes none.
#: "custom-4": and each run's metric file (pointcloud_metric_20m.csv: submap poses and normalisation).
MANIFEST_FORMAT = 2
CUSTOM_MANIFEST_FORMAT = "custom-4"
LIDAR2IMAGE = "lidar2image_ndx.pickle"

log = logging.getLogger(__name__)


def check_regions(name: str, regions: Sequence[Sequence[float]] | None) -> None:
    """Each square of the argument ``name`` is ``[northing, easting, half_size > 0]`` (metres)."""
    for r in regions or []:
        if len(r) != 3 or float(r[2]) <= 0:
            raise ValueError(f"{name}: each region is [northing, easting, half_size > 0], got {list(r)}")


def read_manifest(prepared_dir: str | os.PathLike) -> dict | None:
    """The :data:`MANIFEST` of ``prepared_dir`` as a dict, or None (no file, not JSON, not an object)."""
    try:
        m = json.loads((Path(prepared_dir) / MANIFEST).read_text())
    except (OSError, json.JSONDecodeError):
        return None
    return m if isinstance(m, dict) else None


def warn_reprepare(prepared_dir: str | os.PathLike, because: list[str]) -> None:
    """Log why ``prepared_dir`` is prepared again (its first five reasons, ``where: why``), if there is a reason."""
    if because:
        more = f"; ... {len(because) - 5} more" if len(because) > 5 else ""
        log.warning(
            "%s: prepared from other sources (%s%s); preparing again", prepared_dir, "; ".join(because[:5]), more
        )


@dataclass(frozen=True)
class EvalSetFiles:
    """The two pickles of one evaluation set (PointNetVLAD format)."""

    database: str
    query: str


@dataclass(frozen=True)
class PreparedFiles:
    """Everything the data module reads. Paths are absolute.

    Attributes:
        cloud_root: the folder that tuple/eval ``rel_path`` entries are relative to.
        image_root: the folder that ``image_pattern`` is relative to, or None (no images).
        image_pattern: ``str.format`` pattern with fields ``run`` and ``timestamp``.
        lidar2image: the lidar->image index pickle, or None.
        train_tuples, val_tuples: tuple pickles, or None (evaluation-only benchmarks).
        eval_sets: name -> pickles; ``test`` is the test set, ``val`` the validation retrieval set.
    """

    cloud_root: str
    image_root: str | None
    image_pattern: str
    lidar2image: str | None
    train_tuples: str | None
    val_tuples: str | None
    eval_sets: dict[str, EvalSetFiles] = field(default_factory=dict)


class Benchmark(Protocol):
    """What the data module and ``prepare.py``/``validate.py`` need from a dataset."""

    def files(self) -> PreparedFiles: ...

    def is_prepared(self) -> bool: ...

    def prepare(self, force: bool = False, progress: bool = True) -> dict: ...


class SourceFileError(FileExistsError):
    """``prepare`` would overwrite a file it did not write (a source file); nothing was written."""


def plain(value: object) -> object:
    """Mappings and sequences (a config system's containers included) -> plain dicts and lists, recursively."""
    if isinstance(value, Mapping):
        return {k: plain(v) for k, v in value.items()}
    if isinstance(value, Sequence) and not isinstance(value, (str, bytes)):
        return [plain(v) for v in value]
    return value
