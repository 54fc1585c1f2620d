"""Revisits by direction: the PointNetVLAD protocol's queries split into same-direction and reverse revisits.

A query of run ``n`` evaluated against the database of run ``m`` (it has a true neighbour there) is a *reverse
revisit* when its heading differs from the heading of its nearest true neighbour in ``m`` by more than
``reverse_deg`` (90 by default: the place is seen from the other way, as in KITTI 08), else a *same-direction*
revisit. Each split is scored on its own from the protocol's per-query top-1 hits (``RecallResult.pair_top1``):

* ``recall_at_1``: % of the split's (query, database run) evaluations whose top-1 is a true neighbour (pooled);
* ``ar1``: the protocol's AR@1 restricted to the split: the mean over (database, query) run pairs holding at least
  one of its queries of that pair's Recall@1 on them.

The headings come from a pose source (:mod:`minklocpp.data.conditions`: the generator's true poses, or the heading
of travel along each run).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from minklocpp.data.conditions import ElementPoses
from minklocpp.data.layout import EvalLayout
from minklocpp.evaluation.conditions import heading_error_deg
from minklocpp.evaluation.protocol import Ranker, RecallResult, evaluate

SPLITS = ("same", "reverse")


def nearest_positive_heading_error(layout: EvalLayout, poses: ElementPoses, m: int) -> np.ndarray:
    """Per query evaluated against database run ``m`` (the order of ``layout.database_truth(m).query_elements``):
    the heading difference in degrees, [0, 180], to its nearest true neighbour in ``m`` (by the poses' positions).

    Returns:
        (Q,) float64.
    """
    info = layout.database_truth(m)
    n_db = len(info.db_elements)
    if len(info.query_elements) == 0 or n_db == 0:
        return np.zeros(0)
    rows, cols = np.divmod(info.truth_keys, n_db)
    q_el, db_el = info.query_elements[rows], info.db_elements[cols]
    dist = np.linalg.norm(poses.position[q_el] - poses.position[db_el], axis=1)
    order = np.lexsort((dist, rows))  # by query row, nearest first
    first = order[np.r_[True, rows[order][1:] != rows[order][:-1]]]
    out = np.full(len(info.query_elements), np.nan)
    out[rows[first]] = heading_error_deg(poses.heading[q_el[first]], poses.heading[db_el[first]])
    if np.isnan(out).any():  # every evaluated query has a true neighbour by construction
        raise ValueError(f"database run {m}: an evaluated query without a true neighbour")
    return out


def split_hits(layout: EvalLayout, result: RecallResult, errors: dict[int, np.ndarray], reverse_deg: float) -> dict:
    """The two splits' scores of one head from its protocol result and the heading errors of
    :func:`nearest_positive_heading_error` (database run -> (Q,)). Returns ``{split: {...}}`` (module docstring)."""
    hits: dict[str, list[np.ndarray]] = {s: [] for s in SPLITS}
    pair_recall: dict[str, list[float]] = {s: [] for s in SPLITS}
    pairs: dict[str, int] = {s: 0 for s in SPLITS}
    for m, err in errors.items():
        info = layout.database_truth(m)
        for n in range(layout.num_runs):
            top1 = result.pair_top1[m][n] if result.pair_top1 else None
            if n == m or top1 is None:
                continue
            h = np.frombuffer(top1.encode(), dtype=np.uint8) == ord("1")
            rev = err[info.query_runs == n] > reverse_deg
            if rev.shape != h.shape:
                raise ValueError(f"pair ({m}, {n}): {h.size} top-1 hits for {rev.size} evaluated queries")
            for split, mask in (("same", ~rev), ("reverse", rev)):
                if mask.any():
                    hits[split].append(h[mask])
                    pair_recall[split].append(100.0 * float(h[mask].mean()))
                    pairs[split] += 1
    out = {}
    for split in SPLITS:
        pooled = np.concatenate(hits[split]) if hits[split] else np.zeros(0, dtype=bool)
        out[split] = {
            "recall_at_1": 100.0 * float(pooled.mean()) if pooled.size else None,
            "ar1": float(np.mean(pair_recall[split])) if pair_recall[split] else None,
            "num_queries": int(pooled.size),
            "num_pairs": pairs[split],
        }
    return out


@dataclass
class DirectionSplit:
    """Same-direction and reverse revisits scored apart (``eval/directions=split``; results.json key ``directions``).

    Args:
        poses: where the headings come from: an object with ``poses(layout) -> ElementPoses``
            (:class:`minklocpp.data.conditions.PoseFiles` or :class:`~minklocpp.data.conditions.TrajectoryHeadings`).
        reverse_deg: a revisit is reverse when the heading differs from its nearest true neighbour's by more.
    """

    poses: Any
    reverse_deg: float = 90.0

    def __post_init__(self) -> None:
        if not 0.0 < float(self.reverse_deg) < 180.0:
            raise ValueError(f"eval.directions.reverse_deg must lie in (0, 180) degrees, got {self.reverse_deg}")
        if not callable(getattr(self.poses, "poses", None)):
            raise ValueError(
                f"eval.directions.poses: expected a pose source with poses(layout), got {type(self.poses).__name__}"
            )

    def __call__(
        self, layout: EvalLayout, descriptors: dict[str, np.ndarray], rankers: dict[str, Ranker] | None = None
    ) -> dict:
        """Score every head of ``descriptors`` (name -> (N, D), layout order; ``rankers`` for heads ranked by
        their own distance, as the training-free baselines)."""
        poses = self.poses.poses(layout)
        errors = {m: nearest_positive_heading_error(layout, poses, m) for m in range(layout.num_runs)}
        pooled = (
            np.concatenate([e for e in errors.values() if e.size])
            if any(e.size for e in errors.values())
            else np.zeros(0)
        )
        heads = {}
        for name, desc in descriptors.items():
            result = evaluate(layout, desc, ranker=(rankers or {}).get(name), name=name)
            heads[name] = split_hits(layout, result, errors, float(self.reverse_deg))
        return {
            "reverse_deg": float(self.reverse_deg),
            "poses": poses.source,
            "counts": {
                "same": int((pooled <= self.reverse_deg).sum()),
                "reverse": int((pooled > self.reverse_deg).sum()),
            },
            "heading_error_deg": {
                "median": float(np.median(pooled)) if pooled.size else None,
                "max": float(pooled.max()) if pooled.size else None,
            },
            "heads": heads,
        }


def directions_text(result: dict) -> str:
    """Text table: per head, R@1 and AR@1 of the same-direction and reverse revisits, with their counts."""
    c = result["counts"]
    lines = [
        f"revisits by direction (reverse: heading > {result['reverse_deg']:g} deg from the nearest true neighbour; "
        f"{result['poses']}): {c['same']} same-direction, {c['reverse']} reverse (query, database run) evaluations",
        f"{'head':<10}" + "".join(f"{s + ' R@1 / AR@1':>26}" for s in SPLITS),
    ]
    for head, per in result["heads"].items():
        cells = []
        for s in SPLITS:
            r = per[s]
            cells.append(f"{'—':>26}" if r["recall_at_1"] is None else f"{r['recall_at_1']:>16.2f} / {r['ar1']:6.2f}")
        lines.append(f"{head:<10}" + "".join(cells))
    if not c["reverse"]:
        lines.append(
            "no reverse revisit in this evaluation set (data=synthetic_reverse drives the standard town both ways)"
        )
    return "\n".join(lines)
