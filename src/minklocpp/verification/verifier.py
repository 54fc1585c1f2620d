"""Geometric verification of retrieved candidates, re-ranking, and the query's metric pose.

For each of the top-k candidates of a query, :class:`Verifier` aligns the query's metric cloud onto the candidate's:
a coarse yaw and translation on a bird's-eye-view grid (:class:`~minklocpp.verification.coarse.BevYawSearch`), then
a fine registration (:class:`~minklocpp.verification.fine.SmallGicp`). A registration is *verified* when enough of
the query is explained by the candidate (inlier ratio), closely enough (RMSE), and the fine step stayed near the
coarse guess (a registration that wanders off is taken as diverged). Anything else (no metric data, too few points,
divergence) is *unverified*, with its reason, and gets confidence 0: it can never give a confident pose.

:func:`rerank` orders candidates by ``confidence - distance_weight * (d / d_1 - 1)`` (``d_1`` the top-1's descriptor
distance), ties kept in retrieval order; :func:`answer` composes the query's pose in the map frame, ``T_world_query
= T_world_candidate @ T_candidate_query``, from the first verified candidate of that order, or says why there is
none.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from minklocpp.verification.coarse import BevCloud, BevYawSearch
from minklocpp.verification.fine import GicpCloud, SmallGicp
from minklocpp.verification.se3 import compose, invert, is_rigid, rotation_angle_deg

NO_METRIC = "no metric data"
TOO_FEW = "too few points"
DIVERGED = "registration diverged"
POOR_FIT = "poor fit"
AMBIGUOUS = "ambiguous yaw"
BEYOND = "beyond the distance gate"
OUTRANKED = "cannot outrank a verified candidate"


@dataclass(frozen=True)
class Verification:
    """One query-candidate registration.

    Attributes:
        T_candidate_query: (4, 4) the query's metric frame in the candidate's (None when not registered).
        verified: the registration passed every check; reason: why not ('' when verified).
        confidence: the inlier ratio when verified, else 0.0.
        inlier_ratio, rmse_m: fitness of the fine registration (0 / inf when there is none).
        coarse_score: the BEV correlation of the coarse step; seconds: CPU time of this registration (the process's,
            single-threaded: comparable on a loaded machine, where wall time is not).
    """

    T_candidate_query: np.ndarray | None
    verified: bool
    reason: str
    confidence: float
    inlier_ratio: float = 0.0
    rmse_m: float = float("inf")
    coarse_score: float = 0.0
    seconds: float = 0.0

    @classmethod
    def unverified(cls, reason: str) -> "Verification":
        return cls(None, False, reason, 0.0)

    def to_dict(self) -> dict:
        return {
            "verified": self.verified,
            "reason": self.reason,
            "confidence": self.confidence,
            "inlier_ratio": self.inlier_ratio,
            "rmse_m": None if not math.isfinite(self.rmse_m) else self.rmse_m,
            "coarse_score": self.coarse_score,
            "T_candidate_query": None if self.T_candidate_query is None else self.T_candidate_query.tolist(),
        }


@dataclass
class Verifier:
    """Coarse + fine registration with the acceptance checks of the module docstring.

    Attributes:
        coarse, fine: the two steps. min_points: fewest points (each cloud) worth registering.
        min_inlier_ratio, max_rmse_m: acceptance of the fine registration's fitness.
        max_correction_m, max_correction_deg: how far the fine step may move from the coarse guess before the
            registration counts as diverged.
        max_rival: the coarse step's ``rival`` (another yaw fitting nearly as well) above which the result is
            ambiguous (1.0: never; 0.95 keeps every right pose of the seasons town's top-5 and no wrong one,
            docs/verification.md).
    """

    coarse: BevYawSearch = field(default_factory=BevYawSearch)
    fine: SmallGicp = field(default_factory=SmallGicp)
    min_points: int = 50
    min_inlier_ratio: float = 0.6
    max_rmse_m: float = 0.35
    max_correction_m: float = 4.0
    max_correction_deg: float = 12.0
    max_rival: float = 0.95

    def prepare(self, points: np.ndarray) -> "PreparedCloud":
        """A metric (N, 3) cloud made ready for many registrations (its finite points; each step's data of it is
        computed on first use and kept); ValueError for a cloud that is not (N, 3)."""
        p = np.asarray(points, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] < 3:
            raise ValueError(f"verify: expected an (N, 3) cloud, got shape {p.shape}")
        p = np.ascontiguousarray(p[np.isfinite(p[:, :3]).all(axis=1), :3])
        if len(p) < self.min_points:
            return PreparedCloud(p, None, None)
        return PreparedCloud(p, self.fine.prepare(p), self.coarse.prepare(p))

    def prepare_query(self, points: np.ndarray) -> "PreparedCloud":
        """:meth:`prepare` with the data of a source computed now (the query's downsampled cloud and covariances,
        its rotated BEV spectra of the first level), once for all its candidates."""
        out = self.prepare(points)
        if out.fine is not None:
            self.fine.prepare_source(out.fine)
            self.coarse.prepare_source(out.bev)
        return out

    def prepare_candidate(self, points: np.ndarray) -> "PreparedCloud":
        """:meth:`prepare` with the data of a target computed now (the downsampled cloud, covariances and KD-tree,
        the BEV spectra): what a database entry needs, once for all the queries that retrieve it."""
        out = self.prepare(points)
        if out.fine is not None:
            self.fine.target_of(out.fine)
            self.coarse.prepare_target(out.bev)
        return out

    def verify(
        self, query: "np.ndarray | PreparedCloud | None", candidate: "np.ndarray | PreparedCloud | None"
    ) -> Verification:
        """Register the metric ``query`` cloud ((N, 3) metres or :meth:`prepare`'s) onto the metric ``candidate``
        (None: no metric data)."""
        t0 = time.process_time()
        if query is None or candidate is None:
            return Verification.unverified(NO_METRIC)
        q = query if isinstance(query, PreparedCloud) else self.prepare(query)
        c = candidate if isinstance(candidate, PreparedCloud) else self.prepare(candidate)
        if q.fine is None or c.fine is None:
            return Verification.unverified(TOO_FEW)
        guess = self.coarse.align(q.bev, c.bev)
        if guess.rival > self.max_rival:  # another yaw fits about as well: no fine step can settle which
            return Verification(None, False, AMBIGUOUS, 0.0, 0.0, float("inf"), guess.score, time.process_time() - t0)
        fine = self.fine.align(q.fine, c.fine, guess.T_target_source)
        seconds = time.process_time() - t0
        T = fine.T_target_source
        step = invert(guess.T_target_source) @ T if is_rigid(T, 1e-4) else None
        if (
            step is None
            or not fine.converged
            or float(np.linalg.norm(step[:3, 3])) > self.max_correction_m
            or rotation_angle_deg(step[:3, :3]) > self.max_correction_deg
        ):
            return Verification(None, False, DIVERGED, 0.0, fine.inlier_ratio, fine.rmse_m, guess.score, seconds)
        ok = fine.inlier_ratio >= self.min_inlier_ratio and fine.rmse_m <= self.max_rmse_m
        return Verification(
            T,
            ok,
            "" if ok else POOR_FIT,
            fine.inlier_ratio if ok else 0.0,
            fine.inlier_ratio,
            fine.rmse_m,
            guess.score,
            seconds,
        )


@dataclass(frozen=True)
class PreparedCloud:
    """A metric cloud ready for registration: ``points`` (N, 3) finite metres, ``fine`` and ``bev``, the two steps'
    data of it (None when it has fewer than the verifier's ``min_points``). Each step computes what it needs of a
    cloud on first use and keeps it there (a database entry's target data once for all its queries, a query's
    source data once for all its candidates), so keep one per cloud across registrations."""

    points: np.ndarray
    fine: GicpCloud | None
    bev: BevCloud | None


def within_distance_gate(distances: np.ndarray, max_distance_ratio: float) -> np.ndarray:
    """(k,) bool: the candidates (retrieval order) whose descriptor distance is at most ``max_distance_ratio`` times
    the top-1's. The others never give a pose (:func:`answer`), so they need not be registered (:data:`BEYOND`)."""
    d = np.asarray(distances, dtype=np.float64)
    return d <= float(max_distance_ratio) * max(float(d[0]), 1e-12) if len(d) else np.zeros(0, dtype=bool)


def verify_candidates(
    verify: Callable[[int], Verification],
    distances: np.ndarray,
    distance_weight: float = 1.0,
    max_distance_ratio: float = 1.3,
) -> list[Verification]:
    """Verify candidates in retrieval order (``verify(i)`` registers the i-th), skipping those that cannot change
    what :func:`answer` gives: beyond the distance gate (:data:`BEYOND`), or whose best possible score (confidence 1)
    does not beat that of a candidate verified before them (:data:`OUTRANKED`; a tie keeps the earlier one). The
    re-ranked first candidate and the pose are the same as with every candidate registered; only the order of the
    rest may differ. A verified candidate must have a pose (as every caller's candidates without metric data are
    :data:`NO_METRIC`)."""
    d = np.asarray(distances, dtype=np.float64)
    near = within_distance_gate(d, max_distance_ratio)
    penalty = rerank_scores(d, np.zeros(len(d)), distance_weight)  # a candidate's score is its confidence + this
    best = -math.inf
    out: list[Verification] = []
    for i in range(len(d)):
        if not near[i]:
            out.append(Verification.unverified(BEYOND))
        elif 1.0 + penalty[i] <= best:
            out.append(Verification.unverified(OUTRANKED))
        else:
            out.append(verify(i))
            if out[-1].verified:
                best = max(best, out[-1].confidence + float(penalty[i]))
    return out


def rerank_scores(distances: np.ndarray, confidence: np.ndarray, distance_weight: float) -> np.ndarray:
    """(k,) scores ``confidence - distance_weight * (d / d_1 - 1)`` of candidates in retrieval order."""
    d = np.asarray(distances, dtype=np.float64)
    ref = max(float(d[0]), 1e-12) if len(d) else 1.0
    return np.asarray(confidence, dtype=np.float64) - float(distance_weight) * (d / ref - 1.0)


def rerank(distances: np.ndarray, confidence: np.ndarray, distance_weight: float = 1.0) -> np.ndarray:
    """(k,) the candidates' positions in retrieval order, best first by :func:`rerank_scores` (ties: retrieval
    order)."""
    scores = rerank_scores(distances, confidence, distance_weight)
    return np.lexsort((np.arange(len(scores)), -scores))


@dataclass(frozen=True)
class PoseAnswer:
    """The verified answer for one query.

    Attributes:
        pose: (4, 4) ``T_world_query`` from the first verified candidate of the re-ranked order (None when no
            candidate was verified: then the answer is the retrieval's, unverified).
        verified, confidence: of that candidate; reason: why there is no pose ('' when there is one).
        candidate: the chosen candidate's position in retrieval order (the re-ranked first when none is verified).
        order: (k,) retrieval positions after re-ranking.
    """

    pose: np.ndarray | None
    verified: bool
    confidence: float
    reason: str
    candidate: int
    order: np.ndarray


def answer(
    candidate_poses: list[np.ndarray | None],
    verifications: list[Verification],
    distances: np.ndarray,
    distance_weight: float = 1.0,
    max_distance_ratio: float = 1.3,
) -> PoseAnswer:
    """Re-rank the candidates and compose the query's pose from the best one if it is verified.

    Args:
        candidate_poses: per candidate, ``T_world_candidate`` (4, 4), or None (no metric pose).
        verifications: per candidate, its :class:`Verification`; distances: (k,) descriptor distances.
        max_distance_ratio: a candidate whose descriptor distance exceeds this multiple of the top-1's counts as
            unverified whatever its fit (geometry alone confirms look-alike streets far away).
    """
    d = np.asarray(distances, dtype=np.float64)
    near = within_distance_gate(d, max_distance_ratio)
    conf = np.array([v.confidence for v in verifications], dtype=np.float64) * near
    order = rerank(d, conf, distance_weight)
    usable = [int(i) for i in order if verifications[i].verified and near[i] and candidate_poses[i] is not None]
    if not usable:
        reasons = sorted({x.reason for x in verifications if x.reason})
        # the candidates left unregistered (verify_candidates) say nothing of why the registered ones failed
        reasons = [r for r in reasons if r not in (BEYOND, OUTRANKED)] or reasons or ["no candidates"]
        return PoseAnswer(None, False, 0.0, "; ".join(reasons), int(order[0]) if len(order) else 0, order)
    best = usable[0]
    v = verifications[best]
    return PoseAnswer(compose(candidate_poses[best], v.T_candidate_query), True, v.confidence, "", best, order)
