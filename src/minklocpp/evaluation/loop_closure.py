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
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np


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
    limit = np.searchsorted(t, t - float(exclusion_s), side="right")
    revisit = np.zeros(t.shape[0], dtype=bool)
    from scipy.spatial import cKDTree

    if valid.any():
        tree = cKDTree(p)
        for i, hits in zip(np.flatnonzero(valid), tree.query_ball_point(p[valid], r=float(revisit_radius))):
            revisit[i] = any(j < limit[i] for j in hits)
    cand_dist = np.where(valid, np.linalg.norm(p - p[np.maximum(best, 0)], axis=1), np.inf)
    correct = valid & (cand_dist <= float(revisit_radius))
    wrong = valid & (cand_dist > fr)
    q = np.flatnonzero(valid)
    n_rev = int(revisit[q].sum())
    r1 = 100.0 * float(correct[q][revisit[q]].mean()) if n_rev else None
    # sweep the threshold over the sorted top-1 distances: predicted = dist <= tau
    o = q[np.argsort(dist[q], kind="stable")]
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
        false_radius=fr,
        exclusion_s=float(exclusion_s),
    )


# --------------------------------------------------------------------------- times of evaluation elements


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
) -> dict:
    """Per trajectory (run folder) of an evaluation set and per descriptor: :func:`loop_closure`.
    An element listed twice (database and query of one set) counts once.

    Returns:
        ``{run: {descriptor: LoopClosureResult dict}}``.
    """
    out: dict = {}
    rel = list(rel_paths)
    _, first = np.unique(np.asarray(rel), return_index=True)
    keep = np.zeros(len(rel), dtype=bool)
    keep[first] = True
    for run, idx in trajectories(rel).items():
        idx = idx[keep[idx]]
        out[run] = {
            name: loop_closure(d[idx], times[idx], positions[idx], revisit_radius, exclusion_s, false_radius).to_dict()
            for name, d in descriptors.items()
            if d is not None
        }
    return out
