"""Pushbroom LiDAR: vertical scan fans perpendicular to the direction of travel, accumulated into submaps.

RobotCar's PointNetVLAD clouds come from a 2-D LMS scanner sweeping a plane across the street while
the vehicle drives; the scans of about 20 m of trajectory are stacked with the vehicle poses. Here each
scan line is a fan of beams in the vertical plane through the vehicle, perpendicular to its heading,
from ``elevation_deg[0]`` (below horizontal, hitting the road) on the left, over the top, down to the
same angle on the right. All beams of one side share one ground-plane ray, so a scan line costs two
2-D ray casts (see :mod:`raycast`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from minklocpp.data.synthetic.conditions import Condition
from minklocpp.data.synthetic.raycast import cast_rays
from minklocpp.data.synthetic.scene import RunScene
from minklocpp.data.synthetic.trajectory import Trajectory


@dataclass
class LidarConfig:
    """The pushbroom scanner.

    Attributes:
        sensor_height_m: height of the scan centre above the road.
        elevation_deg: (lowest, highest) beam elevation on each side; beams are ``beams_per_side``
            evenly spaced in between (the highest ones look almost straight up).
        scan_spacing_m: distance driven between scan lines.
        max_range_m: no returns beyond this range.
        range_noise_m: std of the range error of a return.
        max_hits: nearest primitives kept per ground ray.
        lines_per_batch: scan lines ray-cast together (memory/speed trade-off; does not change results).
    """

    sensor_height_m: float = 2.2
    elevation_deg: tuple[float, float] = (-20.0, 84.0)
    beams_per_side: int = 64
    scan_spacing_m: float = 0.3
    max_range_m: float = 40.0
    range_noise_m: float = 0.02
    max_hits: int = 6
    lines_per_batch: int = 128


def scan_lines(
    scene: RunScene, xy: np.ndarray, heading: np.ndarray, cond: Condition, rng: np.random.Generator, cfg: LidarConfig
) -> tuple[np.ndarray, np.ndarray]:
    """Cast the scan fans of consecutive scan lines.

    Args:
        xy: (L, 2) vehicle positions; heading: (L,) radians.

    Returns:
        points: (N, 3) float64 world returns (x, y, z), ground and weather returns included;
        line: (N,) int64 index of the scan line of each point (non-decreasing).
    """
    el = np.deg2rad(np.linspace(cfg.elevation_deg[0], cfg.elevation_deg[1], cfg.beams_per_side))
    tan_e, cos_e, sin_e = np.tan(el), np.cos(el), np.sin(el)
    hs = cfg.sensor_height_m
    with np.errstate(divide="ignore"):
        t_ground = np.where(tan_e < 0, hs / -tan_e, np.inf)  # (B,)
    h_max = cfg.max_range_m * cos_e
    left = np.stack([-np.sin(heading), np.cos(heading)], axis=1)
    origins = np.repeat(xy, 2, axis=0)
    dirs = np.stack([left, -left], axis=1).reshape(-1, 2)
    seg_ids, circ_ids = scene.index.query_cells_near(xy, cfg.max_range_m)
    hits = cast_rays(scene.prims, origins, dirs, seg_ids, circ_ids, cfg.max_hits, near=0.3, far=cfg.max_range_m)
    lam = hits.lam[:, None, :]  # (R, 1, K)
    with np.errstate(invalid="ignore"):  # inf * 0 for a missed hit and the horizontal beam: NaN, never covered
        z_at = hs + lam * tan_e[None, :, None]  # (R, B, K)
    limit = np.minimum(t_ground, h_max)[None, :, None]
    cov = (z_at >= hits.z_bottom[:, None, :]) & (z_at <= hits.z_top[:, None, :]) & (lam < limit)
    first = np.argmax(cov, axis=2)
    has = np.take_along_axis(cov, first[..., None], axis=2)[..., 0]
    lam_hit = np.take_along_axis(np.broadcast_to(lam, cov.shape), first[..., None], axis=2)[..., 0]
    ground = ~has & (t_ground < h_max)[None, :]
    horiz = np.where(has, lam_hit, np.where(ground, t_ground[None, :], np.nan))  # (R, B)
    valid = has | ground
    rng_noise = rng.normal(0.0, cfg.range_noise_m, horiz.shape)
    r = horiz / cos_e[None, :] + rng_noise
    if cond.lidar_dropout > 0:
        valid &= rng.random(valid.shape) >= cond.lidar_dropout
    if cond.lidar_near > 0:
        spurious = rng.random(valid.shape) < cond.lidar_near
        r_sp = rng.uniform(*cond.lidar_near_range_m, size=valid.shape)
        r = np.where(spurious & (~valid | (r_sp < r)), r_sp, r)
        valid |= spurious
    R_idx, B_idx = np.nonzero(valid)
    rr = r[R_idx, B_idx]
    pts_xy = origins[R_idx] + dirs[R_idx] * (rr * cos_e[B_idx])[:, None]
    pts_z = hs + rr * sin_e[B_idx]
    points = np.concatenate([pts_xy, pts_z[:, None]], axis=1)
    return points, R_idx // 2


def to_local(points: np.ndarray, centre: np.ndarray, heading: float) -> np.ndarray:
    """World (N, 3) -> submap frame: x along the heading, y to the left, z up, origin at ``centre`` on the road."""
    c, s = np.cos(heading), np.sin(heading)
    d = points[:, :2] - centre[None]
    return np.stack([d[:, 0] * c + d[:, 1] * s, -d[:, 0] * s + d[:, 1] * c, points[:, 2]], axis=1)


class ScanCache:
    """Scan lines of one traversal at fixed run distances ``j * scan_spacing_m``, computed in
    batches of ``lines_per_batch`` lines on demand. Each batch draws its noise from its own
    generator, so results do not depend on which submaps are requested or in what order.
    """

    def __init__(self, scene: RunScene, traj: Trajectory, cond: Condition, cfg: LidarConfig, seed: list[int]) -> None:
        self.scene, self.traj, self.cond, self.cfg, self.seed = scene, traj, cond, cfg, seed
        self.num_lines = int(np.floor(traj.length / cfg.scan_spacing_m)) + 1
        self._batches: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def _batch(self, b: int) -> tuple[np.ndarray, np.ndarray]:
        if b not in self._batches:
            j = np.arange(b * self.cfg.lines_per_batch, min((b + 1) * self.cfg.lines_per_batch, self.num_lines))
            xy, hd = self.traj.pose(j * self.cfg.scan_spacing_m)
            rng = np.random.default_rng(self.seed + [b])
            pts, line = scan_lines(self.scene, xy, hd, self.cond, rng, self.cfg)
            self._batches[b] = (pts, j[line] * self.cfg.scan_spacing_m)
        return self._batches[b]

    def drop_before(self, s: float) -> None:
        """Forget batches that end before run distance ``s`` (bounded memory while sweeping forward)."""
        last = int(np.floor(s / self.cfg.scan_spacing_m)) // self.cfg.lines_per_batch
        for b in [b for b in self._batches if b < last]:
            del self._batches[b]

    def points(self, s_lo: float, s_hi: float) -> np.ndarray:
        """World points (N, 3) of the scan lines with run distance in [s_lo, s_hi]."""
        j0 = max(int(np.ceil(s_lo / self.cfg.scan_spacing_m)), 0)
        j1 = min(int(np.floor(s_hi / self.cfg.scan_spacing_m)), self.num_lines - 1)
        if j1 < j0:
            return np.zeros((0, 3))
        parts = []
        for b in range(j0 // self.cfg.lines_per_batch, j1 // self.cfg.lines_per_batch + 1):
            pts, s = self._batch(b)
            keep = (s >= s_lo - 1e-9) & (s <= s_hi + 1e-9)
            parts.append(pts[keep])
        return np.concatenate(parts, axis=0)

    def submap(self, s_centre: float, length: float) -> np.ndarray:
        """Raw submap (N, 3) in the local frame of the pose at ``s_centre``: the scans within +-length/2."""
        pts = self.points(s_centre - length / 2, s_centre + length / 2)
        xy, hd = self.traj.pose(np.array([s_centre]))
        return to_local(pts, xy[0], float(hd[0]))
