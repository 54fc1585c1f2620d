"""Geometric verification: SE(3) arithmetic against hand-written formulas, the coarse BEV yaw search and the fine
registration against hand-made clouds with known transforms (a 180 degree revisit included), re-ranking against a
brute-force scorer, and the degraded paths (no metric data, too few points, divergence: unverified, never a pose)."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from minklocpp.verification import (
    BevYawSearch,
    GicpStage,
    SmallGicp,
    Verification,
    Verifier,
    answer,
    rerank,
    rerank_scores,
    verify_candidates,
)
from minklocpp.verification.fine import FineResult
from minklocpp.verification.se3 import compose, invert, planar_pose, pose_error, transform_points, world_pose, yaw_of
from minklocpp.verification.verifier import AMBIGUOUS, BEYOND, DIVERGED, NO_METRIC, OUTRANKED, POOR_FIT, TOO_FEW

sys.path.insert(0, str(Path(__file__).resolve().parent))
from clouds import street  # noqa: E402

# (yaw degrees, x, y): the candidate's frame -> the query's; 180 is the street driven the other way
CASES = [(0.0, 0.0, 0.0), (7.0, 3.0, -1.0), (180.0, 6.0, 1.0), (93.0, -4.0, 2.0), (-170.0, 2.0, 0.5)]


@pytest.fixture(scope="module")
def scene() -> np.ndarray:
    return street(np.random.default_rng(0))


def pair(scene: np.ndarray, T_cq: np.ndarray, seed: int, n: int = 4000) -> tuple[np.ndarray, np.ndarray]:
    """(query, candidate): two noisy partial samplings of ``scene``, the query expressed in its own frame."""
    rng = np.random.default_rng(seed)
    cand = scene[rng.choice(len(scene), n, replace=False)] + rng.normal(0, 0.02, (n, 3))
    q_world = scene[rng.choice(len(scene), n, replace=False)] + rng.normal(0, 0.02, (n, 3))
    return transform_points(invert(T_cq), q_world), cand


def test_pose_composition_matches_hand_written_se2_arithmetic():
    x, y, h = 620010.5, 5735210.25, math.radians(35.0)  # a map pose (easting, northing, heading)
    dx, dy, dh = 4.0, -1.5, math.radians(-20.0)  # the query in the candidate's frame
    T = compose(planar_pose(x, y, h), planar_pose(dx, dy, dh))
    assert T[:3, 3] == pytest.approx(
        [x + math.cos(h) * dx - math.sin(h) * dy, y + math.sin(h) * dx + math.cos(h) * dy, 0.0]
    )
    assert yaw_of(T) == pytest.approx(h + dh)
    assert np.allclose(world_pose(y, x, h), planar_pose(x, y, h))  # (northing, easting) order of the CSVs
    assert np.allclose(invert(T) @ T, np.eye(4)) and np.allclose(T @ invert(T), np.eye(4))
    p = np.array([[1.0, 2.0, 3.0]])
    assert np.allclose(transform_points(T, p), (T @ np.r_[p[0], 1.0])[:3])
    err_t, err_r = pose_error(compose(T, planar_pose(0.3, 0.4, math.radians(2.0))), T)
    assert err_t == pytest.approx(0.5) and err_r == pytest.approx(2.0)


@pytest.mark.parametrize("yaw_deg,x,y", CASES)
def test_coarse_search_finds_yaw_and_shift(scene, yaw_deg, x, y):
    T_cq = planar_pose(x, y, math.radians(yaw_deg))
    query, cand = pair(scene, T_cq, 1)
    coarse = BevYawSearch()
    guess = coarse.align(query, cand)
    _, rot = pose_error(guess.T_target_source, T_cq)
    assert rot <= 360.0 / coarse.yaw_steps / 2  # within half a step of the exhaustive search
    # the guessed transform carries the query within about two cells of where the true one does
    assert (
        np.median(
            np.linalg.norm(transform_points(guess.T_target_source, query) - transform_points(T_cq, query), axis=1)
        )
        < 2.5
    )


@pytest.mark.parametrize("yaw_deg,x,y", CASES)
def test_verifier_recovers_the_known_transform(scene, yaw_deg, x, y):
    T_cq = planar_pose(x, y, math.radians(yaw_deg))
    query, cand = pair(scene, T_cq, 2)
    v = Verifier().verify(query, cand)
    assert v.verified and v.reason == "" and v.confidence > 0.8 and v.rmse_m < 0.3  # two samplings: the NN spacing
    err_t, err_r = pose_error(v.T_candidate_query, T_cq)
    assert err_t < 0.1 and err_r < 0.5


def test_rerank_equals_a_brute_force_scorer():
    rng = np.random.default_rng(3)
    for _ in range(200):
        k = int(rng.integers(1, 9))
        d = np.sort(rng.uniform(0.2, 2.0, k))
        conf = np.where(rng.random(k) < 0.5, 0.0, rng.choice([0.4, 0.6, 0.9], k))  # ties on purpose
        w = float(rng.choice([0.0, 0.5, 2.0]))
        expect = sorted(range(k), key=lambda i: (-(conf[i] - w * (d[i] / d[0] - 1.0)), i))
        assert rerank(d, conf, w).tolist() == expect
        assert rerank_scores(d, conf, w)[0] == pytest.approx(conf[0])


def test_answer_composes_the_first_verified_candidate_and_flags_the_rest():
    T_w1, T_w2 = planar_pose(10.0, 20.0, 0.3), planar_pose(-5.0, 2.0, -1.2)
    T_cq = planar_pose(1.0, -2.0, 0.1)
    ok = Verification(T_cq, True, "", 0.9, 0.9, 0.05)
    res = answer([T_w1, T_w2], [Verification.unverified(POOR_FIT), ok], np.array([1.0, 1.1]))
    assert res.verified and res.candidate == 1 and res.order.tolist() == [1, 0]
    assert np.allclose(res.pose, T_w2 @ T_cq) and res.confidence == 0.9
    # no metric pose for the verified candidate, or nothing verified: the retrieval's answer, flagged
    none = answer([T_w1, None], [Verification.unverified(NO_METRIC), ok], np.array([1.0, 1.1]))
    assert not none.verified and none.pose is None and none.confidence == 0.0 and NO_METRIC in none.reason
    # a fit far down the descriptor ranking (beyond max_distance_ratio * d_1) gives no pose
    far = answer([T_w1, T_w2], [Verification.unverified(POOR_FIT), ok], np.array([1.0, 1.5]), max_distance_ratio=1.3)
    assert not far.verified and far.pose is None and far.order.tolist() == [0, 1]
    bad = answer([T_w1], [Verification.unverified(DIVERGED)], np.array([1.0]))
    assert bad.pose is None and bad.reason == DIVERGED and bad.candidate == 0


def test_degraded_inputs_are_unverified_never_confident(scene):
    rng = np.random.default_rng(4)
    v = Verifier()
    assert v.verify(None, scene).reason == NO_METRIC and v.verify(scene, None).confidence == 0.0
    assert v.verify(scene[:10], scene).reason == TOO_FEW
    noise = rng.uniform(-30, 30, (1500, 3))  # another place altogether: no structure in common
    r = v.verify(noise, scene)
    assert not r.verified and r.confidence == 0.0 and r.reason in (POOR_FIT, DIVERGED, AMBIGUOUS)
    with pytest.raises(ValueError, match="expected an \\(N, 3\\) cloud"):
        v.verify(scene[:, :2], scene)


def test_a_registration_that_wanders_off_or_breaks_is_diverged(scene):
    T_cq = planar_pose(2.0, 1.0, math.radians(4.0))
    query, cand = pair(scene, T_cq, 5)
    strict = Verifier(max_correction_m=1e-4, max_correction_deg=1e-4)  # any correction of the coarse guess is too far
    r = strict.verify(query, cand)
    assert not r.verified and r.reason == DIVERGED and r.T_candidate_query is None and r.confidence == 0.0

    class Broken(SmallGicp):
        def align(self, source, target, init):  # noqa: ANN001, ANN201
            return FineResult(np.full((4, 4), np.nan), False, 3, 0.0, float("inf"), 0)

    r = Verifier(fine=Broken()).verify(query, cand)
    assert not r.verified and r.reason == DIVERGED


def test_bad_settings_are_refused_naming_the_key():
    with pytest.raises(ValueError, match="verify.coarse"):
        BevYawSearch(cell_m=0.0)
    with pytest.raises(ValueError, match="verify.fine.registration_type"):
        SmallGicp(registration_type="NDT")
    with pytest.raises(ValueError, match="verify.fine.stages"):
        SmallGicp(stages=[{"correspondence_m": 1.0, "max_iterations": 0}])
    with pytest.raises(ValueError, match="verify.fine.stages"):
        SmallGicp(stages=[])


def test_prepared_clouds_give_what_fresh_ones_give(scene):
    """The per-cloud data (a query's rotated BEV spectra and downsampled sources, a candidate's target spectra and
    KD-tree) computed once and reused across pairs: the same registrations as from the bare arrays."""
    v = Verifier()
    poses = [planar_pose(x, y, math.radians(a)) for a, x, y in CASES[:3]]
    query, _ = pair(scene, np.eye(4), 6)
    cands = [pair(scene, invert(T), 7 + i)[1] for i, T in enumerate(poses)]
    q = v.prepare_query(query)
    assert q.bev.source_cache[0] and len(q.fine.sources) == 2 and q.fine.fitness is not None and q.bev.target is None
    for cand in cands:
        c = v.prepare_candidate(cand)
        assert c.bev.target is not None and c.fine.target is not None and not c.bev.source_cache
        a, b = v.verify(q, c), v.verify(query, cand)
        assert a.verified == b.verified and a.inlier_ratio == pytest.approx(b.inlier_ratio)
        assert np.allclose(a.T_candidate_query, b.T_candidate_query)


def test_stages_end_early_when_a_pair_cannot_fit(scene):
    T_cq = planar_pose(1.0, 0.5, math.radians(3.0))
    query, cand = pair(scene, T_cq, 8)
    init = np.eye(4)  # a metre and 3 degrees off
    full = SmallGicp().align(query, cand, init)
    assert max(pose_error(full.T_target_source, T_cq)) < 0.3
    assert full.converged and full.inlier_ratio > 0.8 and full.num_source > 1000  # fitness on the 0.25 m cloud
    # a first stage that must converge in one iteration with a vanishing stop: ends there, unconverged
    first = GicpStage(3.0, 1.0, 1, rotation_epsilon_deg=1e-9, translation_epsilon_m=1e-12, must_converge=True)
    stop = SmallGicp(stages=[first, GicpStage(1.0)]).align(query, cand, init)
    assert stop.iterations <= 1 and not stop.converged  # (small_gicp counts the first update as 0)
    # one that asks for every source point within 1 cm (none is): the tight stage never moves the guess
    stop = SmallGicp(stages=[GicpStage(0.01, 1.0, 1, min_inlier_share=1.0), GicpStage(1.0)]).align(query, cand, init)
    assert np.allclose(stop.T_target_source, init) and stop.inlier_ratio < full.inlier_ratio


def test_pruned_verification_gives_the_answer_of_verifying_every_candidate():
    """Against registering every candidate: the same re-ranked first candidate and pose, with fewer registrations
    (those beyond the distance gate or unable to outrank a verified one are skipped)."""
    rng = np.random.default_rng(9)
    skipped = 0
    for _ in range(300):
        k = int(rng.integers(1, 10))
        d = np.sort(rng.uniform(0.5, 1.0, k)) * rng.choice([1.0, 1.6], k).cumprod() ** 0.3
        poses = [planar_pose(float(i), 0.0, 0.0) for i in range(k)]
        vers = [
            Verification(planar_pose(0.1, 0.0, 0.0), True, "", float(c), float(c), 0.1)
            if rng.random() < 0.4
            else Verification.unverified(POOR_FIT)
            for c in rng.choice([0.6, 0.75, 0.9, 1.0], k)
        ]
        w, ratio = float(rng.choice([0.5, 1.0, 2.0])), float(rng.choice([1.1, 1.3, 10.0]))
        calls = []
        pruned = verify_candidates(lambda i: calls.append(i) or vers[i], d, w, ratio)
        full, lazy = answer(poses, vers, d, w, ratio), answer(poses, pruned, d, w, ratio)
        assert lazy.order[0] == full.order[0] and lazy.candidate == full.candidate
        assert lazy.verified == full.verified and (full.pose is None or np.allclose(lazy.pose, full.pose))
        assert calls == sorted(calls) and all(
            p.reason in (BEYOND, OUTRANKED) for i, p in enumerate(pruned) if i not in calls
        )
        skipped += k - len(calls)
    assert skipped > 0
