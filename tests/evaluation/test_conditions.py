"""The conditions protocol (paper Tab. VII): the 5 m / 10 degree criterion on hand-made poses (heading wrap-around
included), the split by condition, the poses sources, and the per-condition scores against brute-force loops."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from minklocpp.data.conditions import (
    POSES_CSV,
    ConditionLabels,
    ElementPoses,
    GeneratedConditions,
    PoseFiles,
    Poses,
    RunConditions,
    TrajectoryHeadings,
    read_poses_csv,
    split_by_condition,
    write_poses_csv,
)
from minklocpp.data.formats import DataFormatError
from minklocpp.data.layout import EvalLayout
from minklocpp.evaluation.conditions import ConditionsProtocol, heading_error_deg, localized

D = math.radians


# --------------------------------------------------------------------------- the criterion


@pytest.mark.parametrize(
    "a, b, expected",
    [
        (179.0, -179.0, 2.0),  # across +-180
        (-175.0, 178.0, 7.0),
        (350.0, 5.0, 15.0),  # across 0 / 360
        (0.0, 180.0, 180.0),
        (90.0, 90.0 + 720.0, 0.0),  # whole turns
        (-90.0, 90.0, 180.0),
        (10.0, -10.0, 20.0),
    ],
)
def test_heading_error_wraps_around(a, b, expected):
    assert heading_error_deg(np.array([D(a)]), np.array([D(b)]))[0] == pytest.approx(expected, abs=1e-9)
    assert heading_error_deg(np.array([D(b)]), np.array([D(a)]))[0] == pytest.approx(expected, abs=1e-9)


def test_localized_against_hand_made_poses():
    """Inclusive 5 m and 10 degrees; a match behind the +-180 degree seam counts by its true angle."""
    q_pos = np.zeros((8, 2))
    q_head = np.array([D(v) for v in (0, 0, 0, 179, -176, 90, 0, 0)])
    m_pos = np.array([[3.0, 4.0], [3.0, 4.01], [0.0, 0.0], [1.0, 1.0], [0.0, 2.0], [0.0, 0.0], [-5.0, 0.0], [0.1, 0.0]])
    m_head = np.array([D(v) for v in (10, 0, 10.5, -172, 175, 101, 0, 180)])
    expected = [
        True,  # exactly 5 m, exactly 10 degrees
        False,  # 5.0008 m
        False,  # 10.5 degrees
        True,  # 179 vs -172: 9 degrees across the seam, 1.4 m
        True,  # -176 vs 175: 9 degrees across the seam, 2 m
        False,  # 11 degrees
        True,  # 5 m behind, same heading
        False,
    ]  # 0.1 m, the opposite direction
    assert localized(q_pos, q_head, m_pos, m_head, 5.0, 10.0).tolist() == expected
    # the naive difference (no wrap) would reject the two seam cases
    naive = np.abs(np.degrees(q_head - m_head)) <= 10.0
    assert not naive[3] and not naive[4]


# --------------------------------------------------------------------------- hand-made evaluation sets


def _layout(tracks: dict[str, tuple[np.ndarray, np.ndarray]]) -> EvalLayout:
    """Runs named like Oxford folders: per run (db positions, query positions); paths encode run and timestamp."""
    runs, pos, is_q, paths = [], [], [], []
    for r, (name, (db, q)) in enumerate(tracks.items()):
        for i, p in enumerate(db):
            (
                runs.append(r),
                pos.append(p),
                is_q.append(False),
                paths.append(f"oxford/{name}/pointcloud_20m/{1_000_000 * (i + 1)}.bin"),
            )
        for i, p in enumerate(q):
            (
                runs.append(r),
                pos.append(p),
                is_q.append(True),
                paths.append(f"oxford/{name}/pointcloud_20m/{1_000_000 * (i + 1) + 7}.bin"),
            )
    return EvalLayout.from_positions(
        np.asarray(runs), np.asarray(pos, dtype=float), np.asarray(is_q), 25.0, paths, len(tracks)
    )


def _straight(n: int, step: float, offset: float = 0.0) -> np.ndarray:
    return np.stack([np.arange(n) * step, np.full(n, offset)], axis=1)  # northing grows: heading north


RUNS = [
    "2014-11-28-12-07-13",
    "2014-12-16-18-44-24",
    "2014-11-25-09-18-32",
    "2015-05-22-11-14-30",
    "2015-02-03-08-45-10",
]


def test_split_by_condition_groups_runs_and_leaves_the_reference_out():
    tracks = {name: (_straight(10, 2.0), _straight(4, 5.0, 0.5)) for name in RUNS}
    layout = _layout(tracks)
    labels = ConditionLabels({RUNS[0]: "overcast", RUNS[1]: "night", RUNS[2]: "rain", RUNS[3]: "overcast"}, RUNS[0])
    split = split_by_condition(layout, labels)
    assert split.reference == RUNS[0]
    assert np.array_equal(split.database, layout.database_elements(0))
    assert list(split.queries) == ["night", "rain", "overcast"]  # in the order of their runs; overcast from the 2nd run
    assert np.array_equal(split.queries["overcast"], layout.query_elements(3))
    assert split.runs == {"night": (RUNS[1],), "rain": (RUNS[2],), "overcast": (RUNS[3],)}
    assert split.unlabelled == (RUNS[4],)
    # two runs of one condition pool their queries
    two = split_by_condition(layout, ConditionLabels({RUNS[1]: "night", RUNS[4]: "night"}, RUNS[0]))
    assert np.array_equal(two.queries["night"], np.r_[layout.query_elements(1), layout.query_elements(4)])


def test_split_refuses_what_the_set_lacks():
    layout = _layout({name: (_straight(5, 2.0), _straight(2, 5.0)) for name in RUNS[:3]})
    with pytest.raises(
        ValueError, match=r"eval.protocol.labels: runs \['2099-01-01-00-00-00'\] are not in the evaluation set"
    ):
        split_by_condition(layout, ConditionLabels({"2099-01-01-00-00-00": "night"}, RUNS[0]))
    with pytest.raises(ValueError, match="eval.protocol.labels.reference: run 'nope' is not in the evaluation set"):
        split_by_condition(layout, ConditionLabels({RUNS[1]: "night"}, "nope"))
    with pytest.raises(ValueError, match="eval.protocol.labels.runs must map"):
        RunConditions({}, RUNS[0])


# --------------------------------------------------------------------------- poses


def test_trajectory_headings_follow_the_direction_of_travel_and_wrap():
    """An L: east along northing 0, then north; and a run driving west (heading +-180 degrees)."""
    east = np.stack([np.zeros(6), np.arange(6) * 4.0], axis=1)  # [northing, easting]: easting grows
    north = np.stack([np.arange(1, 6) * 4.0, np.full(5, 20.0)], axis=1)
    west = np.stack([np.zeros(5), 100.0 - np.arange(5) * 3.0], axis=1)
    layout = _layout({RUNS[0]: (np.r_[east, north], np.zeros((0, 2))), RUNS[1]: (west, west[:2])})
    poses = TrajectoryHeadings().poses(layout)
    deg = np.degrees(poses.heading)
    # the corner (easting 20) sees its neighbours 4 m before (east) and 4 m after (north): 45 degrees
    assert np.allclose(deg[:5], 0.0) and deg[5] == pytest.approx(45.0) and np.allclose(deg[6:11], 90.0)
    west_deg = deg[layout.run == 1]
    assert np.allclose(heading_error_deg(np.radians(west_deg), np.full(west_deg.shape, math.pi)), 0.0)
    assert np.array_equal(poses.position, layout.position)
    # a run that stands still has no heading
    still = _layout({RUNS[0]: (np.zeros((3, 2)), np.zeros((0, 2)))})
    with pytest.raises(ValueError, match="moves less than 1 m"):
        TrajectoryHeadings().poses(still)


def test_pose_files_round_trip_and_name_what_is_missing(tmp_path):
    layout = _layout({RUNS[0]: (_straight(3, 2.0), _straight(1, 2.0))})
    ts = np.array([1_000_000, 2_000_000, 3_000_000, 1_000_007])
    poses = Poses(
        ts, np.array([1.0, 2.0, 3.0, 4.0]), np.array([5.0, 6.0, 7.0, 8.0]), np.radians([0.0, 90.0, -179.5, 180.0])
    )
    path = tmp_path / "oxford" / RUNS[0] / POSES_CSV
    with pytest.raises(DataFormatError, match="no poses file"):
        PoseFiles(str(tmp_path)).poses(layout)
    write_poses_csv(path, poses)
    back = read_poses_csv(path)
    assert np.array_equal(back.timestamps, ts) and np.allclose(back.heading, poses.heading)
    got = PoseFiles(str(tmp_path)).poses(layout)
    order = [0, 1, 2, 3]  # the layout's order: database 1..3 s, then the query at 1 s + 7 us
    assert np.allclose(got.position, np.stack([poses.northing, poses.easting], axis=1)[order])
    write_poses_csv(path, Poses(ts[:3], poses.northing[:3], poses.easting[:3], poses.heading[:3]))
    with pytest.raises(DataFormatError, match="no pose for timestamp 1000007"):
        PoseFiles(str(tmp_path)).poses(layout)


def test_generated_conditions_read_the_manifest(tmp_path):
    runs = [{"name": RUNS[0], "condition": "overcast", "reference": True}, {"name": RUNS[1], "condition": "night"}]
    (tmp_path / "synthetic.json").write_text(json.dumps({"summary": {"runs": runs}}))
    assert GeneratedConditions(str(tmp_path)).labels() == ConditionLabels(
        {RUNS[0]: "overcast", RUNS[1]: "night"}, RUNS[0]
    )
    assert GeneratedConditions(str(tmp_path), reference=RUNS[1]).labels().reference == RUNS[1]
    runs[0].pop("reference")
    (tmp_path / "synthetic.json").write_text(json.dumps({"summary": {"runs": runs}}))
    with pytest.raises(ValueError, match="no traversal of this dataset was sampled densely"):
        GeneratedConditions(str(tmp_path)).labels()
    with pytest.raises(DataFormatError, match="not a complete synthetic dataset"):
        GeneratedConditions(str(tmp_path / "missing")).labels()


# --------------------------------------------------------------------------- the protocol against brute force


class _GivenPoses:
    """Poses given by hand (true poses differ from the recorded positions of the layout)."""

    def __init__(self, position: np.ndarray, heading: np.ndarray) -> None:
        self.p = ElementPoses(position, heading, "hand-made")

    def poses(self, layout: EvalLayout) -> ElementPoses:
        return self.p


def _brute(x, db, q, pos, head, rec, dist, ang, radius):
    """Per query: localised (top-1 by exact L2, ties to the lower index), R@1 at ``radius``, oracle."""
    succ, r1, orc = [], [], []
    for e in q:
        d = ((x[db] - x[e]) ** 2).sum(1)
        top = db[int(np.argmin(d))]
        near = db[int(np.argmin(((pos[db] - pos[e]) ** 2).sum(1)))]

        def ok(m: int) -> bool:
            return (np.linalg.norm(pos[m] - pos[e]) <= dist) and (heading_error_deg(head[m], head[e]) <= ang)

        succ.append(ok(top)), orc.append(ok(near)), r1.append(np.linalg.norm(rec[top] - rec[e]) <= radius)
    return 100 * np.mean(succ), 100 * np.mean(r1), 100 * np.mean(orc)


def test_protocol_scores_match_brute_force_loops():
    rng = np.random.default_rng(4)
    tracks = {name: (_straight(40, 2.0) + rng.normal(0, 0.5, (40, 2)), _straight(12, 6.0, 1.0)) for name in RUNS[:4]}
    layout = _layout(tracks)
    n = len(layout)
    true_pos = layout.position + rng.normal(0, 1.0, (n, 2))
    heading = D(90.0) + rng.normal(0, D(7.0), n)
    heading[layout.run == 2] += math.pi * 2  # whole turns change nothing
    descs = {
        "fused": np.c_[layout.position + rng.normal(0, 2.0, (n, 2)), rng.normal(size=(n, 3))],
        "cloud": rng.normal(size=(n, 5)).round(1),
    }  # rounded: ties
    labels = RunConditions({RUNS[1]: "night", RUNS[2]: "rain", RUNS[3]: "dawn"}, RUNS[0])
    proto = ConditionsProtocol(labels, _GivenPoses(true_pos, heading), night=["night"])
    res = proto(layout, descs)
    assert res["reference"] == RUNS[0] and res["database"] == 40
    for r, cond in ((1, "night"), (2, "rain"), (3, "dawn")):
        info = res["conditions"][cond]
        assert info["group"] == ("night" if cond == "night" else "day") and info["num_queries"] == 12
        for head, x in descs.items():
            s, r1, orc = _brute(
                x,
                layout.database_elements(0),
                layout.query_elements(r),
                true_pos,
                heading,
                layout.position,
                5.0,
                10.0,
                25.0,
            )
            got = res["heads"][head][cond]
            assert got["success"] == pytest.approx(s) and got["recall_at_1"] == pytest.approx(r1)
            assert info["oracle"] == pytest.approx(orc)
            assert len(got["hits"]) == 12 and got["hits"].count("1") == round(s * 12 / 100)
    # a ranker by L2 gives the same numbers as the protocol's own ranking
    x = descs["fused"]
    l2 = {
        "fused": lambda db, q, k: np.argsort(((x[q][:, None] - x[db][None]) ** 2).sum(-1), axis=1, kind="stable")[:, :k]
    }
    ranked = proto(layout, {"fused": x}, l2)
    assert ranked["heads"]["fused"] == res["heads"]["fused"]


def test_protocol_config_values_are_checked():
    labels, poses = RunConditions({RUNS[1]: "night"}, RUNS[0]), TrajectoryHeadings()
    for key, value, match in (
        ("distance_m", 0.0, "distance_m must be a number > 0"),
        ("angle_deg", 190.0, r"angle_deg must lie in \(0, 180\]"),
        ("night", "night", "night must be a list"),
    ):
        with pytest.raises(ValueError, match=match):
            ConditionsProtocol(labels, poses, **{key: value})
    with pytest.raises(ValueError, match="eval.protocol.poses: .* has no poses"):
        ConditionsProtocol(labels, object())
