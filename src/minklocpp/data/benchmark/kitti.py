"""KITTI Odometry as an evaluation-only benchmark (the paper's Table II protocol); beside the clouds,
``kitti/<seq>/pointcloud_metric_20m.csv`` gives verification each frame's LiDAR pose and normalisation."""

from __future__ import annotations

import json
import logging
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from minklocpp.arguments import number
from minklocpp.data.benchmark.base import (
    LIDAR2IMAGE,
    MANIFEST,
    EvalSetFiles,
    PreparedFiles,
    read_manifest,
    warn_reprepare,
)
from minklocpp.data.formats import DataFormatError, read_kitti_bin
from minklocpp.data.kitti import (
    KITTI_IMAGE_PATTERN,
    kitti_calib_path,
    kitti_poses_path,
    kitti_scan_path,
    kitti_times_path,
    prepare_kitti,
    read_kitti_sequence,
)
from minklocpp.data.preprocess import SubmapPreprocessor
from minklocpp.data.sources import changed_sources, record_sources, relative_name
from minklocpp.io import atomic_write_json

log = logging.getLogger(__name__)


@dataclass
class KittiBenchmark:
    """KITTI Odometry, evaluation only (the paper's generalisation test): one sequence, the first
    ``database_time`` seconds as the database, the rest as queries, true neighbours within
    ``positive_radius`` metres. Scans are preprocessed into the PointNetVLAD representation.

    The protocol's values (sequence, database time, radius, ...) are given by the config, conf/data/kitti.yaml,
    their one place; the keys that file does not set keep the defaults below.

    Args:
        root: the KITTI odometry folder (``sequences/<seq>/velodyne``, ``image_2``, ``times.txt``; ``poses/<seq>.txt``).
        prepared_dir: where the preprocessed clouds, the index and the evaluation pickles go.
        num_workers: processes for the scan preprocessing.
    """

    root: str
    prepared_dir: str
    sequence: str
    database_time: float
    positive_radius: float
    min_displacement: float
    num_points: int
    min_range: float
    max_range: float
    num_workers: int
    ground_removal: bool = True
    require_images: bool = True
    seed: int = 0

    def __post_init__(self) -> None:
        for key in ("database_time", "positive_radius", "max_range"):
            setattr(self, key, number(key, getattr(self, key), minimum=0, strict_min=True))
        self.min_displacement = number("min_displacement", self.min_displacement, minimum=0)
        self.min_range = number("min_range", self.min_range, minimum=0)
        self.num_points = number("num_points", self.num_points, integer=True, minimum=1)
        self.num_workers = number("num_workers", self.num_workers, integer=True, minimum=0)

    def _seq(self) -> str:
        return f"{int(self.sequence):02d}" if str(self.sequence).isdigit() else str(self.sequence)

    def files(self) -> PreparedFiles:
        out, seq = Path(self.prepared_dir).resolve(), self._seq()
        return PreparedFiles(
            cloud_root=str(out),
            image_root=str((Path(self.root) / "sequences").resolve()),
            image_pattern=KITTI_IMAGE_PATTERN,
            lidar2image=str(out / "kitti" / seq / LIDAR2IMAGE),
            train_tuples=None,
            val_tuples=None,
            eval_sets={
                "test": EvalSetFiles(
                    str(out / f"kitti_{seq}_evaluation_database.pickle"),
                    str(out / f"kitti_{seq}_evaluation_query.pickle"),
                )
            },
        )

    def _spec(self) -> dict:
        d = asdict(self)
        d.pop("num_workers")
        d["root"] = str(Path(self.root).resolve())
        d.pop("prepared_dir")
        return d

    def _source_files(self) -> dict[str, Path]:
        """The raw files the prepared clouds and sets are made from (relative to ``root`` -> path): the poses,
        the times, the calibration (when there is one) and every Velodyne scan of the sequence (the images are read
        from ``root`` when used)."""
        root, seq = Path(self.root), self._seq()
        velodyne = root / "sequences" / seq / "velodyne"
        files = [kitti_poses_path(root, seq), kitti_times_path(root, seq), kitti_calib_path(root, seq)]
        files += sorted(velodyne.glob("*.bin")) if velodyne.is_dir() else []
        return {relative_name(p, root): p for p in files if p.is_file()}

    def _manifest(self) -> dict | None:
        return read_manifest(self.prepared_dir)

    def prepared_state(self, full: bool = False) -> tuple[str, list[tuple[str, str]]]:
        """(state, changes): ``"current"``, ``"missing"``, ``"spec"`` (the config changed), ``"old"`` (a manifest
        of an earlier version, without content hashes or metric file) or ``"sources"`` with the changed raw files
        (:func:`minklocpp.data.sources.changed_sources`; ``full``: hash every file)."""
        m = self._manifest()
        if m is None:
            return "missing", []
        if m.get("spec") != self._spec():
            return "spec", []
        if "sources" not in m or "metric" not in m:
            return "old", []
        changes = changed_sources(m["sources"], self._source_files(), full)
        return ("sources", changes) if changes else ("current", [])

    def is_prepared(self, full: bool = False) -> bool:
        try:
            return self.prepared_state(full)[0] == "current"
        except OSError:
            return False

    def prepare(self, force: bool = False, progress: bool = True) -> dict:
        state, changes = self.prepared_state(full=True)
        if state == "current" and not force:
            return self._manifest()["summary"]
        because = [f"{where}: {why}" for where, why in changes]
        if state == "old":
            lacks = "no content hashes of the sources" if "sources" not in self._manifest() else "no metric file"
            because = [f"{Path(self.prepared_dir) / MANIFEST}: written by an earlier version ({lacks})"]
        warn_reprepare(self.prepared_dir, because)
        sources = record_sources(self._source_files())  # hashed before the scans are read
        pre = SubmapPreprocessor(
            num_points=self.num_points,
            max_range=self.max_range,
            min_range=self.min_range,
            ground_removal=self.ground_removal,
        )
        summary = prepare_kitti(
            self.root,
            self._seq(),
            self.prepared_dir,
            pre,
            self.database_time,
            self.positive_radius,
            self.min_displacement,
            progress=progress,
            seed=self.seed,
            num_workers=self.num_workers,
            require_images=self.require_images,
        )
        summary = json.loads(
            json.dumps({**summary, **({"reprepared_because": because} if because else {})}, default=str)
        )
        atomic_write_json(
            Path(self.prepared_dir) / MANIFEST,
            {"spec": self._spec(), "sources": sources, "metric": summary["metric"], "summary": summary},
        )
        return summary

    def validate_raw(self, report) -> None:  # noqa: ANN001 - a minklocpp.data.validate.Report
        """Poses, times and scans of the sequence."""
        seq = self._seq()
        try:
            poses, times = read_kitti_sequence(self.root, seq)
        except (DataFormatError, OSError) as e:
            where, _, msg = str(e).partition(": ")
            report.error(where, msg or str(e))
            return
        report.checked["pose files"] += 1
        for f in range(times.shape[0]):
            path = kitti_scan_path(self.root, seq, f)
            report.checked["scans"] += 1
            if not path.is_file():
                report.error(path, "scan missing")
                continue
            try:
                pts = read_kitti_bin(path)
            except DataFormatError as e:
                report.error(path, str(e).split(": ", 1)[-1])
                continue
            if not np.isfinite(pts).all():
                report.error(path, "NaN or inf values")
        state, changes = self.prepared_state(full=True)
        for where, why in changes:
            report.error(
                where,
                f"{why}; the prepared clouds in {self.prepared_dir} were made from the old one: run prepare.py again",
            )
        if state == "old":
            lacks = "content hashes of the sources" if "sources" not in self._manifest() else "metric file"
            report.info(
                Path(self.prepared_dir) / MANIFEST,
                f"written by an earlier version (without {lacks}): prepare.py prepares the sequence again",
            )
