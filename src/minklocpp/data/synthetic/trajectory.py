"""Vehicle trajectories along the route loop: lane offset, speed profile, timestamps and GPS noise."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class TrajectoryConfig:
    """How a traversal drives the loop.

    Attributes:
        corner_radius_m: radius of the rounded turns at street crossings.
        lane_offset_m: driving-lane centre, left of the street centreline (traffic keeps left, as in Oxford).
        lane_offset_jitter_m: per-run uniform change of the lane offset, +-.
        wander_m: amplitude of a slow lateral wander within the lane.
        speed_mps: (low, high) cruising speed of a run.
        corner_slowdown: fraction of the speed lost at the apex of a turn.
        gps_noise_m: std of the smooth (40 m correlation) error of recorded positions, per axis.
        gps_white_m: std of the white part of the recorded position error, per axis.
        sample_m: spacing of the dense trajectory samples used for interpolation.
    """

    corner_radius_m: float = 9.0
    lane_offset_m: float = 2.3
    lane_offset_jitter_m: float = 0.6
    wander_m: float = 0.3
    speed_mps: tuple[float, float] = (6.5, 8.5)
    corner_slowdown: float = 0.45
    gps_noise_m: float = 1.0
    gps_white_m: float = 0.2
    sample_m: float = 0.1


def centreline(route: np.ndarray, radius: float, step: float) -> tuple[np.ndarray, np.ndarray]:
    """Densely sample the street centreline of a rectilinear loop with rounded corners.

    Args:
        route: (M, 2) loop corners (closed implicitly).

    Returns:
        points (N, 2) and unit tangents (N, 2), about ``step`` apart, starting on the first arc.
    """
    M = route.shape[0]
    prev, nxt = np.roll(route, 1, axis=0), np.roll(route, -1, axis=0)
    a = (route - prev) / np.linalg.norm(route - prev, axis=1, keepdims=True)
    b = (nxt - route) / np.linalg.norm(nxt - route, axis=1, keepdims=True)
    pts, tans = [], []
    for k in range(M):
        left = np.array([-a[k, 1], a[k, 0]])
        turn_left = a[k, 0] * b[k, 1] - a[k, 1] * b[k, 0] > 0
        n = left if turn_left else -left
        s_pt = route[k] - radius * a[k]
        centre = s_pt + radius * n
        th0 = np.arctan2(*(s_pt - centre)[::-1])
        sweep = np.pi / 2 if turn_left else -np.pi / 2
        m_arc = max(int(np.ceil(abs(sweep) * radius / step)), 2)
        th = th0 + sweep * np.arange(m_arc) / m_arc
        pts.append(centre + radius * np.stack([np.cos(th), np.sin(th)], axis=1))
        sgn = 1.0 if turn_left else -1.0
        tans.append(sgn * np.stack([-np.sin(th), np.cos(th)], axis=1))
        e_pt = route[k] + radius * b[k]
        s_next = nxt[k] - radius * b[k]
        length = np.linalg.norm(s_next - e_pt)
        m_line = max(int(np.ceil(length / step)), 1)
        f = np.arange(m_line)[:, None] / m_line
        pts.append(e_pt + f * (s_next - e_pt))
        tans.append(np.repeat(b[k][None], m_line, axis=0))
    return np.concatenate(pts), np.concatenate(tans)


@dataclass(frozen=True)
class Trajectory:
    """One traversal of the loop, densely sampled.

    Attributes:
        xy: (N, 2) vehicle positions (local metres); heading: (N,) radians, unwrapped (0 = east).
        s: (N,) distance driven from the start of the run (metres), increasing.
        t_us: (N,) float64 time in microseconds since the epoch, increasing.
        gps_error: (N, 2) float64 error added to recorded positions (x, y).
    """

    xy: np.ndarray
    heading: np.ndarray
    s: np.ndarray
    t_us: np.ndarray
    gps_error: np.ndarray

    @property
    def length(self) -> float:
        return float(self.s[-1])

    def pose(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Positions (Q, 2) and headings (Q,) at run distances ``s`` (Q,)."""
        s = np.asarray(s, dtype=np.float64)
        xy = np.stack([np.interp(s, self.s, self.xy[:, 0]), np.interp(s, self.s, self.xy[:, 1])], axis=1)
        return xy, np.interp(s, self.s, self.heading)

    def time_us(self, s: np.ndarray) -> np.ndarray:
        """Time (Q,) float64 microseconds at run distances ``s``."""
        return np.interp(np.asarray(s, dtype=np.float64), self.s, self.t_us)

    def s_at_time(self, t_us: np.ndarray) -> np.ndarray:
        """Run distance at times ``t_us`` (inverse of :meth:`time_us`)."""
        return np.interp(np.asarray(t_us, dtype=np.float64), self.t_us, self.s)

    def recorded(self, s: np.ndarray) -> np.ndarray:
        """GPS-like recorded positions (Q, 2): the true position plus the run's position error."""
        xy, _ = self.pose(s)
        err = np.stack([np.interp(s, self.s, self.gps_error[:, 0]), np.interp(s, self.s, self.gps_error[:, 1])], axis=1)
        return xy + err


def make_trajectory(
    line_pts: np.ndarray,
    line_tan: np.ndarray,
    corners: np.ndarray,
    cfg: TrajectoryConfig,
    rng: np.random.Generator,
    t0_us: float,
) -> Trajectory:
    """Drive one full loop from a random start, in a lane offset to the left of the centreline.

    Args:
        line_pts, line_tan: (N, 2) dense centreline from :func:`centreline`.
        corners: (M, 2) route corners (for the speed profile).
        t0_us: time of the first sample.
    """
    n = line_pts.shape[0]
    start = int(rng.integers(n))
    idx = np.concatenate([np.arange(start, n), np.arange(0, start + 1)])
    c, t = line_pts[idx], line_tan[idx]
    left = np.stack([-t[:, 1], t[:, 0]], axis=1)
    seg = np.linalg.norm(np.diff(c, axis=0), axis=1)
    sc = np.concatenate([[0.0], np.cumsum(seg)])
    offset = (
        cfg.lane_offset_m
        + rng.uniform(-cfg.lane_offset_jitter_m, cfg.lane_offset_jitter_m)
        + cfg.wander_m * np.sin(2 * np.pi * sc / rng.uniform(150.0, 300.0) + rng.uniform(0, 2 * np.pi))
    )
    xy = c + offset[:, None] * left
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))])
    heading = np.unwrap(np.arctan2(t[:, 1], t[:, 0]))
    d_corner = (
        np.min(np.linalg.norm(c[:, None, :] - corners[None, :, :], axis=2), axis=1)
        if corners.size
        else np.full(len(c), np.inf)
    )
    v0 = rng.uniform(*cfg.speed_mps)
    v = v0 * (1.0 - cfg.corner_slowdown * np.exp(-0.5 * (d_corner / 12.0) ** 2))
    dt = np.diff(s) / (0.5 * (v[1:] + v[:-1]))
    t_us = t0_us + 1e6 * np.concatenate([[0.0], np.cumsum(dt)])
    knots = np.arange(0.0, s[-1] + 80.0, 40.0)
    smooth = np.stack([np.interp(s, knots, rng.normal(0.0, cfg.gps_noise_m, knots.size)) for _ in range(2)], axis=1)
    white = rng.normal(0.0, cfg.gps_white_m, (s.size, 2))
    return Trajectory(xy, heading, s, t_us, smooth + white)
