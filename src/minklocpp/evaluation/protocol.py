"""The PointNetVLAD evaluation protocol (AR@1, AR@1%, Recall@1..25), vectorised.

This reproduces ``get_recall`` / ``evaluate_dataset`` of the PointNetVLAD / MinkLoc++ code
(``eval/evaluate.py``) exactly, without its Python loop over queries:

* For every ordered pair (database run ``m``, query run ``n``), ``m != n``, the queries of ``n``
  with a non-empty ground-truth list for ``m`` are evaluated against the database of ``m``.
* Retrieval is the top ``min(25, len(db_m))`` database elements by Euclidean distance on the raw
  descriptors (no normalisation).
* Recall@1..25 of the pair is the cumulative count of queries whose first true neighbour is at
  rank ``j``, in percent of the evaluated queries. The one-percent recall counts queries with a true
  neighbour among the first ``k = max(int(round(len(db_m) / 100.0)), 1)`` retrieved items (Python's
  ``round``: half to even, so 250 elements give ``k = 2``), capped by the number retrieved.
* Pair vectors are macro-averaged over pairs: AR@N = mean over pairs, AR@1 = AR@N[0],
  AR@1% = mean over pairs of the one-percent recall. ``average_similarity`` is the mean, pooled over
  all pairs, of ``dot(query, top-1 database vector)`` for queries whose top-1 is correct.

Deviations, where the original would fail rather than give a number:

* A pair with no evaluated query (or an empty database) is skipped and not counted in the averages;
  the original divides by zero there (``ZeroDivisionError``).
* A database with fewer than 25 elements is searched in full (all its elements are retrieved); the
  original's ``KDTree.query(k=25)`` raises. Recall@N for N beyond the database size stays flat.

The ranking itself (float32 faiss fast path, exact float64 re-ranking of near-ties) is
:mod:`minklocpp.evaluation.retrieval`; the evaluation set and its ground truth are
:class:`minklocpp.data.layout.EvalLayout`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from minklocpp.data.layout import EvalLayout
from minklocpp.evaluation.retrieval import retrieve, true_neighbours

NUM_NEIGHBORS = 25
"""Depth of the retrieval list in the PointNetVLAD protocol (Recall@1..25)."""


# --------------------------------------------------------------------------- evaluation


@dataclass
class RecallResult:
    """Outcome of the protocol on one evaluation set (R runs, K = 25 neighbours).

    Attributes:
        ar1: AR@1 in % (``recall_at_n[0]``); NaN when no pair was evaluated.
        ar1p: AR@1% in %, the mean over pairs of the one-percent recall.
        recall_at_n: (K,) AR@1..K in %, macro-averaged over pairs.
        num_pairs: number of (database, query) run pairs counted.
        num_queries: evaluated queries summed over the counted pairs.
        pair_ar1: (R, R) Recall@1 in % of database run m (row) and query run n (column); NaN if not counted.
        pair_ar1p: (R, R) one-percent recall in % per pair, NaN if not counted.
        pair_num_queries: (R, R) int evaluated queries per pair (0 if not counted).
        pair_top1: (R, R) nested list; entry [m][n] is a string of '0'/'1', one character per evaluated query
            of run n (in the layout's query order) telling whether its top-1 database element of run m is a
            true neighbour; None if the pair was not counted. Paired statistics over queries use it.
        average_similarity: mean dot product of queries and their correct top-1 database vector; NaN if none.
    """

    ar1: float
    ar1p: float
    recall_at_n: np.ndarray
    num_pairs: int
    num_queries: int
    pair_ar1: np.ndarray
    pair_ar1p: np.ndarray = field(repr=False)
    pair_num_queries: np.ndarray = field(repr=False)
    average_similarity: float
    pair_top1: list[list[str | None]] = field(default_factory=list, repr=False)

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe dict: floats and lists, NaN as None."""

        def clean(x: Any) -> Any:
            if isinstance(x, np.ndarray):
                return [clean(v) for v in x.tolist()]
            if isinstance(x, list):
                return [clean(v) for v in x]
            if isinstance(x, (float, np.floating)):
                return None if math.isnan(float(x)) else float(x)
            if isinstance(x, (int, np.integer)):
                return int(x)
            return x

        return {
            "ar1": clean(self.ar1),
            "ar1p": clean(self.ar1p),
            "recall_at_n": clean(np.asarray(self.recall_at_n)),
            "num_pairs": int(self.num_pairs),
            "num_queries": int(self.num_queries),
            "pair_ar1": clean(np.asarray(self.pair_ar1)),
            "pair_ar1p": clean(np.asarray(self.pair_ar1p)),
            "pair_num_queries": clean(np.asarray(self.pair_num_queries)),
            "average_similarity": clean(self.average_similarity),
            "pair_top1": [list(row) for row in self.pair_top1],
        }


def one_percent_k(num_db: int) -> int:
    """Neighbours counted by the one-percent recall: ``max(int(round(num_db / 100.0)), 1)`` (half to even)."""
    return max(int(round(num_db / 100.0)), 1)


Ranker = Callable[[np.ndarray, np.ndarray, int], np.ndarray]


class NonFiniteDescriptorsError(ValueError):
    """Some descriptors are NaN or inf: the run is refused, not scored (a NaN ranks nowhere, so a score would lie)."""


def check_finite_descriptors(layout: EvalLayout, descriptors: np.ndarray, name: str | None) -> None:
    """Raise :class:`NonFiniteDescriptorsError` naming the head ``name``, how many elements and the first one's
    file if a row of the (N, D) ``descriptors`` of ``layout`` holds a NaN or inf."""
    bad = ~np.isfinite(np.asarray(descriptors, dtype=np.float64)).all(axis=1)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        where = f"element {i}: {layout.rel_path[i]}" if i < len(layout) else f"element {i}"
        what = f"the '{name}' descriptors" if name else "the descriptors"
        raise NonFiniteDescriptorsError(
            f"{what} of {int(bad.sum())} of {len(bad)} evaluation elements are not "
            f"finite (NaN or inf; the first is {where}); the run is refused, not scored"
        )


def evaluate(
    layout: EvalLayout,
    descriptors: np.ndarray,
    num_neighbors: int = NUM_NEIGHBORS,
    ranker: Ranker | None = None,
    name: str | None = None,
) -> RecallResult:
    """Run the PointNetVLAD protocol on descriptors of every element of ``layout``.

    Args:
        layout: the evaluation set.
        descriptors: (N, D) float array, row e for element e of the layout; used raw (no normalisation).
        num_neighbors: retrieval depth K (25 in the protocol).
        ranker: retrieval by another distance than L2 (training-free baselines such as Scan Context):
            ``ranker(db_elements, query_elements, k)`` -> (Q, k) int64 database positions, best first.
            The average similarity is then NaN (it is a dot product of descriptors).
        name: the head the descriptors are of, for the message of :class:`NonFiniteDescriptorsError`
            (raised if one is NaN or inf).

    Returns:
        The `RecallResult` (see the module docstring for the exact definitions).
    """
    x = np.asarray(descriptors)
    if x.ndim != 2 or x.shape[0] != len(layout) or x.shape[1] < 1:
        raise ValueError(f"descriptors must be ({len(layout)}, D) with D >= 1, got shape {x.shape}")
    if x.dtype.kind not in "fiu":
        raise ValueError(f"descriptors must be a real numeric array, got dtype {x.dtype}")
    if num_neighbors < 1:
        raise ValueError(f"num_neighbors must be >= 1, got {num_neighbors}")
    x64 = np.ascontiguousarray(x, dtype=np.float64)
    check_finite_descriptors(layout, x64, name)
    k_max = int(num_neighbors)
    r = layout.num_runs
    pair_recall = np.full((r, r, k_max), np.nan)
    pair_ar1p = np.full((r, r), np.nan)
    pair_n = np.zeros((r, r), dtype=np.int64)
    pair_top1: list[list[str | None]] = [[None] * r for _ in range(r)]
    similarities: list[np.ndarray] = []
    recall_sum = np.zeros(k_max)
    one_percent: list[float] = []
    for m in range(r):
        info = layout.database_truth(m)
        n_db = len(info.db_elements)
        if n_db == 0 or len(info.query_elements) == 0:
            continue
        db = x64[info.db_elements]
        queries = x64[info.query_elements]
        if ranker is None:
            ranks, hits = retrieve(db, queries, min(k_max, n_db), info.truth_keys)  # (Q, k) each
        else:
            ranks = np.asarray(ranker(info.db_elements, info.query_elements, min(k_max, n_db)), dtype=np.int64)
            hits = true_neighbours(ranks, np.arange(len(queries), dtype=np.int64), n_db, info.truth_keys)
        any_hit = hits.any(axis=1)
        first = np.where(any_hit, hits.argmax(axis=1), k_max)
        one_hit = hits[:, : one_percent_k(n_db)].any(axis=1)
        counts = np.zeros((r, k_max + 1), dtype=np.int64)
        np.add.at(counts, (info.query_runs, first), 1)
        n_eval = np.bincount(info.query_runs, minlength=r)
        n_one = np.bincount(info.query_runs, weights=one_hit, minlength=r)
        top1 = any_hit & (first == 0)
        if top1.any() and ranker is None:
            similarities.append(np.einsum("qd,qd->q", queries[top1], db[ranks[top1, 0]]))
        for n in range(r):  # same pair order as the original: database run outer, query run inner
            if n == m or n_eval[n] == 0:
                continue
            rec = (np.cumsum(counts[n, :k_max]) / float(n_eval[n])) * 100
            opr = (int(n_one[n]) / float(n_eval[n])) * 100
            pair_recall[m, n] = rec
            pair_ar1p[m, n] = opr
            pair_n[m, n] = n_eval[n]
            pair_top1[m][n] = "".join("1" if h else "0" for h in top1[info.query_runs == n])
            recall_sum += rec
            one_percent.append(opr)
    num_pairs = len(one_percent)
    if num_pairs:
        ave_recall = recall_sum / num_pairs
        ar1p = float(np.mean(one_percent))
    else:
        ave_recall = np.full(k_max, np.nan)
        ar1p = float("nan")
    sims = np.concatenate(similarities) if similarities else np.zeros(0)
    return RecallResult(
        ar1=float(ave_recall[0]),
        ar1p=ar1p,
        recall_at_n=ave_recall,
        num_pairs=num_pairs,
        num_queries=int(pair_n.sum()),
        pair_ar1=pair_recall[:, :, 0].copy(),
        pair_ar1p=pair_ar1p,
        pair_num_queries=pair_n,
        average_similarity=float(sims.mean()) if len(sims) else float("nan"),
        pair_top1=pair_top1,
    )
