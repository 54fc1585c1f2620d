"""The metric files ``data=custom`` and ``data=kitti`` write when they prepare (``pointcloud_metric_20m.csv``
beside each run's submaps): the poses against hand-written ones, a normalised submap mapped back to metres against
the points it was made from, and verification on a tiny custom set finding the known relative pose of two submaps."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.spatial import cKDTree

from minklocpp.data.benchmark.base import CUSTOM_MANIFEST_FORMAT, MANIFEST
from minklocpp.data.benchmark.custom import CustomBenchmark
from minklocpp.data.benchmark.kitti import KittiBenchmark
from minklocpp.data.custom.readers import CsvPoses
from minklocpp.data.custom.submaps import CloudPipeline
from minklocpp.data.formats import read_cloud_bin, write_image, write_kitti_bin
from minklocpp.data.metric import METRIC_CSV, MetricFiles, read_metric_csv
from minklocpp.localization.verify import query_metric, verify_matches
from minklocpp.verification.se3 import pose_error, world_pose

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "verification"))
from clouds import street  # noqa: E402

# (t seconds, x east, y north, yaw degrees) of the sensor at each scan of the one run
POSES = [(0.0, 0.0, 0.0, 0.0), (1.0, 2.0, 0.5, 10.0), (2.0, 3.0, 1.0, 20.0), (3.0, 1.0, -1.0, -15.0)]


def sensor_pose(x: float, y: float, yaw_deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    return np.array([[c, -s, 0, x], [s, c, 0, y], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def write_run(raw: Path) -> dict[int, np.ndarray]:
    """One run of four scans of a street scene (x east, y north, z up), each the scene seen from its pose, in the
    sensor's frame (x forward, y left, z up); CSV poses with yaw in degrees. Returns stem -> scan (N, 3)."""
    rng = np.random.default_rng(4)
    scene = street(rng, n=40000)
    run = raw / "run0"
    (run / "scans").mkdir(parents=True)
    (run / "poses.csv").write_text("timestamp,x,y,yaw\n" + "".join(f"{t},{x},{y},{h}\n" for t, x, y, h in POSES))
    scans = {}
    for t, x, y, h in POSES:
        T = sensor_pose(x, y, h)
        pts = scene[rng.choice(len(scene), 6000, replace=False)] + rng.normal(0, 0.02, (6000, 3))
        local = (pts - T[:3, 3]) @ T[:3, :3]
        stem = int(t * 1_000_000)
        np.save(run / "scans" / f"{stem}.npy", local.astype(np.float32))
        scans[stem] = local.astype(np.float32).astype(np.float64)
    return scans


def custom(raw: Path, prep: Path, **pipeline) -> CustomBenchmark:
    pipe = CloudPipeline(**{"num_points": 4096, "min_range": 0.0, "ground_removal": False, **pipeline})
    return CustomBenchmark(
        root=str(raw),
        prepared_dir=str(prep),
        poses=CsvPoses(yaw_degrees=True),
        train_runs=[],
        test_regions=[],
        pipeline=pipe,
    )


@pytest.fixture(scope="module")
def prepared(tmp_path_factory) -> tuple[Path, Path, dict[int, np.ndarray], CustomBenchmark]:
    tmp = tmp_path_factory.mktemp("metric")
    scans = write_run(tmp / "raw")
    bench = custom(tmp / "raw", tmp / "prep")
    bench.prepare(progress=False)
    return tmp / "raw", tmp / "prep", scans, bench


def test_custom_metric_file_gives_the_hand_written_poses(prepared) -> None:
    _, prep, _, bench = prepared
    table = read_metric_csv(prep / "custom" / "run0" / METRIC_CSV)
    np.testing.assert_array_equal(table.timestamps, [int(t * 1_000_000) for t, *_ in POSES])
    np.testing.assert_allclose(table.easting, [x for _, x, _, _ in POSES], atol=1e-12)
    np.testing.assert_allclose(table.northing, [y for _, _, y, _ in POSES], atol=1e-12)
    np.testing.assert_allclose(np.degrees(table.heading), [h for *_, h in POSES], atol=1e-9)
    assert table.negated.all()
    manifest = json.loads((prep / MANIFEST).read_text())
    assert manifest["format"] == CUSTOM_MANIFEST_FORMAT == "custom-4"
    assert manifest["summary"]["metric"]["files"] == [f"custom/run0/{METRIC_CSV}"]
    assert manifest["summary"]["metric"]["max_tilt_deg"] < 1e-6


def test_normalised_submap_maps_back_to_the_metric_points(prepared, tmp_path) -> None:
    """Without a fixed count the pipeline keeps the scan's points: mapped back with the recorded transform they are
    the scan's points (those within [-1, 1], to 1e-9 m); with 4096 points (grid averages) they lie on the scan."""
    raw, prep, scans, _ = prepared
    whole = custom(raw, tmp_path / "whole", num_points=None)
    whole.prepare(progress=False)
    for root, exact in ((tmp_path / "whole", True), (prep, False)):
        rels = [f"custom/run0/submaps/{stem}.bin" for stem in scans]
        rows = MetricFiles(str(root)).rows(rels)
        for rel, row, scan in zip(rels, rows, scans.values()):
            metric = row.to_metric(read_cloud_bin(root / rel, None))
            d, _ = cKDTree(scan).query(metric)
            if exact:
                assert metric.shape[0] > 0.95 * scan.shape[0] and d.max() < 1e-9
            else:
                assert metric.shape == (4096, 3) and np.median(d) < 0.1


def test_custom_verification_finds_the_known_relative_pose(prepared) -> None:
    """A query submap of the prepared set registered onto a database one by their metric rows: the query's pose in
    the map is its hand-written pose (within 0.1 m and 0.5 degrees); their relative pose differs by 20 degrees."""
    _, prep, scans, _ = prepared
    stems = list(scans)
    q_rel, c_rel = f"custom/run0/submaps/{stems[2]}.bin", f"custom/run0/submaps/{stems[0]}.bin"
    q = query_metric(prep / q_rel)
    assert q is not None and not q.nominal
    got = verify_matches([SimpleNamespace(rel_path=c_rel, distance=0.1)], read_cloud_bin(prep / q_rel, None), q, prep)
    assert got.answer.verified, got.reasons
    t, x, y, h = POSES[2]
    err_m, err_deg = pose_error(got.answer.pose, world_pose(y, x, math.radians(h)))
    assert err_m < 0.1 and err_deg < 0.5, (err_m, err_deg)


def test_custom_prepared_without_metric_files_is_prepared_again(prepared) -> None:
    raw, prep, _, bench = prepared
    m = json.loads((prep / MANIFEST).read_text())
    (prep / MANIFEST).write_text(json.dumps({**m, "format": "custom-3"}))
    (prep / "custom" / "run0" / METRIC_CSV).unlink()
    assert bench.prepared_state() == ("old", [])
    summary = bench.prepare(progress=False)
    assert summary["reprepared_because"] == [
        f"{prep / MANIFEST}: written by an earlier version (format custom-3, no "
        f"metric files; this version writes {CUSTOM_MANIFEST_FORMAT})"
    ]
    assert (prep / "custom" / "run0" / METRIC_CSV).is_file() and bench.is_prepared(full=True)


# KITTI: camera-0 poses (x right, y down, z forward); the Velodyne 0.27 m behind the camera, 0.08 m below it
TR = np.array([[0.0, -1.0, 0.0, 0.0], [0.0, 0.0, -1.0, -0.08], [1.0, 0.0, 0.0, -0.27], [0.0, 0.0, 0.0, 1.0]])


def camera_pose(x: float, z: float, yaw_deg: float) -> np.ndarray:
    """Camera 0 at (x, 0, z) turned ``yaw_deg`` to the left (counter-clockwise seen from above, the map's up -y)."""
    a = math.radians(yaw_deg)
    # the camera's forward (z) axis points to heading 90 + yaw degrees in the (east = x, north = z) map
    R = np.array([[math.cos(a), 0.0, -math.sin(a)], [0.0, 1.0, 0.0], [math.sin(a), 0.0, math.cos(a)]])
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, [x, 0.0, z]
    return T


def kitti(tmp: Path, calib: bool) -> KittiBenchmark:
    root = tmp / "kitti"
    (root / "poses").mkdir(parents=True)
    cams = [camera_pose(0.0, 0.0, 0.0), camera_pose(1.0, 3.0, 30.0), camera_pose(-1.0, 4.0, -45.0)]
    rows = [" ".join(repr(float(v)) for v in T[:3].ravel()) for T in cams]
    (root / "poses" / "00.txt").write_text("".join(row + "\n" for row in rows))
    seq = root / "sequences" / "00"
    seq.mkdir(parents=True)
    (seq / "times.txt").write_text("0.0\n1.0\n2.0\n")
    if calib:
        tr = " ".join(repr(float(v)) for v in TR[:3].ravel())
        (seq / "calib.txt").write_text("P0: " + " ".join(["0.0"] * 12) + "\nTr: " + tr + "\n")
    rng = np.random.default_rng(3)
    for f in range(3):
        r, a = rng.uniform(3, 40, 3000), rng.uniform(-np.pi, np.pi, 3000)
        scan = np.c_[r * np.cos(a), r * np.sin(a), rng.uniform(-1.7, 3, 3000), rng.uniform(0, 1, 3000)]
        scan = scan.astype(np.float32)
        write_kitti_bin(seq / "velodyne" / f"{f:06d}.bin", scan)
        write_image(seq / "image_2" / f"{f:06d}.png", np.zeros((6, 8, 3), dtype=np.uint8))
    return KittiBenchmark(
        root=str(root),
        prepared_dir=str(tmp / "prep"),
        sequence="00",
        database_time=1.0,
        positive_radius=5.0,
        min_displacement=0.0,
        num_points=1024,
        min_range=0.0,
        max_range=80.0,
        num_workers=0,
        ground_removal=False,
    )


@pytest.mark.parametrize("calib", [True, False])
def test_kitti_metric_file_gives_the_lidar_poses(tmp_path, calib, caplog) -> None:
    """With calib.txt: the Velodyne's pose (camera pose @ Tr), heading along its x axis; without: the camera's
    position and the heading of its optical axis, said in the log and the manifest. The clouds map back to the
    scans' points."""
    bench = kitti(tmp_path, calib)
    with caplog.at_level("WARNING"):
        summary = bench.prepare(progress=False)
    table = read_metric_csv(tmp_path / "prep" / "kitti" / "00" / METRIC_CSV)
    np.testing.assert_array_equal(table.timestamps, [0, 1, 2])
    # hand-written: camera at (x, z) turned yaw to the left; the Velodyne 0.27 m behind it along its heading
    want = [(0.0, 0.0, 0.0), (1.0, 3.0, 30.0), (-1.0, 4.0, -45.0)]
    back = 0.27 if calib else 0.0
    heading = np.radians([90.0 + y for *_, y in want])
    np.testing.assert_allclose(table.easting, [x for x, _, _ in want] - back * np.cos(heading), atol=1e-9)
    np.testing.assert_allclose(table.northing, [z for _, z, _ in want] - back * np.sin(heading), atol=1e-9)
    np.testing.assert_allclose(np.degrees(table.heading), [90.0 + y for *_, y in want], atol=1e-9)
    frame = summary["metric"]["frame"]
    assert ("velodyne" in frame) if calib else ("camera 0" in frame and "no calib.txt" in frame)
    assert calib or any("calib.txt" in r.getMessage() for r in caplog.records)
    rel = "kitti/00/pointcloud_1024/000001.bin"
    (row,) = MetricFiles(str(tmp_path / "prep")).rows([rel])
    scan = np.fromfile(tmp_path / "kitti" / "sequences" / "00" / "velodyne" / "000001.bin", "<f4").reshape(-1, 4)
    d, _ = cKDTree(scan[:, :3].astype(np.float64)).query(row.to_metric(read_cloud_bin(tmp_path / "prep" / rel, None)))
    assert np.median(d) < 1.0
    assert bench.is_prepared(full=True)
    m = json.loads((tmp_path / "prep" / MANIFEST).read_text())
    del m["metric"]  # a manifest of the version before the metric files
    (tmp_path / "prep" / MANIFEST).write_text(json.dumps(m))
    assert bench.prepared_state() == ("old", [])


@pytest.mark.parametrize("data", ["custom", "kitti"])
def test_prepared_metric_source_reads_the_prepared_folder(data, tmp_path) -> None:
    """``eval/verify/metric=prepared`` composes into MetricFiles over ``data.prepared_dir``."""
    from hydra import compose, initialize_config_dir

    from minklocpp.tasks.verify import build_verification

    conf = Path(__file__).resolve().parents[2] / "conf"
    with initialize_config_dir(config_dir=str(conf), version_base="1.3"):
        cfg = compose(
            config_name="eval",
            overrides=[
                "ckpt_path=x",
                f"data={data}",
                f"data.root={tmp_path}",
                f"data.prepared_dir={tmp_path / 'prep'}",
                "eval/verify=default",
                "eval/verify/metric=prepared",
            ],
        )
    proto = build_verification(cfg)
    assert isinstance(proto.metric, MetricFiles) and proto.metric.root == str(tmp_path / "prep")
