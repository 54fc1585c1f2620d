"""Verification of a localisation (``localize.py --verify``, :mod:`minklocpp.localization.verify`): on a hand-made
map with metric files the query's pose is recovered; a match or query without metric data stays unverified; the
command line prints the pose or says why there is none."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from minklocpp.data.formats import write_cloud_bin
from minklocpp.data.metric import METRIC_CSV, MetricTable, write_metric_csv
from minklocpp.localization.localizer import Match
from minklocpp.localization.verify import query_metric, verify_matches
from minklocpp.verification.se3 import invert, planar_pose, transform_points
from tinyrun import run_main

sys.path.insert(0, str(Path(__file__).resolve().parent / "verification"))
from clouds import street  # noqa: E402


def write_run(root: Path, run: str, items: list[tuple[int, np.ndarray, float, float, float]]) -> None:
    """Write ``items`` (timestamp, map-frame points, northing, easting, heading) as normalised submaps + metric CSV."""
    rows = []
    for ts, pts, n, e, h in items:
        local = transform_points(invert(planar_pose(e, n, h)), pts)
        c = local.mean(axis=0)
        mpu = float(np.linalg.norm(local - c, axis=1).mean()) / 0.5
        write_cloud_bin(root / run / "pointcloud_20m" / f"{ts}.bin", -(local - c) / mpu)
        rows.append((ts, n, e, h, c, mpu))
    write_metric_csv(
        root / run / METRIC_CSV,
        MetricTable(
            np.array([r[0] for r in rows]),
            np.array([r[1] for r in rows]),
            np.array([r[2] for r in rows]),
            np.array([r[3] for r in rows]),
            np.array([r[4] for r in rows]),
            np.array([r[5] for r in rows]),
            np.ones(len(rows), bool),
        ),
    )


def test_the_pose_of_a_query_from_its_matches(tmp_path):
    rng = np.random.default_rng(0)
    scenes = [street(np.random.default_rng(20 + i)) + np.array([300.0 * i, 0.0, 0.0]) for i in range(2)]
    sample = lambda s: s[rng.choice(len(s), 4000, replace=False)] + rng.normal(0, 0.02, (4000, 3))  # noqa: E731
    write_run(tmp_path, "db", [(1000, sample(scenes[0]), 0.0, 0.0, 0.2), (2000, sample(scenes[1]), 0.0, 300.0, -0.4)])
    q_pose = (1.5, 3.0, 0.2 + math.radians(5.0))  # northing, easting, heading of the query
    write_run(tmp_path, "q", [(5000, sample(scenes[0]), *q_pose)])
    q_path = tmp_path / "q" / "pointcloud_20m" / "5000.bin"
    from minklocpp.data.formats import read_cloud_bin

    cloud = read_cloud_bin(q_path, None)
    qm = query_metric(q_path)
    assert qm is not None and not qm.nominal
    # the descriptor put the wrong street first: verification re-ranks and answers with the right one
    matches = [
        Match(1, (0.0, 300.0), "db", "db/pointcloud_20m/2000.bin", 0.5),
        Match(2, (0.0, 0.0), "db", "db/pointcloud_20m/1000.bin", 0.6),
    ]
    vp = verify_matches(matches, cloud, qm, tmp_path)
    assert vp.answer.verified and vp.answer.candidate == 1 and vp.answer.order.tolist() == [1, 0]
    assert math.hypot(vp.northing - q_pose[0], vp.easting - q_pose[1]) < 0.1
    assert abs(vp.heading_deg - math.degrees(q_pose[2])) < 0.5 and vp.to_dict()["candidate_rank"] == 2
    # no metric data for the query, or for the matches: unverified, no pose
    none = verify_matches(matches, cloud, None, tmp_path)
    assert not none.answer.verified and none.northing is None and none.answer.reason == "no metric data"
    assert not verify_matches(matches, cloud, qm, tmp_path / "elsewhere").answer.verified
    nominal = query_metric(tmp_path / "x" / "y" / "7.bin", nominal_scale=20.0)
    assert nominal.nominal and nominal.metres_per_unit == 20.0 and query_metric(tmp_path / "x" / "y" / "7.bin") is None


@pytest.fixture(scope="module")
def built_index(trained_index):
    return trained_index  # index.py of the trained run (tests/conftest.py)


def test_localize_verify_command_line(built_index, tiny_pnv):
    out, _ = built_index
    query = next((Path(tiny_pnv["root"])).rglob("*.bin"))
    proc = run_main("localize.py", ["--index", str(out), "--cloud", str(query), "--verify", "-k", "2"])
    assert proc.returncode == 0, proc.stderr
    assert "pose: unverified (no metric data)" in proc.stdout  # the tiny dataset has no metric files
    proc = run_main("localize.py", ["--index", str(out), "--image", "x.png", "--verify"])
    assert proc.returncode == 2 and "--verify registers clouds" in proc.stderr
