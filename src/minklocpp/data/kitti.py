"""KITTI Odometry: readers, the MinkLoc++ / EgoNN place-recognition split, and preparation.

Raw layout (the official odometry download)::

    <root>/sequences/<seq>/velodyne/<frame:06d>.bin   float32 N x 4 (x fwd, y left, z up, reflectance)
    <root>/sequences/<seq>/image_2/<frame:06d>.png    left colour camera, synchronised with the scan
    <root>/sequences/<seq>/times.txt                  one float per line, seconds from the start
    <root>/sequences/<seq>/calib.txt                  optional; its ``Tr`` (3x4): velodyne -> camera 0
    <root>/poses/<seq>.txt                            3x4 row-major camera-0 poses (x right, y down, z forward)

Protocol (paper Sec. IV, after CORAL; EgoNN ``datasets/kitti/generate_evaluation_set.py``): sequence 00,
frames with time < 170 s form the database, the rest are queries; planar positions are the pose
translation's x and z; a query is evaluated only if some database frame lies within the positive radius
(5 m in EgoNN).

Planar convention: ``northing = z`` (forward at frame 0), ``easting = x`` (right at frame 0). Facing
north, right is east, so (easting, northing) is a right-handed map frame like UTM's.

Prepared layout (the PointNetVLAD evaluation format read by the rest of the project)::

    <out_root>/kitti/<seq>/pointcloud_<num_points>/<frame:06d>.bin   float64 num_points x 3, in [-1, 1]
    <out_root>/kitti/<seq>/lidar2image_ndx.pickle                     {frame: [frame]}
    <out_root>/kitti/<seq>/pointcloud_metric_20m.csv                  each frame's LiDAR pose and normalisation
    <out_root>/kitti_<seq>_evaluation_database.pickle                 [db_dict, {}]
    <out_root>/kitti_<seq>_evaluation_query.pickle                    [{}, query_dict]
"""

from __future__ import annotations

import dataclasses
import logging
import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial import cKDTree
from tqdm import tqdm

from minklocpp.data.formats import DataFormatError, read_kitti_bin, write_cloud_bin, write_pickle
from minklocpp.data.metric import METRIC_CSV, MetricTable, sensor_rows, write_metric_csv
from minklocpp.data.preprocess import SubmapPreprocessor

log = logging.getLogger(__name__)

#: Image of a scan, relative to ``<root>/sequences``; ``run`` is the sequence, ``timestamp`` the frame id.
KITTI_IMAGE_PATTERN = "{run}/image_2/{timestamp:06d}.png"
#: Velodyne scan, relative to ``<root>/sequences``.
KITTI_SCAN_PATTERN = "{run}/velodyne/{timestamp:06d}.bin"

#: Protocol defaults (EgoNN ``generate_evaluation_set.py``).
DATABASE_TIME = 170.0
POSITIVE_RADIUS = 5.0
MIN_DISPLACEMENT = 0.1


# --------------------------------------------------------------------------- paths


def _seq_name(seq: str | int) -> str:
    """KITTI sequence folder name: ``0`` -> ``"00"``; strings are kept as given."""
    return f"{seq:02d}" if isinstance(seq, (int, np.integer)) else str(seq)


def kitti_scan_path(root: str | os.PathLike, seq: str | int, frame: int) -> Path:
    """``<root>/sequences/<seq>/velodyne/<frame:06d>.bin``."""
    return Path(root) / "sequences" / KITTI_SCAN_PATTERN.format(run=_seq_name(seq), timestamp=int(frame))


def kitti_image_path(root: str | os.PathLike, seq: str | int, frame: int) -> Path:
    """``<root>/sequences/<seq>/image_2/<frame:06d>.png``."""
    return Path(root) / "sequences" / KITTI_IMAGE_PATTERN.format(run=_seq_name(seq), timestamp=int(frame))


def kitti_poses_path(root: str | os.PathLike, seq: str | int) -> Path:
    """``<root>/poses/<seq>.txt``."""
    return Path(root) / "poses" / f"{_seq_name(seq)}.txt"


def kitti_times_path(root: str | os.PathLike, seq: str | int) -> Path:
    """``<root>/sequences/<seq>/times.txt``."""
    return Path(root) / "sequences" / _seq_name(seq) / "times.txt"


def kitti_calib_path(root: str | os.PathLike, seq: str | int) -> Path:
    """``<root>/sequences/<seq>/calib.txt``."""
    return Path(root) / "sequences" / _seq_name(seq) / "calib.txt"


def kitti_cloud_rel_path(seq: str | int, frame: int, num_points: int = 4096) -> str:
    """Prepared cloud relative to the dataset folder: ``kitti/<seq>/pointcloud_<num_points>/<frame:06d>.bin``."""
    return f"kitti/{_seq_name(seq)}/pointcloud_{int(num_points)}/{int(frame):06d}.bin"


# --------------------------------------------------------------------------- readers


def _read_float_table(path: Path, columns: int, what: str) -> np.ndarray:
    """Whitespace-separated floats, exactly ``columns`` per line -> (N, columns) float64.

    Trailing blank lines are allowed; a blank line before the last row is an error, because it would
    shift every later frame id.
    """
    try:
        text = path.read_text()
    except OSError as e:
        raise DataFormatError(f"{path}: cannot read {what} ({e.strerror or e})") from e
    lines = text.splitlines()
    while lines and not lines[-1].strip():
        lines.pop()
    if not lines:
        raise DataFormatError(f"{path}: empty {what} file")
    out = np.empty((len(lines), columns), dtype=np.float64)
    for i, line in enumerate(lines):
        parts = line.split()
        if len(parts) != columns:
            raise DataFormatError(f"{path}:{i + 1}: {len(parts)} values, expected {columns} ({what})")
        try:
            out[i] = [float(p) for p in parts]
        except ValueError:
            raise DataFormatError(
                f"{path}:{i + 1}: cannot parse {line.strip()!r} as {columns} floats ({what})"
            ) from None
        if not np.isfinite(out[i]).all():
            raise DataFormatError(f"{path}:{i + 1}: non-finite value in {line.strip()!r} ({what})")
    return out


def read_kitti_poses(path: str | os.PathLike) -> np.ndarray:
    """Read a KITTI ``poses/<seq>.txt``: one 3x4 row-major camera-0 pose per line.

    Returns:
        (N, 3, 4) float64 ``[R | t]``; ``t[[0, 2]]`` are the planar x (right) and z (forward).
    """
    return _read_float_table(Path(path), 12, "3x4 pose, 12 floats per line").reshape(-1, 3, 4)


def read_kitti_times(path: str | os.PathLike) -> np.ndarray:
    """Read a KITTI ``times.txt``: one time in seconds per line, strictly increasing.

    Returns:
        (N,) float64 seconds.
    """
    path = Path(path)
    t = _read_float_table(path, 1, "time in seconds")[:, 0]
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        i = int(bad[0]) + 1
        raise DataFormatError(
            f"{path}:{i + 1}: time {float(t[i])!r} is not after the previous line's {float(t[i - 1])!r}"
        )
    return t


#: velodyne (x forward, y left, z up) -> camera 0 (x right, y down, z forward) without the lever arm: the
#: rotation of KITTI's ``Tr`` to within a degree, used where a sequence has no ``calib.txt``
VELO_TO_CAM_NOMINAL = np.array(
    [[0.0, -1.0, 0.0, 0.0], [0.0, 0.0, -1.0, 0.0], [1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
)


def read_kitti_calib(path: str | os.PathLike) -> np.ndarray | None:
    """The ``Tr`` line of a KITTI ``calib.txt`` (``Tr: 12 floats``, velodyne -> camera 0) as a (4, 4) transform,
    or None when there is no file (DataFormatError for a file without a usable ``Tr``)."""
    path = Path(path)
    if not path.is_file():
        return None
    try:
        lines = path.read_text().splitlines()
    except (OSError, UnicodeDecodeError) as e:
        raise DataFormatError(f"{path}: cannot read the calibration ({e})") from e
    for i, line in enumerate(lines):
        key, sep, rest = line.partition(":")
        if sep and key.strip() in ("Tr", "Tr_velo_to_cam"):
            try:
                vals = np.asarray([float(v) for v in rest.split()], dtype=np.float64)
            except ValueError:
                raise DataFormatError(f"{path}:{i + 1}: cannot parse {line.strip()!r} as 12 floats") from None
            if vals.shape != (12,) or not np.isfinite(vals).all():
                raise DataFormatError(f"{path}:{i + 1}: Tr needs 12 finite floats (3x4 row-major), got {vals.size}")
            T = np.eye(4)
            T[:3] = vals.reshape(3, 4)
            if abs(np.linalg.det(T[:3, :3]) - 1.0) > 1e-3:
                raise DataFormatError(
                    f"{path}:{i + 1}: Tr's rotation has determinant {np.linalg.det(T[:3, :3]):.6f}, not 1"
                )
            return T
    raise DataFormatError(f"{path}: no 'Tr:' line (the velodyne -> camera 0 transform)")


def read_kitti_sequence(root: str | os.PathLike, seq: str | int) -> tuple[np.ndarray, np.ndarray]:
    """Poses and times of one sequence, checked to have one entry per frame.

    Returns:
        poses (N, 3, 4) float64, times (N,) float64.
    """
    poses_path, times_path = kitti_poses_path(root, seq), kitti_times_path(root, seq)
    poses, times = read_kitti_poses(poses_path), read_kitti_times(times_path)
    if poses.shape[0] != times.shape[0]:
        raise DataFormatError(
            f"{poses_path}: {poses.shape[0]} poses, but {times_path} has {times.shape[0]} times; "
            "expected one of each per frame"
        )
    return poses, times


# --------------------------------------------------------------------------- split


@dataclass(frozen=True)
class KittiSplit:
    """Database / query split of one sequence.

    Attributes:
        positions: (N, 2) float64 [northing, easting] = [z, x] of every frame, metres.
        times: (N,) float64 seconds of every frame.
        database: (D,) int64 frame ids kept as database, increasing.
        queries: (Q,) int64 frame ids kept as queries, increasing.
        positives: Q sorted int64 arrays of indices into ``database`` (not frame ids) within
            ``positive_radius`` (inclusive) of each query; empty where the query has no positive.
        database_time, positive_radius, min_displacement: the parameters used.
        skipped_database, skipped_queries: frames dropped by the min-displacement filter.
    """

    positions: np.ndarray
    times: np.ndarray
    database: np.ndarray
    queries: np.ndarray
    positives: tuple[np.ndarray, ...]
    database_time: float
    positive_radius: float
    min_displacement: float
    skipped_database: int
    skipped_queries: int

    @property
    def has_positive(self) -> np.ndarray:
        """(Q,) bool: the query has at least one database frame within the radius (it is evaluated)."""
        return np.array([p.size > 0 for p in self.positives], dtype=bool)

    @property
    def num_queries_with_positives(self) -> int:
        """Number of queries the evaluation protocol counts."""
        return int(self.has_positive.sum())


def displacement_filter(positions: np.ndarray, min_displacement: float) -> np.ndarray:
    """EgoNN's filter: keep a frame only if it is >= ``min_displacement`` from the last *kept* one.

    Args:
        positions: (M, 2) planar positions in frame order.

    Returns:
        (K,) int64 indices into ``positions``; the first frame is always kept.
    """
    keep: list[int] = []
    last: np.ndarray | None = None
    for i, p in enumerate(np.asarray(positions, dtype=np.float64)):
        if last is not None and np.linalg.norm(p - last) < min_displacement:
            continue
        keep.append(i)
        last = p
    return np.asarray(keep, dtype=np.int64)


def kitti_split(
    poses: np.ndarray,
    times: np.ndarray,
    database_time: float = DATABASE_TIME,
    positive_radius: float = POSITIVE_RADIUS,
    min_displacement: float = MIN_DISPLACEMENT,
) -> KittiSplit:
    """Split a sequence into database (time < ``database_time``) and queries (time >= ``database_time``).

    The boundary frame (time exactly ``database_time``) is a query. EgoNN uses two closed ranges,
    [0, 170] and [170, end], which would put such a frame in both sets; sequence 00 has none
    (169.912 s, then 170.016 s). The min-displacement filter runs separately over the database and over
    the queries, each restarting at its first frame (as EgoNN's ``get_scans`` is called once per set);
    ``min_displacement=0`` keeps every frame. Queries without a positive stay in the split, with an
    empty ``positives`` entry.

    Args:
        poses: (N, 3, 4) or (N, 12) camera-0 poses; only the translation's x and z are used.
        times: (N,) seconds.
    """
    poses = np.asarray(poses, dtype=np.float64)
    times = np.asarray(times, dtype=np.float64)
    if poses.ndim == 2 and poses.shape[1] == 12:
        poses = poses.reshape(-1, 3, 4)
    if poses.ndim != 3 or poses.shape[1:] != (3, 4):
        raise ValueError(f"poses must be (N, 3, 4) or (N, 12), got shape {poses.shape}")
    if times.ndim != 1 or times.shape[0] != poses.shape[0]:
        raise ValueError(f"times must be ({poses.shape[0]},) to match the poses, got shape {times.shape}")
    if not (np.isfinite(poses).all() and np.isfinite(times).all()):
        raise ValueError("poses and times must be finite")
    if positive_radius <= 0 or min_displacement < 0:
        raise ValueError(
            f"need positive_radius > 0 and min_displacement >= 0, got {positive_radius}, {min_displacement}"
        )
    positions = np.stack([poses[:, 2, 3], poses[:, 0, 3]], axis=1)  # [northing, easting] = [z, x]
    frames = np.arange(poses.shape[0], dtype=np.int64)
    db_all, q_all = frames[times < database_time], frames[times >= database_time]
    database = db_all[displacement_filter(positions[db_all], min_displacement)]
    queries = q_all[displacement_filter(positions[q_all], min_displacement)]
    if database.size and queries.size:
        hits = cKDTree(positions[database]).query_ball_point(positions[queries], r=positive_radius)
        positives = tuple(np.sort(np.asarray(h, dtype=np.int64)) for h in hits)
    else:
        positives = tuple(np.zeros(0, dtype=np.int64) for _ in queries)
    return KittiSplit(
        positions=positions,
        times=times,
        database=database,
        queries=queries,
        positives=positives,
        database_time=float(database_time),
        positive_radius=float(positive_radius),
        min_displacement=float(min_displacement),
        skipped_database=int(db_all.size - database.size),
        skipped_queries=int(q_all.size - queries.size),
    )


def kitti_evaluation_sets(
    split: KittiSplit, seq: str | int, num_points: int = 4096
) -> tuple[list[dict[int, dict[Any, Any]]], list[dict[int, dict[Any, Any]]]]:
    """The split in the PointNetVLAD evaluation-pickle structure, with two runs.

    Run 0 is the database, run 1 the queries: ``database_sets = [db_dict, {}]`` and
    ``query_sets = [{}, query_dict]``. Entries are ``{'query': rel_path, 'northing': z, 'easting': x}``;
    query entries also hold ``0: [indices into db_dict within the radius]`` (possibly empty: the
    evaluation skips such queries).
    """

    def entry(frame: int) -> dict[Any, Any]:
        north, east = split.positions[frame]
        return {"query": kitti_cloud_rel_path(seq, frame, num_points), "northing": float(north), "easting": float(east)}

    db = {i: entry(int(f)) for i, f in enumerate(split.database)}
    queries: dict[int, dict[Any, Any]] = {}
    for i, (f, pos) in enumerate(zip(split.queries, split.positives)):
        queries[i] = entry(int(f))
        queries[i][0] = [int(p) for p in pos]
    return [db, {}], [{}, queries]


# --------------------------------------------------------------------------- preparation


def kitti_preprocessor(num_points: int = 4096) -> SubmapPreprocessor:
    """The default KITTI scan -> submap settings.

    * ``min_range=2.0`` m (horizontal): drops the (0, 0, 0) "no return" points Velodynes emit and any
      ego-vehicle returns; the HDL-64E's lowest beam (-24.9 deg at 1.73 m) first meets the ground at
      about 3.7 m, so no scene structure is lost.
    * ``max_range=50.0`` m (horizontal): a single HDL-64E sweep is dense enough to describe facades and
      vegetation up to about 50 m; beyond that it is a few sparse rings, and a single ground plane no
      longer fits a road that bends and climbs, so ground residue would leak into the cloud. After the
      mean-radius-0.5 scaling [-1, 1] spans about +-25 m, similar to the Oxford submaps' +-20 m, and
      only a few per cent of the points fall outside and are dropped by the clip.
    * ground removal with the SubmapPreprocessor defaults (RANSAC plane, 0.25 m band).
    """
    return SubmapPreprocessor(num_points=num_points, max_range=50.0, min_range=2.0, ground_removal=True)


def kitti_frame_rng(seq: str | int, frame: int, seed: int = 0) -> np.random.Generator:
    """The generator ``prepare_kitti`` uses for one frame: fixed by (seed, sequence, frame) only."""
    seq_key = [ord(c) for c in _seq_name(seq)]
    return np.random.default_rng([int(seed), int(frame), *seq_key])


def preprocess_kitti_scan(
    scan: np.ndarray, preprocessor: SubmapPreprocessor, seq: str | int, frame: int, seed: int = 0
) -> np.ndarray:
    """One scan (N, >=3) metres -> (num_points, 3) float64 submap, with the frame's own generator."""
    return preprocessor(scan, kitti_frame_rng(seq, frame, seed))


def _prepare_frame(job: tuple[str, str, int, str, SubmapPreprocessor, int]) -> tuple[int, int, np.ndarray, float]:
    """Read, preprocess and write one scan. Returns (frame, number of raw points, centroid (3,) metres,
    metres_per_unit): the cloud's way back to metres in the Velodyne frame."""
    root, seq, frame, out_path, preprocessor, seed = job
    path = kitti_scan_path(root, seq, frame)
    scan = read_kitti_bin(path)
    try:
        cloud, centroid, metres_per_unit = preprocessor.with_transform(scan, kitti_frame_rng(seq, frame, seed))
    except ValueError as e:
        raise DataFormatError(f"{path}: cannot make a submap ({e})") from e
    write_cloud_bin(out_path, cloud)
    return frame, int(scan.shape[0]), centroid, metres_per_unit


def kitti_metric_table(
    poses: np.ndarray,
    frames: np.ndarray,
    centroids: np.ndarray,
    metres_per_unit: np.ndarray,
    velo_to_cam: np.ndarray | None,
    negated: bool = True,
) -> MetricTable:
    """The metric rows of ``frames`` (K,): the Velodyne's pose, camera-0 pose (N, 3, 4) @ ``velo_to_cam`` (4, 4), in
    the map (northing = z, easting = x; up = -y), heading along its x axis; ``velo_to_cam`` None: the camera's
    position with :data:`VELO_TO_CAM_NOMINAL` (the heading of its optical axis)."""
    T = np.tile(np.eye(4), (len(frames), 1, 1))
    T[:, :3, :] = np.asarray(poses, dtype=np.float64)[np.asarray(frames, dtype=np.int64)]
    T = T @ (VELO_TO_CAM_NOMINAL if velo_to_cam is None else np.asarray(velo_to_cam, dtype=np.float64))
    north, east, heading, _ = sensor_rows(T, (2, 0))
    return MetricTable(
        np.asarray(frames, dtype=np.int64).copy(),
        north,
        east,
        heading,
        np.asarray(centroids, dtype=np.float64).reshape(-1, 3),
        np.asarray(metres_per_unit, dtype=np.float64),
        np.full(len(frames), bool(negated)),
    )


def prepare_kitti(
    root: str | os.PathLike,
    seq: str | int,
    out_root: str | os.PathLike,
    preprocessor: SubmapPreprocessor | None = None,
    database_time: float = DATABASE_TIME,
    positive_radius: float = POSITIVE_RADIUS,
    min_displacement: float = MIN_DISPLACEMENT,
    progress: bool = True,
    seed: int = 0,
    num_workers: int = 0,
    require_images: bool = True,
) -> dict[str, Any]:
    """Prepare one KITTI sequence in the PointNetVLAD evaluation layout (see the module docstring).

    Every database and query frame kept by :func:`kitti_split` is read, turned into a submap by
    ``preprocessor`` (default :func:`kitti_preprocessor`) with :func:`kitti_frame_rng`, so the output
    does not depend on ``num_workers`` or order, and written as float64. The lidar->image index maps
    each frame to ``[frame]`` (the odometry camera and LiDAR are synchronised); images are found with
    :data:`KITTI_IMAGE_PATTERN` under ``<root>/sequences``. Inputs are checked before anything is
    written, and the pickles are written last (the query pickle is the "done" marker).

    Args:
        num_workers: processes for the scans; 0 works in this process.
        require_images: raise if a kept frame has no image; otherwise leave it out of the index.

    Returns:
        Summary: counts, parameters and output paths.
    """
    seq = _seq_name(seq)
    preprocessor = kitti_preprocessor() if preprocessor is None else preprocessor
    out_root = Path(out_root)
    poses, times = read_kitti_sequence(root, seq)
    velo_to_cam = read_kitti_calib(kitti_calib_path(root, seq))
    split = kitti_split(poses, times, database_time, positive_radius, min_displacement)
    frames = np.concatenate([split.database, split.queries])
    missing = [p for p in (kitti_scan_path(root, seq, f) for f in frames) if not p.is_file()]
    if missing:
        raise DataFormatError(
            f"{missing[0]}: scan not found ({len(missing)} of {frames.size} kept frames have no scan)"
        )
    with_image = [int(f) for f in frames if kitti_image_path(root, seq, f).is_file()]
    if require_images and len(with_image) < frames.size:
        absent = sorted(set(int(f) for f in frames) - set(with_image))
        raise DataFormatError(
            f"{kitti_image_path(root, seq, absent[0])}: image not found ({len(absent)} of {frames.size} kept frames "
            "have no image; pass require_images=False to leave them out of the index)"
        )

    seq_dir = out_root / "kitti" / seq
    jobs = [
        (
            str(root),
            seq,
            int(f),
            str(out_root / kitti_cloud_rel_path(seq, f, preprocessor.num_points)),
            preprocessor,
            seed,
        )
        for f in frames
    ]
    raw_counts = np.zeros(frames.size, dtype=np.int64)
    centroids, scales = np.zeros((frames.size, 3)), np.zeros(frames.size)
    bar = tqdm(total=len(jobs), desc=f"KITTI {seq}", unit="scan", disable=not progress)
    try:
        if num_workers > 0:
            # spawn, not fork: the caller may hold threads (torch, OpenMP) that fork would copy half-locked
            with ProcessPoolExecutor(max_workers=num_workers, mp_context=multiprocessing.get_context("spawn")) as pool:
                results = pool.map(_prepare_frame, jobs, chunksize=max(1, len(jobs) // (16 * num_workers)))
                for i, (_, n, c, m) in enumerate(results):
                    raw_counts[i], centroids[i], scales[i] = n, c, m
                    bar.update()
        else:
            for i, job in enumerate(jobs):
                _, raw_counts[i], centroids[i], scales[i] = _prepare_frame(job)
                bar.update()
    finally:
        bar.close()

    database_sets, query_sets = kitti_evaluation_sets(split, seq, preprocessor.num_points)
    index_path = seq_dir / "lidar2image_ndx.pickle"
    db_path = out_root / f"kitti_{seq}_evaluation_database.pickle"
    query_path = out_root / f"kitti_{seq}_evaluation_query.pickle"
    metric_path = seq_dir / METRIC_CSV
    write_metric_csv(
        metric_path, kitti_metric_table(poses, frames, centroids, scales, velo_to_cam, preprocessor.negate)
    )
    if velo_to_cam is None:
        frame = f"camera 0 (no calib.txt at {kitti_calib_path(root, seq)}: the heading is the camera's)"
        log.warning(
            "%s: no calib.txt at %s, so the metric file's poses are camera 0's (its position and the "
            "heading of its optical axis, the Velodyne's axes taken as the nominal rotation); verification "
            "works in that frame, its poses about 0.3 m from the LiDAR's",
            metric_path,
            kitti_calib_path(root, seq),
        )
    else:
        frame = "velodyne (camera 0 pose @ calib.txt Tr)"
    write_pickle(index_path, {f: [f] for f in with_image})
    write_pickle(db_path, database_sets)
    write_pickle(query_path, query_sets)
    return {
        "sequence": seq,
        "num_frames": int(times.shape[0]),
        "num_database": int(split.database.size),
        "num_queries": int(split.queries.size),
        "num_queries_with_positives": split.num_queries_with_positives,
        "skipped_database": split.skipped_database,
        "skipped_queries": split.skipped_queries,
        "num_images_indexed": len(with_image),
        "raw_points": {"min": int(raw_counts.min()), "mean": float(raw_counts.mean()), "max": int(raw_counts.max())}
        if raw_counts.size
        else {},
        "database_time": split.database_time,
        "positive_radius": split.positive_radius,
        "min_displacement": split.min_displacement,
        "seed": int(seed),
        "preprocessor": dataclasses.asdict(preprocessor),
        "cloud_dir": str(seq_dir / f"pointcloud_{preprocessor.num_points}"),
        "lidar2image_index": str(index_path),
        "database_pickle": str(db_path),
        "query_pickle": str(query_path),
        "metric": {"file": str(metric_path), "frame": frame},
        "image_root": str(Path(root) / "sequences"),
        "image_pattern": KITTI_IMAGE_PATTERN,
    }
