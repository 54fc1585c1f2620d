"""Turn raw LiDAR points into the PointNetVLAD submap representation.

PointNetVLAD (and so MinkLoc++) works on clouds of exactly ``num_points`` points with the ground
removed, centred, scaled to a mean radius of 0.5, negated and clipped to [-1, 1]. The same
steps serve the synthetic generator (accumulated pushbroom scans) and KITTI (single Velodyne scans).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def crop_range(points: np.ndarray, max_range: float, min_range: float = 0.0) -> np.ndarray:
    """Keep points whose horizontal distance to the sensor (origin) lies in [min_range, max_range].

    Args:
        points: (N, >=3); only x and y are used for the range.
    """
    r = np.hypot(points[:, 0], points[:, 1])
    return points[(r >= min_range) & (r <= max_range)]


def fit_ground_plane(
    points: np.ndarray,
    rng: np.random.Generator,
    inlier_dist: float = 0.2,
    iterations: int = 100,
    max_tilt_deg: float = 20.0,
    candidate_quantile: float = 0.3,
) -> tuple[np.ndarray, float] | None:
    """RANSAC fit of the ground plane ``n . p + d = 0`` (n unit, n_z > 0) among the lowest points.

    Only points below the ``candidate_quantile`` of z are sampled, and planes tilted more than
    ``max_tilt_deg`` from horizontal are rejected, so walls are never taken for the ground.

    Returns:
        (normal (3,), d) of the plane with the most inliers among all points, or None when no
        near-horizontal plane is found.
    """
    xyz = points[:, :3].astype(np.float64)
    if xyz.shape[0] < 3:
        return None
    cand = xyz[xyz[:, 2] <= np.quantile(xyz[:, 2], candidate_quantile)]
    if cand.shape[0] < 3:
        return None
    min_nz = np.cos(np.deg2rad(max_tilt_deg))
    idx = rng.integers(0, cand.shape[0], size=(iterations, 3))
    p0, p1, p2 = cand[idx[:, 0]], cand[idx[:, 1]], cand[idx[:, 2]]
    n = np.cross(p1 - p0, p2 - p0)
    norm = np.linalg.norm(n, axis=1)
    ok = norm > 1e-9
    n[ok] /= norm[ok, None]
    n *= np.where(n[:, 2:3] < 0, -1.0, 1.0)
    ok &= n[:, 2] >= min_nz
    if not ok.any():
        return None
    n, p0 = n[ok], p0[ok]
    d = -(n * p0).sum(axis=1)
    # inlier counts, chunked to bound memory
    counts = np.zeros(n.shape[0], dtype=np.int64)
    for s in range(0, xyz.shape[0], 65536):
        dist = np.abs(xyz[s : s + 65536] @ n.T + d)
        counts += (dist <= inlier_dist).sum(axis=0)
    best = int(np.argmax(counts))
    normal, offset = n[best], float(d[best])
    # least-squares refinement on the inliers: z = a x + b y + c
    inl = xyz[np.abs(xyz @ normal + offset) <= inlier_dist]
    if inl.shape[0] >= 3:
        A = np.c_[inl[:, 0], inl[:, 1], np.ones(inl.shape[0])]
        (a, b, c), *_ = np.linalg.lstsq(A, inl[:, 2], rcond=None)
        refined = np.array([-a, -b, 1.0])
        scale = np.linalg.norm(refined)
        if refined[2] / scale >= min_nz:
            normal, offset = refined / scale, -c / scale
    return normal, offset


def remove_ground(
    points: np.ndarray,
    rng: np.random.Generator,
    height: float = 0.25,
    inlier_dist: float = 0.2,
    iterations: int = 100,
) -> np.ndarray:
    """Remove points within ``height`` metres above (or anywhere below) the RANSAC ground plane.

    If no ground plane is found, the points are returned unchanged.
    """
    plane = fit_ground_plane(points, rng, inlier_dist=inlier_dist, iterations=iterations)
    if plane is None:
        return points
    normal, d = plane
    h = points[:, :3] @ normal + d
    return points[h > height]


def row_keys(cells: np.ndarray) -> np.ndarray | None:
    """One int64 key per row of an (N, 3) int array, ordered like the rows' lexicographic order
    (so ``np.unique`` on the keys equals ``np.unique(cells, axis=0)``, ~15x faster); None if the
    extent would overflow int64."""
    lo = cells.min(axis=0)
    dims = cells.max(axis=0) - lo + 1
    if float(dims[0]) * float(dims[1]) * float(dims[2]) >= 2.0**62:
        return None
    c = cells - lo
    return (c[:, 0] * dims[1] + c[:, 1]) * dims[2] + c[:, 2]


def voxel_downsample(points: np.ndarray, voxel: float) -> np.ndarray:
    """Average the points inside each cubic voxel of side ``voxel``. (N, 3) -> (M, 3), M <= N,
    voxels in lexicographic order of their integer cell."""
    if points.shape[0] == 0:
        return np.zeros((0, 3), dtype=np.float64)
    cells = np.floor(points[:, :3] / voxel).astype(np.int64)
    keys = row_keys(cells)
    if keys is None:
        _, inv, counts = np.unique(cells, axis=0, return_inverse=True, return_counts=True)
    else:
        _, inv, counts = np.unique(keys, return_inverse=True, return_counts=True)
    inv = inv.reshape(-1)
    out = np.stack([np.bincount(inv, weights=points[:, i], minlength=counts.size) for i in range(3)], axis=1)
    return out / counts[:, None]


def resample_to(points: np.ndarray, num_points: int, rng: np.random.Generator) -> np.ndarray:
    """Exactly ``num_points`` points: a random subset, or all points plus random duplicates."""
    n = points.shape[0]
    if n == 0:
        raise ValueError("cannot resample an empty cloud")
    if n >= num_points:
        return points[rng.choice(n, num_points, replace=False)]
    extra = rng.choice(n, num_points - n, replace=True)
    return np.concatenate([points, points[extra]], axis=0)


def grid_downsample_to(
    points: np.ndarray, num_points: int, rng: np.random.Generator, iterations: int = 12
) -> np.ndarray:
    """PointNetVLAD-style downsampling: the coarsest voxel grid that keeps >= ``num_points``
    voxels (bisection on the voxel size), then a random subset / random duplicates to exactly
    ``num_points``. Gives a spatially even density instead of the sensor's near-field clustering.
    """
    xyz = points[:, :3].astype(np.float64)
    if xyz.shape[0] <= num_points:
        return resample_to(xyz, num_points, rng)
    extent = float(np.max(xyz.max(axis=0) - xyz.min(axis=0)))
    lo, hi = 0.0, max(extent, 1e-6)
    best = xyz
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        if mid <= 0:
            break
        ds = voxel_downsample(xyz, mid)
        if ds.shape[0] >= num_points:
            best, lo = ds, mid
        else:
            hi = mid
    return resample_to(best, num_points, rng)


def normalize_pnv(points: np.ndarray, mean_radius: float = 0.5, negate: bool = True) -> np.ndarray:
    """Centre on the centroid, scale so the mean distance to it is ``mean_radius``, optionally negate."""
    xyz = points[:, :3] - points[:, :3].mean(axis=0, keepdims=True)
    d = np.linalg.norm(xyz, axis=1).mean()
    if d <= 0:
        raise ValueError("cannot normalise a cloud whose points all coincide")
    xyz = xyz * (mean_radius / d)
    return -xyz if negate else xyz


@dataclass
class SubmapPreprocessor:
    """Raw points -> (num_points, 3) float64 in [-1, 1], the PointNetVLAD submap representation.

    Steps: optional range crop; optional ground removal; grid downsampling to ``num_points``;
    normalisation (centre, mean radius ``mean_radius``, negate); points outside [-1, 1]^3 are
    dropped and the cloud is refilled to ``num_points`` with random duplicates.
    """

    num_points: int = 4096
    max_range: float | None = None
    min_range: float = 0.0
    ground_removal: bool = True
    ground_height: float = 0.25
    mean_radius: float = 0.5
    negate: bool = True

    def __call__(self, points: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """points: (N, >=3) metres in the sensor frame (z up). Returns (num_points, 3) float64."""
        return self.with_transform(points, rng)[0]

    def with_transform(self, points: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, float]:
        """:meth:`__call__`'s cloud (the same bytes from the same generator state) and the transform back to metres:
        (cloud (num_points, 3), centroid (3,) metres, metres_per_unit), with ``metric = centroid + sign *
        metres_per_unit * cloud`` (``sign`` -1 when ``negate``)."""
        pts = np.asarray(points, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] < 3:
            raise ValueError(f"expected (N, >=3) points, got shape {pts.shape}")
        pts = pts[np.isfinite(pts[:, :3]).all(axis=1)]
        if self.max_range is not None or self.min_range > 0:
            pts = crop_range(pts, self.max_range if self.max_range is not None else np.inf, self.min_range)
        if self.ground_removal:
            pts = remove_ground(pts, rng, height=self.ground_height)
        if pts.shape[0] < 3:
            raise ValueError(f"only {pts.shape[0]} points left after cropping and ground removal")
        pts = grid_downsample_to(pts[:, :3], self.num_points, rng)
        centroid = pts.mean(axis=0)
        metres_per_unit = float(np.linalg.norm(pts - centroid, axis=1).mean()) / self.mean_radius
        pts = normalize_pnv(pts, self.mean_radius, self.negate)
        inside = np.all(np.abs(pts) <= 1.0, axis=1)
        if not inside.all():
            pts = resample_to(pts[inside], self.num_points, rng)
        return pts, centroid, metres_per_unit
