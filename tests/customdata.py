"""A ``data=custom`` dataset for the tests: synthetic scans placed along the real KITTI-00 trajectory.

The world is fixed boxes and poles beside the real path (camera-0 frame of KITTI: x right, y down,
z forward) and a ground plane under the sensor; each scan is the world points within ``scan_range`` of
the sensor, in the Velodyne frame (x forward, y left, z up), written as KITTI-style float32 ``.bin``
files numbered by pose row, with ``poses.txt`` / ``times.txt`` in the KITTI format and, optionally,
an image per scan whose colour depends on the place.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from minklocpp.data.formats import write_image

# velodyne (x fwd, y left, z up) -> camera 0 (x right, y down, z fwd): the rotation of KITTI's Tr
VELO_TO_CAM = np.array([[0.0, -1.0, 0.0, 0.0], [0.0, 0.0, -1.0, 0.0], [1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]])


def read_kitti_rows(path: Path) -> np.ndarray:
    return np.loadtxt(path).reshape(-1, 3, 4)


def write_custom_kitti_run(
    run_dir: Path,
    poses_path: Path,
    times_path: Path,
    every: int = 5,
    limit: int | None = None,
    scan_range: float = 35.0,
    seed: int = 0,
    images: bool = True,
) -> dict:
    """Write one run: ``scans/<frame:06d>.bin``, ``poses.txt``, ``times.txt`` and ``images/<frame:06d>.png``.

    Every ``every``-th frame of the real trajectory gets a scan (the pose file keeps every pose).
    """
    rng = np.random.default_rng(seed)
    poses = read_kitti_rows(poses_path)
    times = np.loadtxt(times_path)
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "poses.txt").write_text(poses_path.read_text())
    (run_dir / "times.txt").write_text(times_path.read_text())
    xz = poses[:, [0, 2], 3]
    # objects: one every ~6 m of path on either side, 2-9 m off the path, boxes of random size
    d = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(xz, axis=0), axis=1))]
    anchors = np.searchsorted(d, np.arange(0.0, d[-1], 6.0))
    pts = []
    for a in anchors:
        a = min(a, len(xz) - 2)
        tangent = xz[a + 1] - xz[a]
        tangent = tangent / max(np.linalg.norm(tangent), 1e-6)
        normal = np.array([-tangent[1], tangent[0]])
        for side in (-1.0, 1.0):
            centre = xz[a] + side * rng.uniform(4.0, 9.0) * normal + rng.uniform(-2, 2) * tangent
            size = rng.uniform(0.3, 3.0, 2)
            height = rng.uniform(1.0, 6.0)
            k = 50
            u = rng.uniform(-0.5, 0.5, (k, 2)) * size
            # surface points: on the walls of the box
            wall = rng.integers(0, 2, k)
            u[wall == 0, 0] = np.sign(u[wall == 0, 0]) * size[0] / 2
            u[wall == 1, 1] = np.sign(u[wall == 1, 1]) * size[1] / 2
            y = poses[a, 1, 3] + 1.73 - rng.uniform(0, height, k)  # y down: from the ground up to the top
            pts.append(np.c_[centre[0] + u[:, 0], y, centre[1] + u[:, 1]])
    world = np.concatenate(pts)
    tree = cKDTree(world[:, [0, 2]])
    frames = np.arange(0, len(poses), every)[:limit]
    (run_dir / "scans").mkdir(exist_ok=True)
    for f in frames:
        T = np.eye(4)
        T[:3, :] = poses[f]
        T_world_velo = T @ VELO_TO_CAM
        near = world[tree.query_ball_point(xz[f], r=scan_range)]
        ground = np.c_[rng.uniform(-scan_range, scan_range, (400, 2)), np.full(400, -1.73)]  # velodyne frame
        local = (np.linalg.inv(T_world_velo) @ np.c_[near, np.ones(len(near))].T).T[:, :3]
        scan = np.concatenate([local, ground]) + rng.normal(0, 0.02, (len(local) + 400, 3))
        np.c_[scan, rng.uniform(0, 1, len(scan))].astype("<f4").tofile(run_dir / "scans" / f"{f:06d}.bin")
        if images:
            colour = (np.abs(np.sin(xz[f] / 40.0 + np.array([0.0, 1.0]))) * 255).astype(np.uint8)
            img = np.zeros((24, 32, 3), dtype=np.uint8)
            img[..., 0], img[..., 1], img[..., 2] = colour[0], colour[1], 128
            write_image(run_dir / "images" / f"{f:06d}.png", img)
    return {"frames": frames, "poses": poses, "times": times}


def tree_digest(root: Path) -> dict[str, tuple[int, float]]:
    """Every file under ``root`` with its size and modification time (to show the sources are untouched)."""
    return {
        str(p.relative_to(root)): (p.stat().st_size, p.stat().st_mtime_ns)
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


def matrix_to_quaternion(R: np.ndarray) -> np.ndarray:
    """3x3 rotation -> [qx, qy, qz, qw] (Shepperd's method, for well-conditioned rotations)."""
    w = np.sqrt(max(0.0, 1.0 + R[0, 0] + R[1, 1] + R[2, 2])) / 2
    x = np.copysign(np.sqrt(max(0.0, 1.0 + R[0, 0] - R[1, 1] - R[2, 2])) / 2, R[2, 1] - R[1, 2])
    y = np.copysign(np.sqrt(max(0.0, 1.0 - R[0, 0] + R[1, 1] - R[2, 2])) / 2, R[0, 2] - R[2, 0])
    z = np.copysign(np.sqrt(max(0.0, 1.0 - R[0, 0] - R[1, 1] + R[2, 2])) / 2, R[1, 0] - R[0, 1])
    return np.array([x, y, z, w])


def write_two_runs(raw: Path, seed: int = 1, length: float = 90.0) -> None:
    """Two runs of one straight route (x east, 1 m per scan, 0.3 m apart sideways in time), CSV poses;
    run0's scans are binary .pcd, run1's .npy; a world of random points 0.5-3 m high, no ground."""
    from minklocpp.data.custom.readers import write_pcd

    rng = np.random.default_rng(seed)
    world = np.c_[rng.uniform(-5, length + 10, 3000), rng.uniform(-10, 10, 3000), rng.uniform(0.5, 3, 3000)]
    for r, (suffix, t0) in enumerate(((".pcd", 100), (".npy", 900))):
        run = raw / f"run{r}"
        (run / "scans").mkdir(parents=True)
        xs = np.arange(0, length, 1.0) + 0.3 * r
        (run / "poses.csv").write_text("timestamp,x,y\n" + "".join(f"{t0 + i},{x},0\n" for i, x in enumerate(xs)))
        for i, x in enumerate(xs):
            local = world[np.abs(world[:, 0] - x) < 15] - [x, 0, 0]
            pts = np.c_[local + rng.normal(0, 0.01, local.shape), np.zeros(len(local))].astype(np.float32)
            path = run / "scans" / f"{(t0 + i) * 1_000_000}{suffix}"
            if suffix == ".pcd":
                write_pcd(path, pts)
            else:
                np.save(path, pts)
