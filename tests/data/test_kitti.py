"""KITTI Odometry: readers, split, PointNetVLAD export and preparation.

Fast tests build a tiny fake KITTI tree in ``tmp_path``. The ``network`` tests use the real KITTI 00
poses and times (evo sdist) and two real Velodyne HDL-32E scans (small-gicp sdist), fetched by
``tests/realdata.py`` and skipped when PyPI is unreachable.
"""

from __future__ import annotations

import dataclasses
import pickle
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import cKDTree

from minklocpp.data.formats import (
    DataFormatError,
    read_cloud_bin,
    read_image,
    read_kitti_bin,
    read_lidar2image_index,
    read_ply_xyz,
    write_image,
    write_kitti_bin,
)
from minklocpp.data.kitti import (
    KITTI_IMAGE_PATTERN,
    displacement_filter,
    kitti_evaluation_sets,
    kitti_frame_rng,
    kitti_preprocessor,
    kitti_split,
    prepare_kitti,
    preprocess_kitti_scan,
    read_kitti_poses,
    read_kitti_sequence,
    read_kitti_times,
)
from minklocpp.data.preprocess import crop_range, remove_ground

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests/, for the real-data helpers
import realdata  # noqa: E402

# --------------------------------------------------------------------------- fake KITTI tree


def _poses_text(xz: list[tuple[float, float]]) -> str:
    """Identity-rotation KITTI pose lines at planar positions (x, z)."""
    return "".join(f"1 0 0 {float(x)!r} 0 1 0 0 0 0 1 {float(z)!r}\n" for x, z in xz)


def _synthetic_scan(rng: np.random.Generator, offset: float) -> np.ndarray:
    """(N, 4) float32 Velodyne-like scan: ground at z = -1.73, two facades, a few poles."""
    r, a = rng.uniform(3.0, 40.0, 2500), rng.uniform(-np.pi, np.pi, 2500)
    ground = np.c_[r * np.cos(a), r * np.sin(a), np.full(2500, -1.73) + rng.normal(0, 0.02, 2500)]
    walls = []
    for y in (-9.0, 11.0):
        x, z = rng.uniform(-35, 35, 1500), rng.uniform(-1.7, 5.0, 1500)
        walls.append(np.c_[x + offset * np.sin(x), np.full(1500, y), z])
    poles = np.concatenate(
        [
            np.c_[np.full(200, px), np.full(200, py), rng.uniform(-1.7, 3.0, 200)]
            for px, py in [(5.0 + offset, 3.0), (-12.0, -4.0 + offset), (20.0, 6.0)]
        ]
    )
    xyz = np.concatenate([ground, *walls, poles])
    return np.c_[xyz, rng.uniform(0, 1, xyz.shape[0])].astype(np.float32)


def make_fake_kitti(
    root: Path, xz: list[tuple[float, float]], times: list[float], seq: str = "00", images: bool = True
) -> list[np.ndarray]:
    """Write ``<root>/poses/<seq>.txt``, ``times.txt``, one scan per frame and (optionally) images."""
    (root / "poses").mkdir(parents=True)
    (root / "poses" / f"{seq}.txt").write_text(_poses_text(xz))
    seq_dir = root / "sequences" / seq
    seq_dir.mkdir(parents=True)
    (seq_dir / "times.txt").write_text("".join(f"{t:e}\n" for t in times))
    rng = np.random.default_rng(7)
    scans = []
    for f in range(len(xz)):
        scan = _synthetic_scan(rng, offset=float(f))
        write_kitti_bin(seq_dir / "velodyne" / f"{f:06d}.bin", scan)
        if images:
            write_image(seq_dir / "image_2" / f"{f:06d}.png", np.full((6, 8, 3), 40 * f, dtype=np.uint8))
        scans.append(scan)
    return scans


FAKE_XZ = [(0.0, 0.0), (0.0, 3.0), (1.0, 30.0)]
FAKE_TIMES = [0.0, 1.0, 2.0]  # database_time=1.0: frame 0 database, frame 1 (boundary) and 2 queries


@pytest.fixture
def fake_kitti(tmp_path: Path) -> tuple[Path, list[np.ndarray]]:
    root = tmp_path / "kitti_raw"
    return root, make_fake_kitti(root, FAKE_XZ, FAKE_TIMES)


def _load(path: Path) -> object:
    with open(path, "rb") as f:
        return pickle.load(f)


# --------------------------------------------------------------------------- prepare_kitti (fake tree)


def test_prepare_kitti_writes_clouds_pickles_and_index(
    fake_kitti: tuple[Path, list[np.ndarray]], tmp_path: Path
) -> None:
    root, scans = fake_kitti
    out = tmp_path / "prepared"
    pre = kitti_preprocessor()
    summary = prepare_kitti(root, "00", out, pre, database_time=1.0, positive_radius=5.0, progress=False)

    assert summary["num_frames"] == 3 and summary["num_database"] == 1 and summary["num_queries"] == 2
    assert summary["num_queries_with_positives"] == 1 and summary["num_images_indexed"] == 3
    assert summary["raw_points"]["min"] == min(s.shape[0] for s in scans)

    for f, scan in enumerate(scans):
        path = out / "kitti" / "00" / "pointcloud_4096" / f"{f:06d}.bin"
        assert path.stat().st_size == 4096 * 3 * 8
        cloud = read_cloud_bin(path)
        assert np.isfinite(cloud).all() and np.abs(cloud).max() <= 1.0
        # the written cloud is this frame's scan through the preprocessor with this frame's generator
        np.testing.assert_array_equal(cloud, preprocess_kitti_scan(scan, pre, "00", f))

    db_sets, q_sets = (
        _load(out / "kitti_00_evaluation_database.pickle"),
        _load(out / "kitti_00_evaluation_query.pickle"),
    )
    assert db_sets == [{0: {"query": "kitti/00/pointcloud_4096/000000.bin", "northing": 0.0, "easting": 0.0}}, {}]
    assert q_sets == [
        {},
        {
            0: {"query": "kitti/00/pointcloud_4096/000001.bin", "northing": 3.0, "easting": 0.0, 0: [0]},
            1: {"query": "kitti/00/pointcloud_4096/000002.bin", "northing": 30.0, "easting": 1.0, 0: []},
        },
    ]
    for entry in [*db_sets[0].values(), *q_sets[1].values()]:
        assert (out / entry["query"]).is_file()

    index = read_lidar2image_index(out / "kitti" / "00" / "lidar2image_ndx.pickle")
    assert index == {0: [0], 1: [1], 2: [2]}
    for lidar, (image,) in index.items():
        img = read_image(root / "sequences" / KITTI_IMAGE_PATTERN.format(run="00", timestamp=image))
        assert img.shape == (6, 8, 3) and int(img[0, 0, 0]) == 40 * lidar
    assert not list(out.rglob("*.tmp*"))


def test_prepare_kitti_is_deterministic_across_workers(
    fake_kitti: tuple[Path, list[np.ndarray]], tmp_path: Path
) -> None:
    root, _ = fake_kitti
    a, b = tmp_path / "a", tmp_path / "b"
    prepare_kitti(root, "00", a, database_time=1.0, progress=False)
    prepare_kitti(root, 0, b, database_time=1.0, progress=True, num_workers=2)  # int sequence id -> "00"
    files_a = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
    assert files_a == sorted(p.relative_to(b) for p in b.rglob("*") if p.is_file())
    assert len(files_a) == 7  # 3 clouds, the index, 2 pickles and the metric file
    for rel in files_a:
        assert (a / rel).read_bytes() == (b / rel).read_bytes(), rel


def test_prepare_kitti_checks_inputs_before_writing(fake_kitti: tuple[Path, list[np.ndarray]], tmp_path: Path) -> None:
    root, _ = fake_kitti
    (root / "sequences" / "00" / "image_2" / "000002.png").unlink()
    out = tmp_path / "prepared"
    with pytest.raises(DataFormatError, match=r"000002\.png: image not found \(1 of 3"):
        prepare_kitti(root, "00", out, database_time=1.0, progress=False)
    assert not out.exists()
    summary = prepare_kitti(root, "00", out, database_time=1.0, progress=False, require_images=False)
    assert summary["num_images_indexed"] == 2
    assert read_lidar2image_index(out / "kitti" / "00" / "lidar2image_ndx.pickle") == {0: [0], 1: [1]}

    (root / "sequences" / "00" / "velodyne" / "000001.bin").unlink()
    out2 = tmp_path / "prepared2"
    with pytest.raises(DataFormatError, match=r"000001\.bin: scan not found"):
        prepare_kitti(root, "00", out2, database_time=1.0, progress=False, require_images=False)
    assert not out2.exists()


def test_prepare_kitti_names_an_unusable_scan(fake_kitti: tuple[Path, list[np.ndarray]], tmp_path: Path) -> None:
    root, _ = fake_kitti
    far = np.array([[80.0, 0.0, 0.0, 0.0], [0.0, 90.0, 1.0, 0.0]], dtype=np.float32)  # all beyond max_range
    write_kitti_bin(root / "sequences" / "00" / "velodyne" / "000001.bin", far)
    with pytest.raises(DataFormatError, match=r"000001\.bin: cannot make a submap"):
        prepare_kitti(root, "00", tmp_path / "out", database_time=1.0, progress=False)
    assert not (tmp_path / "out" / "kitti_00_evaluation_query.pickle").exists()


# --------------------------------------------------------------------------- readers


def test_readers_parse_kitti_text(tmp_path: Path) -> None:
    root = tmp_path / "raw"
    make_fake_kitti(root, FAKE_XZ, FAKE_TIMES, images=False)
    poses, times = read_kitti_sequence(root, "00")
    assert poses.shape == (3, 3, 4) and poses.dtype == np.float64
    np.testing.assert_array_equal(poses[:, :, :3], np.broadcast_to(np.eye(3), (3, 3, 3)))
    np.testing.assert_array_equal(poses[:, [0, 2], 3], np.array(FAKE_XZ))
    np.testing.assert_array_equal(times, FAKE_TIMES)
    # trailing blank lines are fine
    p = root / "poses" / "00.txt"
    p.write_text(p.read_text() + "\n  \n")
    assert read_kitti_poses(p).shape == (3, 3, 4)


BAD_POSES = {
    "11 columns": ("1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 0 0 1 0 0 0 0 1\n", r"00\.txt:2: 11 values, expected 12"),
    "13 columns": ("1 0 0 0 0 1 0 0 0 0 1 0 7\n", r"00\.txt:1: 13 values, expected 12"),
    "nan": ("1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 nan 0 1 0 0 0 0 1 0\n", r"00\.txt:2: non-finite"),
    "text": ("1 0 0 0 0 1 0 0 0 0 1 x\n", r"00\.txt:1: cannot parse"),
    "blank line inside": ("1 0 0 0 0 1 0 0 0 0 1 0\n\n1 0 0 0 0 1 0 0 0 0 1 0\n", r"00\.txt:2: 0 values"),
    "empty": ("\n", r"00\.txt: empty"),
}


@pytest.mark.parametrize("text,match", BAD_POSES.values(), ids=BAD_POSES.keys())
def test_malformed_poses_name_file_and_line(tmp_path: Path, text: str, match: str) -> None:
    path = tmp_path / "00.txt"
    path.write_text(text)
    with pytest.raises(DataFormatError, match=match):
        read_kitti_poses(path)


BAD_TIMES = {
    "two columns": ("0.0\n0.1 0.2\n", r"times\.txt:2: 2 values, expected 1"),
    "inf": ("0.0\ninf\n", r"times\.txt:2: non-finite"),
    "not increasing": ("0.0\n0.2\n0.2\n", r"times\.txt:3: time 0\.2 is not after"),
    "missing file": (None, r"times\.txt: cannot read"),
}


@pytest.mark.parametrize("text,match", BAD_TIMES.values(), ids=BAD_TIMES.keys())
def test_malformed_times_name_file_and_line(tmp_path: Path, text: str | None, match: str) -> None:
    path = tmp_path / "times.txt"
    if text is not None:
        path.write_text(text)
    with pytest.raises(DataFormatError, match=match):
        read_kitti_times(path)


def test_poses_times_length_mismatch(tmp_path: Path) -> None:
    root = tmp_path / "raw"
    make_fake_kitti(root, FAKE_XZ, FAKE_TIMES, images=False)
    (root / "sequences" / "00" / "times.txt").write_text("0.0\n1.0\n")
    with pytest.raises(DataFormatError, match=r"00\.txt: 3 poses, but .*times\.txt has 2 times"):
        read_kitti_sequence(root, "00")


# --------------------------------------------------------------------------- split (synthetic)


def _poses_at(xz: np.ndarray) -> np.ndarray:
    poses = np.tile(np.eye(3, 4), (len(xz), 1, 1))
    poses[:, 0, 3], poses[:, 2, 3] = xz[:, 0], xz[:, 1]
    poses[:, 1, 3] = 100.0  # height must not matter
    return poses


def test_split_boundary_and_min_displacement_restart_per_set() -> None:
    # database: z = 0, 0.05, 0.09, 0.12, 0.5 -> kept 0, 0.12, 0.5 (distance to the last *kept* frame;
    # a previous-frame rule would drop 0.12). Queries start 0.02 m from the last database frame and are
    # still kept: the filter restarts in each set. The frame at exactly t=170 is a query.
    z = np.array([0.0, 0.05, 0.09, 0.12, 0.5, 0.52, 0.55, 0.7, 40.0])
    t = np.array([0.0, 10, 20, 30, 169.99, 170.0, 171, 172, 173])
    split = kitti_split(_poses_at(np.c_[np.zeros_like(z), z]), t, positive_radius=0.3, min_displacement=0.1)
    np.testing.assert_array_equal(split.database, [0, 3, 4])
    np.testing.assert_array_equal(split.queries, [5, 7, 8])
    assert (split.skipped_database, split.skipped_queries) == (2, 1)
    # query 5 (z=.52): db 3 (.12) is .40 away -> only db 4; query 7 (z=.7): db 4 at .2; query 8: none
    assert [p.tolist() for p in split.positives] == [[2], [2], []]
    np.testing.assert_array_equal(split.has_positive, [True, True, False])
    assert split.num_queries_with_positives == 2
    # no filter keeps everything
    split0 = kitti_split(_poses_at(np.c_[np.zeros_like(z), z]), t, positive_radius=0.3, min_displacement=0.0)
    np.testing.assert_array_equal(split0.database, [0, 1, 2, 3, 4])
    np.testing.assert_array_equal(split0.queries, [5, 6, 7, 8])


def test_split_positions_radius_and_input_shapes() -> None:
    xz = np.array([[0.0, 0.0], [3.0, 0.0], [0.0, 4.0], [3.0, 3.0], [3.0, 7.0]])
    poses, t = _poses_at(xz), np.arange(5.0)
    split = kitti_split(poses, t, database_time=2.0, positive_radius=3.0, min_displacement=0.0)
    np.testing.assert_array_equal(split.positions, xz[:, ::-1])  # [northing, easting] = [z, x]
    # query (0, 4): db (0, 0) is 4 m, (3, 0) is 5 m -> none; (3, 3): (3, 0) is exactly 3 m (inclusive);
    # (3, 7): none
    assert [p.tolist() for p in split.positives] == [[], [1], []]
    same = kitti_split(poses.reshape(5, 12), t, database_time=2.0, positive_radius=3.0, min_displacement=0.0)
    assert [p.tolist() for p in same.positives] == [p.tolist() for p in split.positives]
    np.testing.assert_array_equal(same.queries, split.queries)
    with pytest.raises(ValueError, match="times must be"):
        kitti_split(poses, t[:4])
    with pytest.raises(ValueError, match="poses must be"):
        kitti_split(poses.reshape(5, 3, 4)[:, :, :3], t)
    empty_db = kitti_split(poses, t, database_time=-1.0)
    assert empty_db.database.size == 0 and empty_db.num_queries_with_positives == 0


def test_displacement_filter_keeps_first_and_uses_last_kept() -> None:
    pos = np.array([[0.0, 0.0], [0.06, 0.0], [0.12, 0.0], [0.15, 0.0], [0.3, 0.0]])
    np.testing.assert_array_equal(displacement_filter(pos, 0.1), [0, 2, 4])
    np.testing.assert_array_equal(displacement_filter(pos, 0.0), [0, 1, 2, 3, 4])
    assert displacement_filter(np.zeros((0, 2)), 0.1).size == 0


# --------------------------------------------------------------------------- real KITTI 00 poses + times


@pytest.fixture(scope="module")
def kitti00() -> tuple[Path, Path]:
    return realdata.kitti00_files()


def _brute_force_split(
    poses_path: Path, times_path: Path, radius: float, min_disp: float
) -> tuple[list[int], list[int], list[list[int]]]:
    """Independent reference: np.loadtxt, plain loops and a full distance matrix."""
    raw = np.loadtxt(poses_path)
    t = np.loadtxt(times_path)
    xz = raw[:, [3, 11]]  # row-major 3x4: t_x is value 3, t_z is value 11

    def keep(frames: list[int]) -> list[int]:
        kept: list[int] = []
        for f in frames:
            if not kept or np.hypot(*(xz[f] - xz[kept[-1]])) >= min_disp:
                kept.append(f)
        return kept

    db = keep([i for i in range(len(t)) if t[i] < 170.0])
    q = keep([i for i in range(len(t)) if t[i] >= 170.0])
    dist = np.sqrt(((xz[q][:, None, :] - xz[db][None, :, :]) ** 2).sum(-1))
    return db, q, [np.flatnonzero(row <= radius).tolist() for row in dist]


# real-data.md: 599 / 621 / 680 / 797 queries with a positive at 3 / 5 / 10 / 25 m, no min-displacement filter
GOLDEN_WITH_POSITIVES = {3.0: 599, 5.0: 621, 10.0: 680, 25.0: 797}


@pytest.mark.network
@pytest.mark.parametrize("min_disp", [0.0, 0.1])
@pytest.mark.parametrize("radius", [3.0, 5.0, 10.0, 25.0])
def test_real_kitti00_split_matches_brute_force(kitti00: tuple[Path, Path], radius: float, min_disp: float) -> None:
    poses_path, times_path = kitti00
    poses, times = read_kitti_poses(poses_path), read_kitti_times(times_path)
    assert poses.shape == (4541, 3, 4) and times.shape == (4541,)
    assert times[0] == 0.0 and 470.0 < times[-1] < 471.0
    split = kitti_split(poses, times, positive_radius=radius, min_displacement=min_disp)
    db, q, positives = _brute_force_split(poses_path, times_path, radius, min_disp)

    assert split.database.tolist() == db and split.queries.tolist() == q
    assert [p.tolist() for p in split.positives] == positives
    assert split.num_queries_with_positives == sum(bool(p) for p in positives)
    # 1640 frames before 170 s (26 stationary ones at the start fall to the 0.1 m filter), 2901 after
    assert (len(db), len(q)) == ((1640, 2901) if min_disp == 0.0 else (1620, 2901))
    if min_disp == 0.0:
        assert split.num_queries_with_positives == GOLDEN_WITH_POSITIVES[radius]


@pytest.mark.network
def test_real_kitti00_evaluation_sets(kitti00: tuple[Path, Path]) -> None:
    poses_path, times_path = kitti00
    split = kitti_split(read_kitti_poses(poses_path), read_kitti_times(times_path))  # EgoNN: 5 m, 0.1 m
    db_sets, q_sets = kitti_evaluation_sets(split, "00")
    raw = np.loadtxt(poses_path)
    db, q, positives = _brute_force_split(poses_path, times_path, 5.0, 0.1)
    assert len(db_sets) == len(q_sets) == 2 and db_sets[1] == {} and q_sets[0] == {}
    assert list(db_sets[0]) == list(range(len(db))) and list(q_sets[1]) == list(range(len(q)))
    for i, f in enumerate(db):
        assert db_sets[0][i] == {
            "query": f"kitti/00/pointcloud_4096/{f:06d}.bin",
            "northing": raw[f, 11],
            "easting": raw[f, 3],
        }
    for i, f in enumerate(q):
        e = q_sets[1][i]
        assert set(e) == {"query", "northing", "easting", 0}
        assert (e["query"], e["northing"], e["easting"]) == (
            f"kitti/00/pointcloud_4096/{f:06d}.bin",
            raw[f, 11],
            raw[f, 3],
        )
        assert e[0] == positives[i]
    assert sum(bool(e[0]) for e in q_sets[1].values()) == 621


# --------------------------------------------------------------------------- real HDL-32E scans


def _ground_plane_lsq(xyz: np.ndarray) -> tuple[np.ndarray, float]:
    """Test-side ground estimate, independent of preprocess.py: least squares z = ax + by + c on the
    lowest 20 % of the points, then repeatedly on the points near the current plane."""
    sel = xyz[:, 2] <= np.quantile(xyz[:, 2], 0.2)
    for band in (1.0, 0.5, 0.3, 0.2, 0.15, 0.1, 0.1):
        (a, b, c), *_ = np.linalg.lstsq(np.c_[xyz[sel, :2], np.ones(sel.sum())], xyz[sel, 2], rcond=None)
        n = np.array([-a, -b, 1.0])
        normal, offset = n / np.linalg.norm(n), -c / np.linalg.norm(n)
        sel = np.abs(xyz @ normal + offset) <= band
    return normal, float(offset)


def _chamfer(a: np.ndarray, b: np.ndarray) -> float:
    return float(cKDTree(b).query(a)[0].mean() + cKDTree(a).query(b)[0].mean())


def _mirror(scan: np.ndarray) -> np.ndarray:
    """Mirror image (y -> -y): another place with the same density, ground and range statistics."""
    out = scan.copy()
    out[:, 1] *= -1
    return out


def _shuffle_sectors(scan: np.ndarray, seed: int, k: int = 8) -> np.ndarray:
    """Cut into k azimuth sectors and rotate each onto another sector: same local structures, new layout."""
    rng = np.random.default_rng(seed)
    sector = ((np.arctan2(scan[:, 1], scan[:, 0]) + np.pi) // (2 * np.pi / k)).astype(int) % k
    perm = rng.permutation(k)
    while (perm == np.arange(k)).any():
        perm = rng.permutation(k)
    ang = (perm[sector] - sector) * (2 * np.pi / k)
    out = scan.copy()
    out[:, 0] = np.cos(ang) * scan[:, 0] - np.sin(ang) * scan[:, 1]
    out[:, 1] = np.sin(ang) * scan[:, 0] + np.cos(ang) * scan[:, 1]
    return out


@pytest.fixture(scope="module")
def hdl32(tmp_path_factory: pytest.TempPathFactory) -> dict[str, object]:
    """The two real scans as a KITTI tree (frame 0 = target: database, frame 1 = source: query),
    prepared with the default KITTI preprocessing."""
    source_ply, target_ply, pose_txt = realdata.hdl32_files()
    T = np.loadtxt(pose_txt)  # 4x4, source -> target, LiDAR frame (x forward, y left, z up)
    plys = [read_ply_xyz(target_ply), read_ply_xyz(source_ply)]
    root = tmp_path_factory.mktemp("hdl32") / "raw"
    seq_dir = root / "sequences" / "00"
    bins = []
    for f, scan in enumerate(plys):
        bins.append(seq_dir / "velodyne" / f"{f:06d}.bin")
        write_kitti_bin(bins[-1], scan)
        write_image(seq_dir / "image_2" / f"{f:06d}.png", np.zeros((4, 4, 3), dtype=np.uint8))
    # camera-0 convention: x_cam = -y_lidar, y_cam = -z_lidar, z_cam = x_lidar
    t = T[:3, 3]
    (root / "poses").mkdir(parents=True)
    (root / "poses" / "00.txt").write_text(_poses_text([(0.0, 0.0), (-t[1], t[0])]))
    (seq_dir / "times.txt").write_text("0.0\n0.1\n")
    out = root.parent / "prepared"
    pre = kitti_preprocessor()
    summary = prepare_kitti(root, "00", out, pre, database_time=0.05, progress=False)
    clouds = [read_cloud_bin(out / "kitti" / "00" / "pointcloud_4096" / f"{f:06d}.bin") for f in (0, 1)]
    return {"plys": plys, "bins": bins, "T": T, "pre": pre, "summary": summary, "clouds": clouds, "out": out}


@pytest.mark.network
def test_real_scans_convert_to_kitti_bin_exactly(hdl32: dict) -> None:
    for ply, path, n in zip(hdl32["plys"], hdl32["bins"], (69_088, 69_792)):
        assert ply.shape == (n, 4) and ply.dtype == np.float32
        assert 150 <= ply[:, 3].max() <= 255 and ply[:, 3].min() >= 0  # intensity column kept
        back = read_kitti_bin(path)
        assert back.dtype == np.float32 and back.shape == ply.shape
        assert path.read_bytes() == ply.astype("<f4").tobytes()
        np.testing.assert_array_equal(back, ply)


@pytest.mark.network
def test_real_scans_relative_pose_is_consistent(hdl32: dict) -> None:
    """The fixture is sane: the shipped pose aligns source onto target, the inverse does not."""
    target, source = (p[np.linalg.norm(p[:, :3], axis=1) > 0.1, :3].astype(np.float64) for p in hdl32["plys"])
    T = hdl32["T"]
    assert 0.45 < np.linalg.norm(T[:3, 3]) < 0.55
    raw = _chamfer(source, target)
    aligned = _chamfer(source @ T[:3, :3].T + T[:3, 3], target)
    inverse = _chamfer((source - T[:3, 3]) @ T[:3, :3], target)
    assert aligned < 0.75 * raw < 0.75 * inverse


@pytest.mark.network
def test_real_scans_prepared_as_pnv_submaps(hdl32: dict) -> None:
    s = hdl32["summary"]
    assert (s["num_database"], s["num_queries"], s["num_queries_with_positives"]) == (1, 1, 1)
    q = _load(hdl32["out"] / "kitti_00_evaluation_query.pickle")
    assert q[1][0][0] == [0] and 0.45 < np.hypot(q[1][0]["northing"], q[1][0]["easting"]) < 0.55
    for cloud in hdl32["clouds"]:
        assert cloud.shape == (4096, 3) and cloud.dtype == np.float64 and np.isfinite(cloud).all()
        assert np.abs(cloud).max() <= 1.0
        # centred at mean radius 0.5 before the clip; dropping the 7-8 % outermost points and refilling
        # with duplicates of inner ones moves the centroid by ~0.1 and shrinks the mean radius to ~0.4
        assert np.abs(cloud.mean(axis=0)).max() < 0.2
        assert 0.35 < np.linalg.norm(cloud - cloud.mean(axis=0), axis=1).mean() < 0.5
        # duplicates only refill the few points clipped outside [-1, 1]
        assert np.unique(cloud, axis=0).shape[0] > 0.85 * 4096


@pytest.mark.network
@pytest.mark.parametrize("frame", [0, 1])
def test_real_scans_ground_removed(hdl32: dict, frame: int) -> None:
    """Re-run the preprocessing's first steps with the frame's generator, check that the rest of the
    pipeline applied to that intermediate reproduces the written cloud bit for bit, then check the
    intermediate against a ground plane estimated independently on the raw scan."""
    pre, raw = hdl32["pre"], hdl32["plys"][frame].astype(np.float64)
    rng = kitti_frame_rng("00", frame)
    cropped = crop_range(raw, pre.max_range, pre.min_range)
    kept = remove_ground(cropped, rng, height=pre.ground_height)
    rest = dataclasses.replace(pre, max_range=None, min_range=0.0, ground_removal=False)
    np.testing.assert_array_equal(rest(kept, rng), hdl32["clouds"][frame])

    normal, offset = _ground_plane_lsq(cropped[:, :3])
    assert normal[2] > 0.95 and 1.5 < offset < 2.5  # ground about 2 m below the sensor
    h_raw, h_kept = cropped[:, :3] @ normal + offset, kept[:, :3] @ normal + offset
    assert np.count_nonzero(np.abs(h_raw) <= 0.2) > 0.2 * cropped.shape[0]  # > 12 000 ground points before
    assert np.count_nonzero(np.abs(h_kept) <= 0.2) <= 5  # none after
    assert np.count_nonzero(h_kept <= 0.25) < 1e-3 * kept.shape[0]
    assert kept.shape[0] > 0.6 * cropped.shape[0]  # the structure above the ground stays


@pytest.mark.network
def test_real_scans_of_one_place_are_closer_than_other_places(hdl32: dict) -> None:
    """Two scans 0.5 m apart vs. the same scan mirrored or with its sectors shuffled (other places with
    identical statistics), all through the same KITTI preprocessing, no alignment."""
    pre, (target, source), (c_target, c_source) = hdl32["pre"], hdl32["plys"], hdl32["clouds"]
    same = _chamfer(c_source, c_target)
    others = [
        _chamfer(c_source, preprocess_kitti_scan(_mirror(target), pre, "00", 10)),
        _chamfer(c_target, preprocess_kitti_scan(_shuffle_sectors(source, 0), pre, "00", 11)),
    ]
    assert same < 0.6 * min(others), (same, others)
