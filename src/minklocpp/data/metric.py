"""What registration needs beside the normalised submaps: each submap's world pose and the transform from its
normalised frame back to metres.

A PointNetVLAD submap is centred, scaled to a mean radius of 0.5 and negated (:class:`~minklocpp.data.preprocess.
SubmapPreprocessor`); the metric points of the submap's own frame (x along the heading, y left, z up, origin at the
vehicle on the road) are ``centroid + sign * metres_per_unit * cloud`` (``sign`` -1 for a negated cloud). The pose
of that frame in the map (x east, y north, z up) is its position and heading (radians counter-clockwise from east).

Sources (``metric(layout)`` -> one :class:`SubmapMetric`, or None where a submap has none, per element):

* :class:`MetricFiles`: ``pointcloud_metric_20m.csv`` beside each run's locations (the synthetic generator's,
  written by :mod:`minklocpp.data.synthetic.metric` without touching the existing files; ``data=custom`` and
  ``data=kitti`` write theirs when they prepare, from the poses with :func:`sensor_rows`);
* :class:`NominalMetric`: for data without a metric frame (the authors' Oxford pickles keep only normalised clouds
  and positions): a stated nominal scale, centroid at the origin and the heading of travel, so registration runs
  in a nominal frame and its metres are only as good as that scale.
"""

from __future__ import annotations

import io
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from minklocpp.data.conditions import TrajectoryHeadings, timestamp_of
from minklocpp.data.formats import DataFormatError, read_csv_columns
from minklocpp.data.layout import EvalLayout
from minklocpp.io import atomic_write_bytes

METRIC_CSV = "pointcloud_metric_20m.csv"
"""Pose and normalisation of a run's evaluation submaps, beside ``pointcloud_locations_20m.csv``."""
COLUMNS = (
    "timestamp",
    "northing",
    "easting",
    "heading_deg",
    "centroid_x",
    "centroid_y",
    "centroid_z",
    "metres_per_unit",
    "negated",
)


@dataclass(frozen=True)
class SubmapMetric:
    """One submap's pose (northing, easting metres, heading radians) and normalisation (centroid (3,) metres in the
    submap frame, metres per normalised unit, whether the cloud was negated); ``nominal``: the scale is stated, not
    measured."""

    northing: float
    easting: float
    heading: float
    centroid: np.ndarray
    metres_per_unit: float
    negated: bool
    nominal: bool = False

    def to_metric(self, cloud: np.ndarray) -> np.ndarray:
        """(N, 3) normalised points -> (N, 3) metres in the submap's frame."""
        sign = -1.0 if self.negated else 1.0
        return self.centroid[None, :] + sign * self.metres_per_unit * np.asarray(cloud, dtype=np.float64)[:, :3]


@dataclass(frozen=True)
class MetricTable:
    """The rows of a metric CSV: (N,) timestamps, northing, easting, heading (radians), (N, 3) centroid,
    (N,) metres_per_unit and negated."""

    timestamps: np.ndarray
    northing: np.ndarray
    easting: np.ndarray
    heading: np.ndarray
    centroid: np.ndarray
    metres_per_unit: np.ndarray
    negated: np.ndarray

    def row(self, j: int) -> SubmapMetric:
        return SubmapMetric(
            float(self.northing[j]),
            float(self.easting[j]),
            float(self.heading[j]),
            np.asarray(self.centroid[j], dtype=np.float64),
            float(self.metres_per_unit[j]),
            bool(self.negated[j]),
        )


def write_metric_csv(path: str | os.PathLike, table: MetricTable) -> None:
    """Write :data:`COLUMNS` rows (heading in degrees, full float precision), atomically."""
    buf = io.StringIO()
    buf.write(",".join(COLUMNS) + "\n")
    for j in range(len(table.timestamps)):
        c = table.centroid[j]
        vals = [
            table.northing[j],
            table.easting[j],
            math.degrees(float(table.heading[j])),
            c[0],
            c[1],
            c[2],
            table.metres_per_unit[j],
        ]
        cells = [str(int(table.timestamps[j]))] + [repr(float(v)) for v in vals] + [str(int(bool(table.negated[j])))]
        buf.write(",".join(cells) + "\n")
    atomic_write_bytes(path, buf.getvalue().encode(), fsync=False)


def read_metric_csv(path: str | os.PathLike) -> MetricTable:
    """Read a metric CSV (DataFormatError naming the file and line)."""
    cols, rows = read_csv_columns(path, COLUMNS)
    vals: list[list[float]] = []
    for line_no, row in rows:
        try:
            vals.append([float(row[c]) for c in cols])
        except (ValueError, IndexError):
            raise DataFormatError(f"{path}:{line_no}: cannot parse row {row}") from None
    a = np.asarray(vals, dtype=np.float64).reshape(-1, len(COLUMNS))
    if not np.isfinite(a).all() or (a[:, 7] <= 0).any():
        raise DataFormatError(f"{path}: non-finite values or a metres_per_unit <= 0")
    ts = np.asarray([int(r[cols[0]]) for _, r in rows], dtype=np.int64)
    return MetricTable(ts, a[:, 1], a[:, 2], np.radians(a[:, 3]), a[:, 4:7], a[:, 7], a[:, 8] != 0)


def sensor_rows(poses: np.ndarray, planar_axes: tuple[int, int] = (1, 0)) -> tuple[np.ndarray, ...]:
    """Pose rows of sensors from (M, 4, 4) world <- sensor poses (the sensor frame: x forward, y left, z up).

    ``planar_axes``: the world axes that are [northing, easting]; the map's up is east x north. Returns (M,)
    northing, easting, heading (radians counter-clockwise from east: the sensor's x axis in the map plane) and
    tilt (degrees between the sensor's z axis and the map's up: roll and pitch, which a row does not keep)."""
    poses = np.asarray(poses, dtype=np.float64).reshape(-1, 4, 4)
    n_ax, e_ax = (int(a) for a in planar_axes)
    north, east = np.eye(3)[n_ax], np.eye(3)[e_ax]
    up = np.cross(east, north)
    forward = poses[:, :3, 0]
    heading = np.arctan2(forward @ north, forward @ east)
    tilt = np.degrees(np.arccos(np.clip(poses[:, :3, 2] @ up, -1.0, 1.0)))
    return poses[:, n_ax, 3].copy(), poses[:, e_ax, 3].copy(), heading, tilt


@dataclass
class MetricFiles:
    """Metric rows from each run's :data:`METRIC_CSV` (``root``: the folder the layout's paths start from).

    A run without the file is an error naming it (the data was prepared without metric data); a submap without a
    row gets None (verification leaves it unverified)."""

    root: str
    csv: str = METRIC_CSV

    def metric(self, layout: EvalLayout) -> list[SubmapMetric | None]:
        return self.rows(layout.rel_path)

    def rows(self, rel_paths: list[str]) -> list[SubmapMetric | None]:
        """The row of each submap (``<run>/<folder>/<timestamp>.bin`` relative to ``root``; None: no row)."""
        tables: dict[Path, tuple[MetricTable, dict[int, int]]] = {}
        out: list[SubmapMetric | None] = []
        for rel in rel_paths:
            path = Path(self.root) / Path(rel).parent.parent / self.csv
            if path not in tables:
                if not path.is_file():
                    raise DataFormatError(
                        f"{path}: no metric file (the submaps' poses and normalisation); for the "
                        "synthetic town use eval/verify/metric=generated, for data=custom and "
                        "data=kitti eval/verify/metric=prepared (prepare.py writes them), for data "
                        "without a metric frame eval/verify/metric=nominal"
                    )
                t = read_metric_csv(path)
                tables[path] = (t, {int(ts): j for j, ts in enumerate(t.timestamps)})
            table, rows = tables[path]
            j = rows.get(timestamp_of(rel))
            out.append(None if j is None else table.row(j))
        return out


@dataclass
class NominalMetric:
    """No metric frame (the authors' normalised Oxford submaps): ``metres_per_unit`` is stated, not measured; the
    centroid is taken at the origin, the position is the layout's and the heading that of travel
    (:class:`~minklocpp.data.conditions.TrajectoryHeadings`)."""

    metres_per_unit: float = 20.0
    negated: bool = True
    min_step_m: float = 1.0

    def __post_init__(self) -> None:
        if not float(self.metres_per_unit) > 0:
            raise ValueError(f"eval.verify.metric.metres_per_unit must be > 0, got {self.metres_per_unit}")

    def metric(self, layout: EvalLayout) -> list[SubmapMetric | None]:
        poses = TrajectoryHeadings(self.min_step_m).poses(layout)
        return [
            SubmapMetric(
                float(p[0]), float(p[1]), float(h), np.zeros(3), float(self.metres_per_unit), self.negated, nominal=True
            )
            for p, h in zip(poses.position, poses.heading)
        ]
