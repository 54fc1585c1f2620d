"""The written submaps: raw pushbroom scans -> the PointNetVLAD cloud, and how many distinct points each holds.

The preprocessor (:class:`~minklocpp.data.preprocess.SubmapPreprocessor`) downsamples the non-ground returns to
``num_points``, normalises them, drops the points outside the [-1, 1] box and refills the cloud with duplicates of
the rest; a sparse sensor also pads a submap that had fewer returns than ``num_points``. ``distinct=True`` (the
dense variants) refills from the submap's own returns instead: the non-ground returns the first pass's transform
puts inside the box are downsampled to ``num_points`` again and mapped with that transform (their voxel centroids
lie inside the box, which is convex), so a submap with enough returns inside the box has ``num_points`` distinct
points. ``distinct=False`` is the preprocessor as it is (the standard town's bytes).
"""

from __future__ import annotations

import numpy as np

from minklocpp.data.preprocess import SubmapPreprocessor, crop_range, grid_downsample_to, remove_ground


def make_submap(
    pre: SubmapPreprocessor, raw: np.ndarray, rng: np.random.Generator, distinct: bool = False
) -> np.ndarray:
    """(N, 3) raw metres (sensor frame, z up) -> (num_points, 3) float64 in [-1, 1] (module docstring)."""
    if not distinct:
        return pre(raw, rng)
    state = rng.bit_generator.state  # the first pass's ground plane, drawn again below from the same state
    cloud, centroid, metres_per_unit = pre.with_transform(raw, rng)
    if count_distinct(cloud) >= pre.num_points:
        return cloud
    again = np.random.default_rng()
    again.bit_generator.state = state
    pts = np.asarray(raw, dtype=np.float64)
    pts = pts[np.isfinite(pts[:, :3]).all(axis=1)]
    if pre.max_range is not None or pre.min_range > 0:  # the preprocessor's own steps, in its order
        pts = crop_range(pts, pre.max_range if pre.max_range is not None else np.inf, pre.min_range)
    if pre.ground_removal:
        pts = remove_ground(pts, again, height=pre.ground_height)
    sign = -1.0 if pre.negate else 1.0
    pts = pts[:, :3]
    inside = pts[np.all(np.abs(sign * (pts - centroid) / metres_per_unit) <= 1.0, axis=1)]
    if inside.shape[0] <= count_distinct(cloud):  # no more returns inside the box than the cloud holds already
        return cloud
    return sign * (grid_downsample_to(inside, pre.num_points, rng) - centroid) / metres_per_unit


def count_distinct(cloud: np.ndarray) -> int:
    """The number of distinct rows of an (N, 3) cloud (a duplicate of the refill counts once)."""
    return int(np.unique(np.ascontiguousarray(cloud), axis=0).shape[0])


def density_summary(counts: list[int] | np.ndarray, num_points: int) -> dict:
    """Distinct points per written submap: how many submaps hold ``num_points`` distinct ones (``full``), the
    median, 5th percentile and minimum (the issue's criterion: full in at least 95 % of submaps)."""
    c = np.asarray(counts, dtype=np.int64)
    if c.size == 0:
        return {"num_points": int(num_points), "submaps": 0}
    return {
        "num_points": int(num_points),
        "submaps": int(c.size),
        "full_fraction": round(float((c >= num_points).mean()), 4),
        "distinct_median": float(np.median(c)),
        "distinct_p5": float(np.percentile(c, 5)),
        "distinct_min": int(c.min()),
    }


def density_line(summary: dict) -> str:
    """One line of :func:`density_summary` for the generation's log."""
    if not summary.get("submaps"):
        return "no submaps written"
    return (
        f"{100 * summary['full_fraction']:.1f} % of {summary['submaps']} submaps hold {summary['num_points']} "
        f"distinct non-ground points (median {summary['distinct_median']:.0f}, "
        f"5th percentile {summary['distinct_p5']:.0f}, min {summary['distinct_min']})"
    )
