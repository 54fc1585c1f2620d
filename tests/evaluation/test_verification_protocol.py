"""The verification protocol on a hand-made map: three distinct places driven twice, the second traversal's poses
known; descriptors that put a wrong place first for one query. Re-ranking the top-2 with geometry must fix it
(Recall@1 before / after on the same pairs), every verified pose must be right, and a query without metric data
stays unverified."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from minklocpp.data.layout import EvalLayout
from minklocpp.data.metric import SubmapMetric
from minklocpp.evaluation.verification import VerificationProtocol, verification_table
from minklocpp.verification.se3 import invert, planar_pose, transform_points

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "verification"))
from clouds import street  # noqa: E402

PLACES = [(0.0, 0.0), (0.0, 300.0), (300.0, 0.0)]  # (northing, easting) of three far-apart streets


class Rows:
    """An in-memory metric source: element -> SubmapMetric (None: no metric data)."""

    def __init__(self, rows: list[SubmapMetric | None]) -> None:
        self.rows = rows

    def metric(self, layout: EvalLayout) -> list[SubmapMetric | None]:
        assert len(layout) == len(self.rows)
        return self.rows


@pytest.fixture(scope="module")
def world() -> tuple:
    scenes = [street(np.random.default_rng(10 + i)) for i in range(len(PLACES))]
    rng = np.random.default_rng(1)
    clouds, rows, runs, is_query, pos = [], [], [], [], []
    for run in (0, 1):
        for p, (n, e) in enumerate(PLACES):
            # the second traversal drives 2.5 m further and 4 degrees off the first's heading
            heading = 0.3 * p + (math.radians(4.0) if run else 0.0)
            T_w = planar_pose(e + 2.5 * run, n, heading)
            T_scene = planar_pose(e, n, 0.3 * p)  # the scene's own frame in the map
            pts = scenes[p][rng.choice(len(scenes[p]), 4000, replace=False)] + rng.normal(0, 0.02, (4000, 3))
            local = transform_points(invert(T_w) @ T_scene, pts)
            c = local.mean(axis=0)
            mpu = float(np.linalg.norm(local - c, axis=1).mean()) / 0.5
            clouds.append(-(local - c) / mpu)
            rows.append(SubmapMetric(n, e + 2.5 * run, heading, c, mpu, True))
            runs.append(run)
            is_query.append(run == 1)
            pos.append((n, e + 2.5 * run))
    layout = EvalLayout.from_positions(np.array(runs), np.array(pos), np.array(is_query), radius=25.0)
    desc = np.zeros((6, 4))
    desc[:3, :3] = np.eye(3)  # the database: one axis per place
    desc[3:, :3] = np.eye(3) * 0.9
    desc[3] = [0.55, 0.65, 0.0, 0.0]  # query of place 0 looks a little more like place 1
    return layout, {"cloud": desc}, clouds, rows


def test_reranking_fixes_a_wrong_top1_and_every_pose_is_right(world):
    layout, desc, clouds, rows = world
    proto = VerificationProtocol(Rows(rows), ks=[1, 2], max_pairs=None)
    doc = proto(layout, desc, lambda e: clouds[e])
    k1, k2 = doc["heads"]["cloud"]["1"], doc["heads"]["cloud"]["2"]
    assert doc["pairs"] == 3 and k1["queries"] == 3
    assert k1["recall_at_1_before"] == pytest.approx(200 / 3) and k1["recall_at_1_after"] == k1["recall_at_1_before"]
    assert k2["recall_at_1_after"] == pytest.approx(100.0) and k2["paired_changes"] == {"gained": 1, "lost": 0}
    assert k2["verified"] == pytest.approx(100.0) and k2["success"] == pytest.approx(100.0)
    assert k2["wrong_confident"] == pytest.approx(0.0) and k2["median_translation_m"] < 0.1
    # at k = 1 the wrong top-1 cannot verify: no pose for that query rather than a wrong one
    assert k1["verified"] == pytest.approx(200 / 3) and k1["wrong_confident"] == pytest.approx(0.0)
    assert "R@1 before" in verification_table(doc)


def test_a_query_without_metric_data_is_left_unverified(world):
    layout, desc, clouds, rows = world
    rows = list(rows)
    rows[4] = None  # query of place 1
    doc = VerificationProtocol(Rows(rows), ks=[2], max_pairs=None)(layout, desc, lambda e: clouds[e])
    assert doc["heads"]["cloud"]["2"]["verified"] == pytest.approx(200 / 3)


def test_bad_settings_name_the_key():
    with pytest.raises(ValueError, match="eval.verify.ks"):
        VerificationProtocol(Rows([]), ks=[0])
    with pytest.raises(ValueError, match="eval.verify.max_pairs"):
        VerificationProtocol(Rows([]), max_pairs=0)
