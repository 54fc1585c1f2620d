"""Loop closure with geometric verification (`verified_loop_closure`): hand-computed values on a hand-made
trajectory, and a brute-force oracle (every earlier frame sorted, every top-k candidate verified, the threshold
swept by hand) on random ones."""

from __future__ import annotations

import numpy as np
import pytest

from minklocpp.evaluation.loop_closure import evaluate_loop_closure, loop_closure, topk_earlier, verified_loop_closure
from minklocpp.verification import Verification, answer
from minklocpp.verification.se3 import planar_pose
from minklocpp.verification.verifier import POOR_FIT


def trajectory():
    """A loop driven twice (10 places 10 m apart, then again 0.5 m aside, 1 s apart); frames 13 and 17 look like
    places 5 and 2 to the descriptor (the test of tests/evaluation/test_loop_closure.py)."""
    t = np.arange(20, dtype=float)
    x = np.r_[np.arange(10) * 10.0, np.arange(10) * 10.0 + 0.5]
    pos = np.c_[np.zeros(20), x]
    place = np.r_[np.arange(10), np.arange(10)]
    place[13], place[17] = 5, 2
    desc = np.eye(10)[place] + 0.01 * np.random.default_rng(0).standard_normal((20, 10))
    return desc, t, pos


def geometric(pos: np.ndarray, radius: float = 3.0):
    """A verifier that registers only frames within ``radius`` (what the geometry would say), confidence 0.9."""

    def verify(a: int, b: int) -> Verification:
        if np.linalg.norm(pos[a] - pos[b]) <= radius:
            return Verification(planar_pose(0.0, 0.0, 0.0), True, "", 0.9, 0.9, 0.1)
        return Verification.unverified(POOR_FIT)

    return verify


def test_hand_computed_values():
    desc, t, pos = trajectory()
    plain = loop_closure(desc, t, pos, 3.0, 5.0)
    assert plain.precision_f1_max == pytest.approx(0.8) and plain.recall_f1_max == pytest.approx(1.0)
    # no distance gate: 13 and 17 re-rank their true place (2nd of their top-5) first: every revisit right
    v = verified_loop_closure(desc, t, pos, geometric(pos), 5, 3.0, 5.0, max_distance_ratio=1e9)
    assert v.result.f1_max == pytest.approx(1.0) and v.result.recall_at_1 == pytest.approx(100.0)
    assert v.verified == 10 and v.result.num_queries == plain.num_queries == 15
    # the default gate (1.3 d_1): the true place is too far in descriptor space, so 13 and 17 predict nothing:
    # no false loop (P = 1), two missed (R = 0.8), Recall@1 of the re-ranked first still 80
    g = verified_loop_closure(desc, t, pos, geometric(pos), 5, 3.0, 5.0)
    assert (g.result.precision_f1_max, g.result.recall_f1_max) == (pytest.approx(1.0), pytest.approx(0.8))
    assert g.result.recall_at_1 == pytest.approx(80.0) and g.verified == 8
    assert g.registrations < 15 * 5  # candidates beyond the gate or outranked are not registered
    # k = 1: verification only gates the top-1
    one = verified_loop_closure(desc, t, pos, geometric(pos), 1, 3.0, 5.0)
    assert one.result.f1_max == pytest.approx(2 * 0.8 / 1.8) and one.registrations == 15


def brute(desc, t, pos, verify, k, rr, ex, fr, w, ratio):
    n = len(t)
    rows = []
    for i in range(n):
        earlier = [j for j in range(n) if t[j] <= t[i] - ex]
        if not earlier:
            continue
        dd = {j: float(np.sum((desc[i] - desc[j]) ** 2)) for j in earlier}
        cands = sorted(earlier, key=lambda j: (dd[j], t[j], j))[:k]
        dist = np.sqrt([dd[j] for j in cands])
        ans = answer([np.eye(4)] * len(cands), [verify(i, j) for j in cands], dist, w, ratio)
        c = cands[ans.candidate]
        gap = np.linalg.norm(pos[i] - pos[c])
        rev = any(np.linalg.norm(pos[i] - pos[j]) <= rr for j in earlier)
        rows.append((ans.verified, dist[ans.candidate], gap <= rr, gap > fr, rev))
    pred = np.array([r[0] for r in rows])
    dist = np.array([r[1] for r in rows])
    ok, bad, rev = (np.array([r[m] for r in rows]) for m in (2, 3, 4))
    f1 = [0.0]
    for tau in np.unique(dist[pred]):
        hit = pred & (dist <= tau)
        tp, fp, fn = int((hit & ok).sum()), int((hit & bad).sum()), int((rev & ~hit).sum())
        p, r = (tp / (tp + fp) if tp + fp else 1.0), (tp / (tp + fn) if tp + fn else 0.0)
        f1.append(2 * p * r / (p + r) if p + r else 0.0)
    r1 = 100.0 * ok[rev].mean() if rev.any() else None
    return max(f1), r1, int(pred.sum()), len(rows)


def test_equals_a_brute_force_oracle():
    rng = np.random.default_rng(1)
    for trial in range(25):
        n = int(rng.integers(5, 40))
        t = np.sort(rng.uniform(0, 60, n))
        pos = rng.uniform(0, 30, (n, 2))
        desc = pos[:, :1] / 10.0 + rng.normal(0, 0.3, (n, 3))  # descriptors that half know the place
        k, w, ratio = int(rng.integers(1, 7)), float(rng.choice([0.5, 1.0])), float(rng.choice([1.3, 2.0, 1e9]))
        rr, fr, ex = 5.0, float(rng.choice([5.0, 8.0])), float(rng.choice([0.0, 5.0]))
        flaky = rng.random((n, n)) < 0.3  # a geometric check that sometimes misses a true revisit

        def verify(a, b, flaky=flaky):
            close = np.linalg.norm(pos[a] - pos[b]) <= rr
            if close and not flaky[a, b] or (not close and flaky[a, b] and flaky[b, a]):
                return Verification(np.eye(4), True, "", float(0.6 + 0.4 * flaky[b, a]), 0.8, 0.1)
            return Verification.unverified(POOR_FIT)

        perm = rng.permutation(n)  # any frame order in, time order inside
        got = verified_loop_closure(
            desc[perm], t[perm], pos[perm], lambda a, b: verify(perm[a], perm[b]), k, rr, ex, fr, w, ratio
        )
        f1, r1, verified, queries = brute(desc, t, pos, verify, k, rr, ex, fr, w, ratio)
        assert got.result.num_queries == queries and got.verified == verified, trial
        assert got.result.f1_max == pytest.approx(f1), trial
        assert (got.result.recall_at_1 is None) == (r1 is None) and (
            r1 is None or got.result.recall_at_1 == pytest.approx(r1)
        ), trial


def test_topk_earlier_starts_with_top1_and_pads():
    rng = np.random.default_rng(2)
    d, t = rng.normal(size=(30, 4)), np.arange(30.0)
    idx, sq = topk_earlier(d, t, 3.0, 4)
    assert (idx[:3] == -1).all() and np.isinf(sq[:3]).all()
    assert (idx[3, 1:] == -1).all() and idx[3, 0] == 0  # only frame 0 is 3 s before frame 3
    for i in range(6, 30):
        j = np.arange(i - 2)
        expect = j[np.argsort(((d[i] - d[j]) ** 2).sum(axis=1), kind="stable")][:4]
        assert idx[i].tolist() == expect.tolist()


def test_evaluate_loop_closure_adds_the_verified_key():
    desc, t, pos = trajectory()
    rel = [f"loc/run1/velodyne/{i:06d}.bin" for i in range(20)]
    res = evaluate_loop_closure(
        {"cloud": desc}, rel, pos, t, 3.0, 5.0, verify=geometric(pos), verify_k=5, max_distance_ratio=1e9
    )
    r = res["run1"]["cloud"]
    assert r["f1_max"] == pytest.approx(loop_closure(desc, t, pos, 3.0, 5.0).f1_max)
    assert r["verified"]["f1_max"] == pytest.approx(1.0) and r["verified"]["k"] == 5
    with pytest.raises(ValueError, match="loop_closure_k"):
        verified_loop_closure(desc, t, pos, geometric(pos), 0)


def test_pair_verifier_prepares_each_cloud_once_and_the_table_shows_the_verified_columns():
    import sys
    from pathlib import Path

    from minklocpp.data.metric import SubmapMetric
    from minklocpp.evaluation.verification import VerificationProtocol
    from minklocpp.tasks.protocols import loop_closure_table

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from clouds import street

    scene = street(np.random.default_rng(0))
    rows = [SubmapMetric(0.0, 0.0, 0.0, np.zeros(3), 1.0, False), None]

    class Metric:
        def metric(self, layout):  # noqa: ANN001, ANN201
            return rows

    reads = []
    proto = VerificationProtocol(Metric(), loop_closure_k=3)
    verify = proto.pair_verifier(None, lambda e: reads.append(e) or scene)
    a = verify(0, 0)
    assert a.verified and verify(0, 0) is a and reads == [0]  # one read, one registration per pair
    assert verify(0, 1).reason == "no metric data" and reads == [0]
    desc, t, pos = trajectory()
    rel = [f"loc/run1/velodyne/{i:06d}.bin" for i in range(20)]
    res = evaluate_loop_closure({"cloud": desc}, rel, pos, t, 3.0, 5.0, verify=geometric(pos), verify_k=3)
    text = loop_closure_table({"revisit_radius": 3.0, "exclusion_s": 5.0, "trajectories": res})
    assert "verified F1max" in text and f"{res['run1']['cloud']['verified']['f1_max']:.3f}" in text
    with pytest.raises(ValueError, match="eval.verify.loop_closure_k"):
        VerificationProtocol(Metric(), loop_closure_k=0)
