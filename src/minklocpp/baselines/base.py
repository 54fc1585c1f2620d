"""What a training-free descriptor provides: a per-element descriptor and a ranking of a database."""

from __future__ import annotations

import dataclasses

import numpy as np


class Baseline:
    """A training-free place descriptor of one modality (``cloud``: (P, 3) points in the normalised
    submap frame; ``image``: (H, W, 3) uint8 RGB).

    Subclasses are dataclasses whose fields are the descriptor's parameters; they implement
    :meth:`describe` and, when the distance is not L2, :meth:`distances` (and :meth:`rank` when retrieval
    is not a plain sort by that distance).
    """

    modality: str = ""

    def describe(self, x: np.ndarray) -> np.ndarray:
        """One element -> (D,) float32 descriptor."""
        raise NotImplementedError(f"{type(self).__name__} must implement describe()")

    def distances(self, queries: np.ndarray, db: np.ndarray) -> np.ndarray:
        """(Q, D), (M, D) -> (Q, M) float64 distances; squared L2 unless the descriptor defines its own."""
        return squared_l2(queries, db)

    def rank(self, queries: np.ndarray, db: np.ndarray, k: int) -> np.ndarray:
        """(Q, D), (M, D) -> (Q, k) int64 database positions by increasing distance (ties: lower index)."""
        return rank_by_distance(self.distances(queries, db), k)

    def params(self) -> dict:
        """The descriptor's parameters (recorded in results.json)."""
        fields = dataclasses.fields(self)  # type: ignore[arg-type]
        return {f.name: getattr(self, f.name) for f in fields if f.name != "modality"}


def l2_rank(queries: np.ndarray, db: np.ndarray, k: int) -> np.ndarray:
    """(Q, D), (M, D) -> (Q, k) int64: the k nearest database rows by exact float64 L2, ties by lower index."""
    return rank_by_distance(squared_l2(queries, db), k)


def squared_l2(queries: np.ndarray, db: np.ndarray) -> np.ndarray:
    """(Q, D), (M, D) -> (Q, M) float64 squared distances, exact (difference form, in chunks)."""
    q, d = np.asarray(queries, np.float64), np.asarray(db, np.float64)
    out = np.empty((len(q), len(d)))
    step = max(1, 2_000_000 // max(1, d.size))
    for s in range(0, len(q), step):
        out[s : s + step] = np.square(q[s : s + step, None, :] - d[None]).sum(axis=2)
    return out


def rank_by_distance(dist: np.ndarray, k: int) -> np.ndarray:
    """(Q, M) distances -> (Q, k) int64 positions by increasing distance, ties by lower index."""
    return np.argsort(dist, axis=1, kind="stable")[:, :k].astype(np.int64)
