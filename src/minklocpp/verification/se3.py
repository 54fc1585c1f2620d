"""Rigid transforms as (4, 4) float64 matrices: planar poses, composition, inversion and pose errors.

A transform ``T_a_b`` maps points of frame ``b`` into frame ``a`` (``p_a = T_a_b @ p_b``), so poses compose as
``T_world_query = T_world_candidate @ T_candidate_query``. World frames are x east, y north, z up; a heading is
the yaw in radians, counter-clockwise from east (the generator's and :mod:`minklocpp.data.conditions`' convention).
"""

from __future__ import annotations

import math

import numpy as np


def yaw_rotation(yaw: float) -> np.ndarray:
    """(3, 3) rotation about +z by ``yaw`` radians."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def se3(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    """(4, 4) transform from a (3, 3) rotation and a (3,) translation."""
    T = np.eye(4)
    T[:3, :3] = rotation
    T[:3, 3] = np.asarray(translation, dtype=np.float64).reshape(3)
    return T


def planar_pose(x: float, y: float, yaw: float, z: float = 0.0) -> np.ndarray:
    """(4, 4) pose at (x, y, z) with heading ``yaw`` (radians about +z)."""
    return se3(yaw_rotation(yaw), np.array([x, y, z], dtype=np.float64))


def world_pose(northing: float, easting: float, heading: float) -> np.ndarray:
    """(4, 4) pose of a submap in the map frame (x east, y north, z up) from its position and heading."""
    return planar_pose(float(easting), float(northing), float(heading))


def invert(T: np.ndarray) -> np.ndarray:
    """Inverse of a rigid (4, 4) transform (no general matrix inverse: R^T, -R^T t)."""
    R, t = T[:3, :3], T[:3, 3]
    return se3(R.T, -R.T @ t)


def compose(*transforms: np.ndarray) -> np.ndarray:
    """Product of (4, 4) transforms, left to right (``compose(T_a_b, T_b_c) = T_a_c``)."""
    out = np.eye(4)
    for T in transforms:
        out = out @ T
    return out


def transform_points(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(N, 3) points of frame b -> frame a under ``T_a_b``."""
    return np.asarray(points, dtype=np.float64) @ T[:3, :3].T + T[:3, 3]


def rotation_angle_deg(R: np.ndarray) -> float:
    """The angle of a (3, 3) rotation, degrees in [0, 180]."""
    c = (float(np.trace(R)) - 1.0) / 2.0
    return math.degrees(math.acos(min(1.0, max(-1.0, c))))


def yaw_of(T: np.ndarray) -> float:
    """The heading (radians, (-pi, pi]) of a transform's rotation: the direction its x axis points in the xy plane."""
    return math.atan2(float(T[1, 0]), float(T[0, 0]))


def pose_error(T_est: np.ndarray, T_true: np.ndarray) -> tuple[float, float]:
    """(translation error m, rotation error degrees) between two poses of one frame."""
    d = invert(T_true) @ T_est
    return float(np.linalg.norm(T_est[:3, 3] - T_true[:3, 3])), rotation_angle_deg(d[:3, :3])


def is_rigid(T: np.ndarray, tol: float = 1e-6) -> bool:
    """Whether ``T`` is a finite (4, 4) rigid transform (orthonormal rotation, det +1, last row 0 0 0 1)."""
    T = np.asarray(T)
    if T.shape != (4, 4) or not np.isfinite(T).all():
        return False
    R = T[:3, :3]
    return (
        np.allclose(R.T @ R, np.eye(3), atol=tol)
        and abs(np.linalg.det(R) - 1.0) < tol
        and np.allclose(T[3], [0.0, 0.0, 0.0, 1.0], atol=tol)
    )
