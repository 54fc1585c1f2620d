"""Loop-closure protocol and F1max against a brute-force reference on hand-made trajectories."""

from __future__ import annotations

import numpy as np
import pytest

from minklocpp.evaluation.loop_closure import evaluate_loop_closure, loop_closure


def brute_force(desc, times, pos, revisit_radius, exclusion_s, false_radius=None):
    """Plain loops over queries and thresholds, straight from the definitions."""
    fr = revisit_radius if false_radius is None else false_radius
    n = len(times)
    rows = []  # (top-1 distance, correct, wrong, is_revisit) per counted query
    for i in range(n):
        cands = [j for j in range(n) if times[j] <= times[i] - exclusion_s]
        if not cands:
            continue
        best = min(cands, key=lambda j: (float(np.sum((desc[i] - desc[j]) ** 2)), times[j]))
        dist = float(np.sqrt(np.sum((desc[i] - desc[best]) ** 2)))
        gap = float(np.linalg.norm(pos[i] - pos[best]))
        revisit = any(np.linalg.norm(pos[i] - pos[j]) <= revisit_radius for j in cands)
        rows.append((dist, gap <= revisit_radius, gap > fr, revisit))
    revisits = sum(r[3] for r in rows)
    r1 = 100.0 * sum(1 for r in rows if r[3] and r[1]) / revisits if revisits else None
    best_f1 = 0.0
    curve = []
    for tau in sorted({r[0] for r in rows}):
        tp = sum(1 for r in rows if r[0] <= tau and r[1])
        fp = sum(1 for r in rows if r[0] <= tau and r[2])
        fn = sum(1 for r in rows if r[0] > tau and r[3])
        p = tp / (tp + fp) if tp + fp else 1.0
        rc = tp / (tp + fn) if tp + fn else 0.0
        f1 = 2 * p * rc / (p + rc) if p + rc else 0.0
        curve.append((tau, p, rc))
        best_f1 = max(best_f1, f1)
    return len(rows), revisits, r1, best_f1, curve


def hand_made_trajectory():
    """A loop driven twice: 0..9 along x at 10 m steps and 10..19 back over the same places (1 s apart),
    with descriptors that mostly recognise the place: two revisits are confused with a wrong place."""
    t = np.arange(20, dtype=float)
    x = np.r_[np.arange(10) * 10.0, np.arange(10) * 10.0 + 0.5]
    pos = np.c_[np.zeros(20), x]
    place = np.r_[np.arange(10), np.arange(10)]
    place[13], place[17] = 5, 2  # recognised as another place
    desc = np.eye(10)[place] + 0.01 * np.random.default_rng(0).standard_normal((20, 10))
    return desc, t, pos


def test_hand_computed_values():
    desc, t, pos = hand_made_trajectory()
    r = loop_closure(desc, t, pos, revisit_radius=3.0, exclusion_s=5.0)
    # queries: frames 5..19 (an earlier frame >= 5 s before); revisits: 10..19 (their place was seen at 0..9)
    assert (r.num_queries, r.num_revisits) == (15, 10)
    assert r.recall_at_1 == pytest.approx(80.0)  # 13 and 17 retrieve the wrong place
    # 13 and 17 match their wrong place as closely as the 8 others match theirs: at the best threshold all
    # 10 revisits predict a loop, 8 right (TP) and 2 wrong (FP, not FN): P = 0.8, R = 8 / 8
    assert r.precision_f1_max == pytest.approx(0.8) and r.recall_f1_max == 1.0
    assert r.f1_max == pytest.approx(2 * 0.8 / 1.8)
    # the first pass (5..9) only finds other places, far in descriptor space: predicted last, all FP
    assert r.precision[-1] == pytest.approx(8 / 15)


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize(
    "exclusion_s,revisit_radius,false_radius", [(5.0, 3.0, None), (0.0, 4.0, None), (12.0, 3.0, 10.0)]
)
def test_matches_brute_force(seed, exclusion_s, revisit_radius, false_radius):
    rng = np.random.default_rng(seed)
    n = 60
    t = np.sort(rng.uniform(0, 100, n))
    t[5] = t[4]  # equal times
    pos = rng.uniform(0, 30, (n, 2))
    desc = rng.integers(0, 3, (n, 4)).astype(float)  # coarse values: many exact ties in distance
    r = loop_closure(desc, t, pos, revisit_radius, exclusion_s, false_radius)
    nq, nrev, r1, f1, curve = brute_force(desc, t, pos, revisit_radius, exclusion_s, false_radius)
    assert (r.num_queries, r.num_revisits) == (nq, nrev)
    assert (r.recall_at_1 is None) == (r1 is None) and (r1 is None or r.recall_at_1 == pytest.approx(r1))
    assert r.f1_max == pytest.approx(f1)
    np.testing.assert_allclose(r.thresholds, [c[0] for c in curve])
    np.testing.assert_allclose(r.precision, [c[1] for c in curve])
    np.testing.assert_allclose(r.recall, [c[2] for c in curve])


def test_order_of_frames_does_not_matter_and_per_trajectory_grouping():
    desc, t, pos = hand_made_trajectory()
    perm = np.random.default_rng(1).permutation(20)
    a = loop_closure(desc, t, pos, 3.0, 5.0)
    b = loop_closure(desc[perm], t[perm], pos[perm], 3.0, 5.0)
    assert a.to_dict() == b.to_dict()
    rel = [f"custom/run{'A' if i < 20 else 'B'}/submaps/{i}.bin" for i in range(40)]
    res = evaluate_loop_closure(
        {"cloud": np.r_[desc, desc]}, rel + rel[:1], np.r_[pos, pos, pos[:1]], np.r_[t, t, t[:1]], 3.0, 5.0
    )
    assert set(res) == {"runA", "runB"} and res["runA"]["cloud"]["f1_max"] == pytest.approx(a.f1_max)
    assert res["runA"]["cloud"]["num_queries"] == 15  # the duplicate element counts once


def test_errors():
    with pytest.raises(ValueError, match="one row per frame"):
        loop_closure(np.zeros((3, 2)), np.zeros(2), np.zeros((3, 2)))
    with pytest.raises(ValueError, match="false_radius"):
        loop_closure(np.zeros((3, 2)), np.arange(3.0), np.zeros((3, 2)), 3.0, 0.0, 1.0)


def test_kitti_config_gives_frame_times_for_loop_closure(tmp_path):
    """data=kitti names each frame's time (times.txt), what eval.loop_closure.times reads; other
    datasets fall back to the stem in microseconds."""
    import hydra
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from minklocpp.evaluation.loop_closure import StemTimes
    from tinydata import CONF

    seq = tmp_path / "sequences" / "00"
    seq.mkdir(parents=True)
    (seq / "times.txt").write_text("0.0\n0.1\n0.25\n")
    with initialize_config_dir(version_base="1.3", config_dir=str(CONF)):
        cfg = compose(
            "eval",
            overrides=["data=kitti", f"data.root={tmp_path}", "ckpt_path=x.ckpt", f"paths.output_dir={tmp_path}"],
        )
        other = compose("eval", overrides=["ckpt_path=x.ckpt", f"paths.output_dir={tmp_path}"])
    times = hydra.utils.instantiate(cfg.eval.loop_closure.times)
    np.testing.assert_allclose(
        times(["kitti/00/pointcloud_4096/000002.bin", "kitti/00/pointcloud_4096/000000.bin"]), [0.25, 0.0]
    )
    with pytest.raises(ValueError, match="3 times, but the evaluation set has frame 7"):
        times(["kitti/00/pointcloud_4096/000007.bin"])
    assert OmegaConf.to_container(other.eval.loop_closure, resolve=True)["times"] is None
    assert StemTimes()(["oxford/r/pointcloud_20m/1400000000500000.bin"])[0] == pytest.approx(1400000000.5)
