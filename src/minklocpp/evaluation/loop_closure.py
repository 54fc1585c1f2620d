"""Loop-closure evaluation along one trajectory (revisit detection), as KITTI / MulRan papers report it.

Every frame in time order is a query against the frames seen at least ``exclusion_s`` seconds
before it (the time exclusion window keeps the frames just driven through out). Its top-1 candidate
is the earlier frame with the nearest descriptor (Euclidean; ties: the earlier frame). With a
descriptor-distance threshold ``tau`` a query *predicts* a loop when that distance is <= ``tau``:

* a prediction is a true positive when the candidate lies within ``revisit_radius`` metres of the
  query, a false positive when it lies further than ``false_radius`` (default ``revisit_radius``; a
  larger value leaves the band between them uncounted, as LoGG3D-Net's evaluation does);
* a query that predicts nothing is a false negative when it is a *revisit* (some earlier frame
  outside the window lies within ``revisit_radius``), a true negative otherwise.

precision = TP / (TP + FP), recall = TP / (TP + FN), over every threshold (each distinct top-1
distance); F1max is the largest 2PR / (P + R). Recall@1 is the share of revisit queries whose top-1
lies within ``revisit_radius`` (no threshold). Queries with no earlier frame outside the window are
not counted.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from minklocpp.verification import Verification, answer, verify_candidates


@dataclass
class LoopClosureResult:
    """Attributes:
    num_queries: frames with at least one earlier frame outside the exclusion window.
    num_revisits: of those, the ones with an earlier frame within ``revisit_radius``.
    recall_at_1: percent of the revisit queries whose top-1 lies within ``revisit_radius``.
    f1_max: the largest F1 over the thresholds (0..1); threshold_f1_max the descriptor distance
        that gives it; precision_f1_max / recall_f1_max there.
    thresholds, precision, recall: the precision-recall curve (one point per distinct top-1
        distance, increasing threshold; precision 1 where nothing is predicted).
    revisit_radius, false_radius, exclusion_s: the parameters.
    """

    num_queries: int
    num_revisits: int
    recall_at_1: float | None
    f1_max: float
    threshold_f1_max: float | None
    precision_f1_max: float
    recall_f1_max: float
    thresholds: list[float]
    precision: list[float]
    recall: list[float]
    revisit_radius: float
    false_radius: float
    exclusion_s: float

    def to_dict(self) -> dict:
        return asdict(self)


def top1_earlier(
    descriptors: np.ndarray, times: np.ndarray, exclusion_s: float, chunk: int = 512
) -> tuple[np.ndarray, np.ndarray]:
    """For frames sorted by time: the nearest-descriptor frame among those at least ``exclusion_s``
    earlier. Returns (index (N,) int64, -1 where there is none; squared distance (N,) float64)."""
    d = np.asarray(descriptors, dtype=np.float64)
    t = np.asarray(times, dtype=np.float64)
    n = d.shape[0]
    limit = np.searchsorted(t, t - float(exclusion_s), side="right")  # candidates are [0, limit_i)
    # frames with exactly t_j = t_i - exclusion_s are allowed: side="right" counts them
    best = np.full(n, -1, dtype=np.int64)
    dist = np.full(n, np.inf)
    sq = (d * d).sum(axis=1)
    for s in range(0, n, chunk):
        rows = np.arange(s, min(n, s + chunk))
        m = int(limit[rows].max()) if rows.size else 0
        if m == 0:
            continue
        # exact float64 differences (no expansion): a tie in distance resolves to the earlier frame
        block = (
            ((d[rows, None, :] - d[None, :m, :]) ** 2).sum(axis=2)
            if rows.size * m * d.shape[1] <= 1 << 24
            else (np.maximum(sq[rows, None] + sq[None, :m] - 2.0 * d[rows] @ d[:m].T, 0.0))
        )
        block[np.arange(m)[None, :] >= limit[rows][:, None]] = np.inf
        j = np.argmin(block, axis=1)
        val = block[np.arange(rows.size), j]
        ok = np.isfinite(val)
        best[rows[ok]], dist[rows[ok]] = j[ok], val[ok]
    return best, dist


def loop_closure(
    descriptors: np.ndarray,
    times: np.ndarray,
    positions: np.ndarray,
    revisit_radius: float = 3.0,
    exclusion_s: float = 30.0,
    false_radius: float | None = None,
) -> LoopClosureResult:
    """Evaluate revisit detection on one trajectory (see the module docstring).

    Args:
        descriptors: (N, D); times: (N,) seconds (any order; sorted here); positions: (N, 2) metres.
    """
    d = np.asarray(descriptors, dtype=np.float64)
    t = np.asarray(times, dtype=np.float64).reshape(-1)
    p = np.asarray(positions, dtype=np.float64).reshape(-1, 2)
    if not (d.ndim == 2 and d.shape[0] == t.shape[0] == p.shape[0]):
        raise ValueError(f"descriptors {d.shape}, times {t.shape} and positions {p.shape} must have one row per frame")
    if not float(revisit_radius) > 0 or float(exclusion_s) < 0:
        raise ValueError(f"need revisit_radius > 0 and exclusion_s >= 0, got {revisit_radius}, {exclusion_s}")
    fr = float(revisit_radius if false_radius is None else false_radius)
    if fr < float(revisit_radius):
        raise ValueError(f"false_radius ({fr}) must be >= revisit_radius ({revisit_radius})")
    order = np.argsort(t, kind="stable")
    d, t, p = d[order], t[order], p[order]
    best, dist = top1_earlier(d, t, exclusion_s)
    valid = best >= 0
    revisit = _revisits(t, p, valid, revisit_radius, exclusion_s)
    return _score(p, valid, revisit, best, dist, revisit_radius, fr, exclusion_s)


def topk_earlier(
    descriptors: np.ndarray, times: np.ndarray, exclusion_s: float, k: int, chunk: int = 512
) -> tuple[np.ndarray, np.ndarray]:
    """For frames sorted by time: the ``k`` nearest-descriptor frames among those at least ``exclusion_s`` earlier,
    nearest first (ties: the earlier frame; the first column is :func:`top1_earlier`'s). Returns (index (N, k) int64,
    -1 where there are fewer; squared distance (N, k) float64, inf there)."""
    d = np.asarray(descriptors, dtype=np.float64)
    t = np.asarray(times, dtype=np.float64)
    n, k = d.shape[0], int(k)
    limit = np.searchsorted(t, t - float(exclusion_s), side="right")
    idx = np.full((n, k), -1, dtype=np.int64)
    dist = np.full((n, k), np.inf)
    for s in range(0, n, chunk):
        rows = np.arange(s, min(n, s + chunk))
        m = int(limit[rows].max()) if rows.size else 0
        if m == 0:
            continue
        block = ((d[rows, None, :] - d[None, :m, :]) ** 2).sum(axis=2)
        block[np.arange(m)[None, :] >= limit[rows][:, None]] = np.inf
        j = np.argsort(block, axis=1, kind="stable")[:, :k]
        val = np.take_along_axis(block, j, axis=1)
        ok = np.isfinite(val)
        idx[rows, : j.shape[1]] = np.where(ok, j, -1)
        dist[rows, : j.shape[1]] = val
    return idx, dist


@dataclass
class VerifiedLoopClosure:
    """Loop closure with geometric verification of the top-k earlier candidates.

    Attributes:
        result: the :class:`LoopClosureResult` of the verified detector: a query's candidate is
            :func:`~minklocpp.verification.answer`'s for its top-k (the first verified one of the re-ranked order,
            else the re-ranked first), and it predicts a loop only when that candidate is verified, at the
            threshold swept over its descriptor distance; Recall@1 is that candidate's.
        k: candidates verified per query; verified: queries with a verified candidate; registrations: pairs
            registered (the others could not change the answer); ms_per_query: CPU ms of the registrations.
    """

    result: LoopClosureResult
    k: int
    verified: int
    registrations: int
    ms_per_query: float

    def to_dict(self) -> dict:
        return {
            **self.result.to_dict(),
            "k": self.k,
            "verified": self.verified,
            "registrations": self.registrations,
            "ms_per_query": self.ms_per_query,
        }


def verified_loop_closure(
    descriptors: np.ndarray,
    times: np.ndarray,
    positions: np.ndarray,
    verify: Callable[[int, int], Verification],
    k: int = 5,
    revisit_radius: float = 3.0,
    exclusion_s: float = 30.0,
    false_radius: float | None = None,
    distance_weight: float = 1.0,
    max_distance_ratio: float = 1.3,
) -> VerifiedLoopClosure:
    """:func:`loop_closure` with each query's top-k earlier frames verified and re-ranked
    (:class:`VerifiedLoopClosure`).

    Args:
        descriptors, times, positions: as :func:`loop_closure` (frames in the caller's order).
        verify: ``verify(query frame, candidate frame)`` (indices in the caller's order) -> its
            :class:`~minklocpp.verification.Verification`.
        k: candidates per query; distance_weight, max_distance_ratio: of :func:`~minklocpp.verification.answer`.
    """
    d = np.asarray(descriptors, dtype=np.float64)
    t = np.asarray(times, dtype=np.float64).reshape(-1)
    p = np.asarray(positions, dtype=np.float64).reshape(-1, 2)
    if not (d.ndim == 2 and d.shape[0] == t.shape[0] == p.shape[0]):
        raise ValueError(f"descriptors {d.shape}, times {t.shape} and positions {p.shape} must have one row per frame")
    if int(k) < 1:
        raise ValueError(f"eval.verify.loop_closure_k must be >= 1, got {k}")
    fr = float(revisit_radius if false_radius is None else false_radius)
    if not float(revisit_radius) > 0 or float(exclusion_s) < 0 or fr < float(revisit_radius):
        raise ValueError(
            f"need revisit_radius > 0, exclusion_s >= 0 and false_radius >= revisit_radius, got "
            f"{revisit_radius}, {exclusion_s}, {false_radius}"
        )
    order = np.argsort(t, kind="stable")
    d, t, p = d[order], t[order], p[order]
    idx, sq = topk_earlier(d, t, exclusion_s, k)
    valid = idx[:, 0] >= 0
    revisit = _revisits(t, p, valid, revisit_radius, exclusion_s)
    best = np.full(len(t), -1, dtype=np.int64)
    dist = np.full(len(t), np.inf)
    predicts = np.zeros(len(t), dtype=bool)
    registered, seconds = 0, 0.0
    for i in np.flatnonzero(valid):
        cands = idx[i][idx[i] >= 0]
        dd = np.sqrt(sq[i, : len(cands)])
        calls: list[int] = []

        def one(j: int, i: int = i, cands: np.ndarray = cands, calls: list[int] = calls) -> Verification:
            calls.append(j)
            return verify(int(order[i]), int(order[cands[j]]))

        vers = verify_candidates(one, dd, distance_weight, max_distance_ratio)
        registered += len(calls)
        seconds += sum(vers[j].seconds for j in calls)
        ans = answer([np.eye(4)] * len(cands), vers, dd, distance_weight, max_distance_ratio)
        best[i], dist[i], predicts[i] = cands[ans.candidate], sq[i, ans.candidate], ans.verified
    result = _score(p, valid, revisit, best, dist, revisit_radius, fr, exclusion_s, predicts)
    n_q = max(int(valid.sum()), 1)
    return VerifiedLoopClosure(result, int(k), int(predicts.sum()), registered, 1000.0 * seconds / n_q)


def _revisits(t: np.ndarray, p: np.ndarray, valid: np.ndarray, revisit_radius: float, exclusion_s: float) -> np.ndarray:
    """(N,) bool for time-sorted frames: some frame at least ``exclusion_s`` earlier lies within ``revisit_radius``."""
    from scipy.spatial import cKDTree

    limit = np.searchsorted(t, t - float(exclusion_s), side="right")
    revisit = np.zeros(t.shape[0], dtype=bool)
    if valid.any():
        tree = cKDTree(p)
        for i, hits in zip(np.flatnonzero(valid), tree.query_ball_point(p[valid], r=float(revisit_radius))):
            revisit[i] = any(j < limit[i] for j in hits)
    return revisit


def _score(
    p: np.ndarray,
    valid: np.ndarray,
    revisit: np.ndarray,
    best: np.ndarray,
    dist: np.ndarray,
    revisit_radius: float,
    false_radius: float,
    exclusion_s: float,
    predicts: np.ndarray | None = None,
) -> LoopClosureResult:
    """The result of time-sorted queries with candidate ``best`` (-1: none) at squared descriptor distance ``dist``;
    ``predicts``: (N,) bool, the queries that may predict a loop at all (None: every valid one)."""
    cand_dist = np.where(valid, np.linalg.norm(p - p[np.maximum(best, 0)], axis=1), np.inf)
    correct = valid & (cand_dist <= float(revisit_radius))
    wrong = valid & (cand_dist > false_radius)
    q = np.flatnonzero(valid)
    n_rev = int(revisit[q].sum())
    r1 = 100.0 * float(correct[q][revisit[q]].mean()) if n_rev else None
    # sweep the threshold over the sorted distances of the queries that may predict: predicted = dist <= tau
    cand = q if predicts is None else q[predicts[q]]
    o = cand[np.argsort(dist[cand], kind="stable")]
    dq = np.sqrt(dist[o])
    tp = np.cumsum(correct[o])
    fp = np.cumsum(wrong[o])
    # FN: revisit queries not predicted (dist > tau); a wrong prediction on a revisit is an FP, not an FN
    fn = n_rev - np.cumsum(revisit[o])
    last = np.r_[dq[1:] != dq[:-1], True] if dq.size else np.zeros(0, dtype=bool)  # one point per distinct distance
    tp, fp, fn, thr = tp[last], fp[last], fn[last], dq[last]
    with np.errstate(invalid="ignore", divide="ignore"):
        prec = np.where(tp + fp > 0, tp / np.maximum(tp + fp, 1), 1.0)
        rec = np.where(tp + fn > 0, tp / np.maximum(tp + fn, 1), 0.0)
        f1 = np.where(prec + rec > 0, 2 * prec * rec / np.where(prec + rec > 0, prec + rec, 1.0), 0.0)
    k = int(np.argmax(f1)) if f1.size else -1
    return LoopClosureResult(
        num_queries=int(q.size),
        num_revisits=n_rev,
        recall_at_1=r1,
        f1_max=float(f1[k]) if k >= 0 else 0.0,
        threshold_f1_max=float(thr[k]) if k >= 0 and f1[k] > 0 else None,
        precision_f1_max=float(prec[k]) if k >= 0 else 0.0,
        recall_f1_max=float(rec[k]) if k >= 0 else 0.0,
        thresholds=thr.tolist(),
        precision=prec.tolist(),
        recall=rec.tolist(),
        revisit_radius=float(revisit_radius),
        false_radius=float(false_radius),
        exclusion_s=float(exclusion_s),
    )


@dataclass
class StemTimes:
    """An element's time is its file stem in ``unit_s`` seconds (Oxford, the synthetic town and
    ``data=custom`` name submaps by their microsecond timestamp)."""

    unit_s: float = 1e-6

    def __call__(self, rel_paths: Sequence[str]) -> np.ndarray:
        try:
            return np.asarray([int(Path(r).stem) for r in rel_paths], dtype=np.float64) * float(self.unit_s)
        except ValueError as e:
            raise ValueError(
                f"eval.loop_closure.times: a submap name is not a timestamp ({e}); set data.element_times"
            ) from None


@dataclass
class FrameTimesFile:
    """An element's stem is a frame number and ``path`` (KITTI ``times.txt``) gives each frame's time."""

    path: str

    def __call__(self, rel_paths: Sequence[str]) -> np.ndarray:
        from minklocpp.data.kitti import read_kitti_times

        times = read_kitti_times(os.fspath(self.path))
        frames = np.asarray([int(Path(r).stem) for r in rel_paths], dtype=np.int64)
        if frames.size and frames.max() >= times.shape[0]:
            raise ValueError(
                f"{self.path}: {times.shape[0]} times, but the evaluation set has frame {int(frames.max())}"
            )
        return times[frames]


def trajectories(rel_paths: Sequence[str]) -> dict[str, np.ndarray]:
    """Element indices grouped by trajectory: the run folder of ``<location>/<run>/<folder>/<stem>.bin``."""
    groups: dict[str, list[int]] = {}
    for i, r in enumerate(rel_paths):
        groups.setdefault(Path(r).parent.parent.name, []).append(i)
    return {k: np.asarray(v, dtype=np.int64) for k, v in groups.items()}


def evaluate_loop_closure(
    descriptors: dict[str, np.ndarray],
    rel_paths: Sequence[str],
    positions: np.ndarray,
    times: np.ndarray,
    revisit_radius: float = 3.0,
    exclusion_s: float = 30.0,
    false_radius: float | None = None,
    verify: Callable[[int, int], Verification] | None = None,
    verify_k: int = 5,
    distance_weight: float = 1.0,
    max_distance_ratio: float = 1.3,
) -> dict:
    """Per trajectory (run folder) of an evaluation set and per descriptor: :func:`loop_closure`, and with
    ``verify`` (``verify(element, element)``, the set's element indices) also :func:`verified_loop_closure` of the
    top ``verify_k`` under the key ``verified``. An element listed twice (database and query of one set) counts
    once.

    Returns:
        ``{run: {descriptor: LoopClosureResult dict (+ "verified": VerifiedLoopClosure dict)}}``.
    """
    out: dict = {}
    rel = list(rel_paths)
    _, first = np.unique(np.asarray(rel), return_index=True)
    keep = np.zeros(len(rel), dtype=bool)
    keep[first] = True
    for run, idx in trajectories(rel).items():
        idx = idx[keep[idx]]
        out[run] = {}
        for name, d in descriptors.items():
            if d is None:
                continue
            r = loop_closure(d[idx], times[idx], positions[idx], revisit_radius, exclusion_s, false_radius).to_dict()
            if verify is not None:
                r["verified"] = verified_loop_closure(
                    d[idx],
                    times[idx],
                    positions[idx],
                    lambda a, b, idx=idx: verify(int(idx[a]), int(idx[b])),
                    verify_k,
                    revisit_radius,
                    exclusion_s,
                    false_radius,
                    distance_weight,
                    max_distance_ratio,
                ).to_dict()
            out[run][name] = r
    return out
