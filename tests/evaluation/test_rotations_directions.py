"""Evaluation-time yaw rotations of the query cloud (against hand-rotated clouds) and the split of revisits by
direction (against a brute force over queries and run pairs on a hand-made evaluation set)."""

from __future__ import annotations

import numpy as np
import pytest

from minklocpp.data.conditions import ElementPoses
from minklocpp.data.layout import EvalLayout
from minklocpp.evaluation import corruptions as C
from minklocpp.evaluation.directions import DirectionSplit, directions_text
from minklocpp.evaluation.robustness import evaluate_corrupted


def test_fixed_yaw_turns_the_cloud_about_its_vertical_axis():
    pts = np.array([[1.0, 0.0, 0.3], [0.0, 0.5, -0.2], [-0.4, -0.4, 0.0]])
    turned = C.YawRotation(angle_deg=90.0).cloud(pts, np.random.default_rng(0))
    np.testing.assert_allclose(turned, [[0.0, 1.0, 0.3], [-0.5, 0.0, -0.2], [0.4, -0.4, 0.0]], atol=1e-12)
    half = C.YawRotation(angle_deg=180.0).cloud(pts, np.random.default_rng(0))
    np.testing.assert_allclose(half, pts * [-1.0, -1.0, 1.0], atol=1e-12)
    # a rigid turn: not clipped to the [-1, 1] box, and the input is left as it was
    corner = C.YawRotation(angle_deg=45.0).cloud(np.array([[1.0, 1.0, 0.0]]), np.random.default_rng(0))
    np.testing.assert_allclose(corner, [[0.0, np.sqrt(2.0), 0.0]], atol=1e-12)
    assert pts[0, 0] == 1.0
    img = np.zeros((2, 2, 3), np.uint8)
    assert C.YawRotation(angle_deg=30.0)(pts, img, np.random.default_rng(0))[1] is img


def test_random_yaw_is_the_seeded_draw_of_each_query():
    pts = np.random.default_rng(3).uniform(-1, 1, (50, 3))
    out = C.YawRotation(angle_deg=None).cloud(pts, np.random.default_rng(11))
    angle = np.random.default_rng(11).uniform(0.0, 360.0)
    np.testing.assert_allclose(out, C.YawRotation(angle_deg=angle).cloud(pts, np.random.default_rng(0)), atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(out[:, :2], axis=1), np.linalg.norm(pts[:, :2], axis=1))
    again = C.YawRotation(angle_deg=None).cloud(pts, np.random.default_rng(11))
    np.testing.assert_array_equal(out, again)
    assert not np.allclose(out, C.YawRotation(angle_deg=None).cloud(pts, np.random.default_rng(12)))


def test_rotated_queries_hurt_a_heading_bound_descriptor_not_an_invariant_one():
    """Through the robustness evaluation: a descriptor of the raw x, y is lost at 180 deg, a radial one is not."""
    rng = np.random.default_rng(5)
    places = [rng.uniform(-1, 1, (30, 3)) for _ in range(6)]
    runs = np.repeat([0, 1], 6)
    layout = EvalLayout.from_positions(
        runs,
        np.tile(np.c_[np.arange(6) * 100.0, np.zeros(6)], (2, 1)),
        np.r_[np.zeros(6, bool), np.ones(6, bool)],
        radius=10.0,
    )
    raw = lambda p: np.sort(p[:, 0] * 3 + p[:, 1])  # noqa: E731 - heading-bound
    radial = lambda p: np.sort(np.hypot(p[:, 0], p[:, 1]))  # noqa: E731 - invariant to yaw
    clouds = places + places
    turn = C.YawRotation(angle_deg=180.0)
    q = [turn.cloud(clouds[i], np.random.default_rng(i)) for i in np.flatnonzero(layout.is_query)]
    res = {}
    for name, f in (("cloud", raw), ("image", radial)):
        clean = np.stack([f(c) for c in clouds])
        res[name] = evaluate_corrupted(
            layout, {name: clean}, {name: np.stack([f(c) for c in q])}, np.ones(6, bool), np.ones(6, bool)
        )[name].result.ar1
    assert res["image"] == 100.0 and res["cloud"] < 50.0


class GivenPoses:
    def __init__(self, position: np.ndarray, heading: np.ndarray) -> None:
        self.position, self.heading = position, heading

    def poses(self, layout: EvalLayout) -> ElementPoses:
        return ElementPoses(self.position, self.heading, "given")


@pytest.fixture
def loop():
    """Three runs along a 200 m street, 10 m apart (database and query entries alike): runs 0 and 1 eastbound,
    run 2 westbound; random 8-D descriptors, close for the same place."""
    rng = np.random.default_rng(0)
    x = np.arange(0.0, 200.0, 10.0)
    runs, pos, is_q, heading = [], [], [], []
    for r, h in ((0, 0.0), (1, 0.1), (2, np.pi - 0.05)):
        for q in (False, True):
            runs += [r] * len(x)
            pos.append(np.c_[np.zeros_like(x), x + rng.normal(0, 1.0, len(x))])
            is_q += [q] * len(x)
            heading += [h] * len(x)
    pos = np.concatenate(pos)
    layout = EvalLayout.from_positions(np.asarray(runs), pos, np.asarray(is_q), radius=12.0)
    place = rng.normal(0, 1, (len(x), 8))
    desc = np.concatenate([place + rng.normal(0, 0.6, place.shape) for _ in range(6)])
    return layout, pos, np.asarray(heading), {"cloud": desc, "fused": desc + rng.normal(0, 0.3, desc.shape)}


def brute_force(layout: EvalLayout, pos: np.ndarray, heading: np.ndarray, desc: np.ndarray, reverse_deg: float) -> dict:
    hits: dict[str, list[bool]] = {"same": [], "reverse": []}
    pair: dict[str, dict] = {"same": {}, "reverse": {}}
    for e in np.flatnonzero(layout.is_query):
        n, i = layout.run[e], layout.local_index[e]
        for m in range(layout.num_runs):
            truth = layout.truth[n][i][m]
            if m == n or len(truth) == 0:
                continue
            db = np.flatnonzero((layout.run == m) & ~layout.is_query)
            db = db[np.argsort(layout.local_index[db])]
            near = db[truth[np.argmin(np.linalg.norm(pos[db[truth]] - pos[e], axis=1))]]
            d = abs((heading[e] - heading[near] + np.pi) % (2 * np.pi) - np.pi)
            split = "reverse" if np.degrees(d) > reverse_deg else "same"
            top1 = int(np.argmin(np.linalg.norm(desc[db] - desc[e], axis=1)))
            hit = top1 in set(truth.tolist())
            hits[split].append(hit)
            pair[split].setdefault((m, n), []).append(hit)
    return {
        s: (100 * np.mean(hits[s]), np.mean([100 * np.mean(v) for v in pair[s].values()]), len(hits[s]), len(pair[s]))
        for s in hits
    }


def test_direction_split_matches_a_brute_force(loop):
    layout, pos, heading, descs = loop
    result = DirectionSplit(GivenPoses(pos, heading))(layout, descs)
    for head, desc in descs.items():
        oracle = brute_force(layout, pos, heading, desc, 90.0)
        for split in ("same", "reverse"):
            got = result["heads"][head][split]
            r1, ar1, n, pairs = oracle[split]
            assert got["recall_at_1"] == pytest.approx(r1) and got["ar1"] == pytest.approx(ar1)
            assert (got["num_queries"], got["num_pairs"]) == (n, pairs)
    # runs 0 <-> 1 are the same direction (2 pairs), every pair with run 2 a reverse one (4 pairs)
    assert result["heads"]["cloud"]["same"]["num_pairs"] == 2 and result["heads"]["cloud"]["reverse"]["num_pairs"] == 4
    assert result["counts"]["reverse"] == result["heads"]["cloud"]["reverse"]["num_queries"] > 0
    assert "reverse" in directions_text(result)


def test_without_reverse_revisits_the_split_says_so(loop):
    layout, pos, heading, descs = loop
    result = DirectionSplit(GivenPoses(pos, np.zeros_like(heading)))(layout, {"cloud": descs["cloud"]})
    assert result["counts"]["reverse"] == 0 and result["heads"]["cloud"]["reverse"]["recall_at_1"] is None
    assert "no reverse revisit" in directions_text(result)
    with pytest.raises(ValueError, match="reverse_deg must lie in"):
        DirectionSplit(GivenPoses(pos, heading), reverse_deg=180.0)


def test_the_configs_build_the_rotations_and_the_split():
    """eval.yaml's yaw corruptions and eval/directions=split (both pose sources) as eval.py composes them."""
    import hydra
    from hydra import compose, initialize_config_dir

    from minklocpp.data.conditions import PoseFiles, TrajectoryHeadings
    from minklocpp.tasks.protocols import build_directions
    from tinydata import CONF

    with initialize_config_dir(version_base="1.3", config_dir=str(CONF)):
        plain = compose("eval", overrides=["ckpt_path=x"])
        split = compose("eval", overrides=["ckpt_path=x", "eval/directions=split"])
        true = compose("eval", overrides=["ckpt_path=x", "eval/directions=split", "eval/directions/poses=generated"])
        bad = compose("eval", overrides=["ckpt_path=x", "eval/directions=split", "eval.directions.reverse_deg=0"])
    angles = {n: hydra.utils.instantiate(plain.eval.available[n]).angle_deg for n in plain.eval.available if "yaw" in n}
    assert angles == {"yaw_30": 30.0, "yaw_90": 90.0, "yaw_180": 180.0, "yaw_random": None}
    assert build_directions(plain) is None
    assert isinstance(build_directions(split).poses, TrajectoryHeadings) and build_directions(split).reverse_deg == 90.0
    assert isinstance(build_directions(true).poses, PoseFiles)
    with pytest.raises(ValueError, match="eval.directions.*reverse_deg"):
        build_directions(bad)


def test_eval_reports_the_rotated_queries(robust_eval):
    """eval.py eval.corruptions=[all] of the session's trained run (tests/conftest.py) has one row per yaw."""
    import json

    out, proc = robust_eval
    rows = {r["corruption"]: r for r in json.loads((out / "results.json").read_text())["robustness"]}
    for name in ("yaw_30", "yaw_90", "yaw_180", "yaw_random"):
        assert rows[name]["description"].startswith("yaw_rotation")
        for head in ("fused", "cloud", "image"):
            assert rows[name][head]["used"] == head and 0.0 <= rows[name][head]["ar1"] <= 100.0
        assert name in proc.stdout
