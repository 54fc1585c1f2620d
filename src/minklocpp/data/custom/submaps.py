"""Scans -> submaps: which scans make each submap, and the cloud pipeline that turns the points into
the stored representation.

* :class:`SingleScan`: every scan (at least ``min_spacing_m`` of travel after the previous kept one)
  is a submap, in its own sensor frame (KITTI-style evaluation, 360-degree sensors).
* :class:`AccumulatedSubmaps`: as PointNetVLAD built Oxford's: every ``stride_m`` of travel a submap
  of the scans within ``length_m`` of travel around it, moved into the anchor scan's frame (pushbroom
  or narrow sensors, depth cameras).
* :class:`CloudPipeline`: crop (range, height), optional ground removal, voxel downsampling in metres,
  a fixed number of points (or not), normalisation (PointNetVLAD's mean radius 0.5 or a fixed metric
  scale, so that voxel sizes stay metres) into [-1, 1].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from minklocpp.data.preprocess import (
    crop_range,
    grid_downsample_to,
    normalize_pnv,
    remove_ground,
    resample_to,
    voxel_downsample,
)


def travelled(planar: np.ndarray) -> np.ndarray:
    """(N,) cumulative distance along the (N, 2) positions, 0 at the first."""
    planar = np.asarray(planar, dtype=np.float64).reshape(-1, 2)
    if planar.shape[0] == 0:
        return np.zeros(0)
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(planar, axis=0), axis=1))])


@dataclass
class SubmapPlan:
    """One submap: the scan whose pose and time it takes (``anchor``) and the scans it holds."""

    anchor: int
    members: np.ndarray


@dataclass
class SingleScan:
    """Each scan is a submap; ``min_spacing_m`` > 0 skips scans closer than that (in travel) to the
    last kept one (a vehicle standing at a light would otherwise give many copies of one place)."""

    min_spacing_m: float = 0.0

    def __post_init__(self) -> None:
        if float(self.min_spacing_m) < 0:
            raise ValueError(f"data.benchmark.submaps.min_spacing_m must be >= 0, got {self.min_spacing_m}")

    def plan(self, planar: np.ndarray) -> list[SubmapPlan]:
        d = travelled(planar)
        out, last = [], -np.inf
        for i in range(d.shape[0]):
            if d[i] - last >= float(self.min_spacing_m) or not out:
                out.append(SubmapPlan(i, np.asarray([i], dtype=np.int64)))
                last = d[i]
        return out


@dataclass
class AccumulatedSubmaps:
    """PointNetVLAD-style submaps: an anchor every ``stride_m`` of travel, holding every scan within
    ``length_m / 2`` of travel before and after it (20 m submaps every 10 m for Oxford's training set).
    ``max_scans`` caps the scans per submap (evenly spaced), bounding memory for dense sensors."""

    length_m: float = 20.0
    stride_m: float = 10.0
    max_scans: int | None = None

    def __post_init__(self) -> None:
        if not float(self.length_m) > 0 or not float(self.stride_m) > 0:
            raise ValueError(
                f"data.benchmark.submaps: length_m and stride_m must be > 0, got {self.length_m}, {self.stride_m}"
            )
        if self.max_scans is not None and int(self.max_scans) < 1:
            raise ValueError(f"data.benchmark.submaps.max_scans must be >= 1 or null, got {self.max_scans}")

    def plan(self, planar: np.ndarray) -> list[SubmapPlan]:
        d = travelled(planar)
        if d.size == 0:
            return []
        half = float(self.length_m) / 2
        out = []
        for target in np.arange(half, max(d[-1] - half, half) + 1e-9, float(self.stride_m)):
            anchor = int(np.argmin(np.abs(d - target)))
            members = np.flatnonzero(np.abs(d - d[anchor]) <= half)
            if self.max_scans is not None and members.size > int(self.max_scans):
                members = members[np.linspace(0, members.size - 1, int(self.max_scans)).round().astype(np.int64)]
            if out and out[-1].anchor == anchor:
                continue
            out.append(SubmapPlan(anchor, members))
        return out


@dataclass
class CloudPipeline:
    """Points of a submap (metres, anchor sensor frame, z up) -> the stored (P, 3) float64 in [-1, 1].

    Steps, in order: drop non-finite points; crop to ``min_range`` .. ``max_range`` (horizontal
    distance from the anchor sensor) and ``z_min`` .. ``z_max``; remove the ground (a RANSAC plane and
    a ``ground_height`` band; switch off for sensors that see none: indoor, handheld, aerial);
    ``voxel_m`` (voxel-grid average in metres); then ``num_points`` exactly (PointNetVLAD's coarsest
    grid keeping >= num_points voxels, then a random subset or duplicates) or, with ``num_points:
    null``, every remaining point; then normalise: ``scale_m: null`` centres on the centroid and
    scales to a mean radius of ``mean_radius`` (PointNetVLAD), a number keeps the sensor at the
    origin and divides by ``scale_m`` (so a quantisation step ``s`` is ``s * scale_m`` metres, the same
    for every submap); ``negate`` flips the axes as PointNetVLAD does. Points outside [-1, 1] are
    dropped (refilled to ``num_points`` by duplicates).
    """

    num_points: int | None = 4096
    min_range: float = 0.0
    max_range: float | None = None
    z_min: float | None = None
    z_max: float | None = None
    ground_removal: bool = True
    ground_height: float = 0.25
    voxel_m: float | None = None
    scale_m: float | None = None
    mean_radius: float = 0.5
    negate: bool = True

    def __post_init__(self) -> None:
        if self.num_points is not None and int(self.num_points) < 1:
            raise ValueError(f"data.benchmark.pipeline.num_points must be >= 1 or null, got {self.num_points}")
        for key in ("voxel_m", "scale_m", "max_range"):
            v = getattr(self, key)
            if v is not None and not float(v) > 0:
                raise ValueError(f"data.benchmark.pipeline.{key} must be > 0 or null, got {v}")
        if float(self.min_range) < 0:
            raise ValueError(f"data.benchmark.pipeline.min_range must be >= 0, got {self.min_range}")

    def __call__(self, points: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """(N, >=3) metres -> the stored (P, 3) cloud."""
        return self.with_transform(points, rng)[0]

    def with_transform(self, points: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, float]:
        """:meth:`__call__`'s cloud (the same bytes from the same generator state) and the way back to metres:
        (cloud (P, 3), centroid (3,) metres, metres_per_unit), with ``metric = centroid + sign * metres_per_unit *
        cloud`` (``sign`` -1 when ``negate``) in the anchor sensor's frame; ``scale_m``: centroid 0, ``scale_m``."""
        pts = np.asarray(points, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] < 3:
            raise ValueError(f"expected (N, >=3) points, got shape {pts.shape}")
        pts = pts[np.isfinite(pts[:, :3]).all(axis=1), :3]
        if self.max_range is not None or self.min_range > 0:
            far = float(self.max_range) if self.max_range is not None else np.inf
            pts = crop_range(pts, far, float(self.min_range))
        if self.z_min is not None:
            pts = pts[pts[:, 2] >= float(self.z_min)]
        if self.z_max is not None:
            pts = pts[pts[:, 2] <= float(self.z_max)]
        if self.ground_removal:
            pts = remove_ground(pts, rng, height=float(self.ground_height))
        if pts.shape[0] < 3:
            raise ValueError(f"only {pts.shape[0]} points left after cropping and ground removal")
        if self.voxel_m is not None:
            pts = voxel_downsample(pts, float(self.voxel_m))
        if self.num_points is not None:
            pts = grid_downsample_to(pts, int(self.num_points), rng)
        if self.scale_m is None:
            centroid = pts[:, :3].mean(axis=0)
            metres_per_unit = float(np.linalg.norm(pts[:, :3] - centroid, axis=1).mean()) / float(self.mean_radius)
            pts = normalize_pnv(pts, float(self.mean_radius), bool(self.negate))
        else:
            centroid, metres_per_unit = np.zeros(3), float(self.scale_m)
            pts = pts / float(self.scale_m)
            pts = -pts if self.negate else pts
        inside = np.all(np.abs(pts) <= 1.0, axis=1)
        if not inside.all():
            if not inside.any():
                raise ValueError(f"no point lies within scale_m = {self.scale_m} m of the sensor")
            pts = pts[inside]
            if self.num_points is not None:
                pts = resample_to(pts, int(self.num_points), rng)
        return pts, centroid, metres_per_unit
