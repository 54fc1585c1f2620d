"""Where a custom dataset trains, validates and tests, and how an evaluation set is organised.

Areas are squares ``[northing, easting, half_size]`` (the PointNetVLAD rule): the test squares hold the
test set, the validation squares (inside the training runs' area, apart from the test squares) the
validation tuples and set, and the training tuples are every other submap of the training runs. Left
``null``, one square of each is chosen from the data.

How an evaluation set is organised is the split, named in the config by ``_target_``:

* :class:`TraversalSplit`: across traversals, as PointNetVLAD: every run is a database and its
  submaps are queries against the databases of the other runs (several runs of one route);
* :class:`TimeSplit`: along one trajectory, as the KITTI protocol: the first part of each run (in
  time) is its database and the rest its queries, matched only within the same run (one run that
  revisits places).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree


@dataclass
class RunElements:
    """The submaps of one run: relative paths, integer timestamps (microseconds), times in
    seconds and planar [northing, easting] positions, in time order; ``span`` is the (first, last)
    time of the whole run, kept by :meth:`take` (a time split is relative to the run, not the area)."""

    name: str
    rel_paths: list[str]
    timestamps: np.ndarray
    times: np.ndarray
    planar: np.ndarray
    span: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        if self.span is None:
            self.span = (float(self.times.min()), float(self.times.max())) if len(self.times) else (0.0, 0.0)

    def take(self, mask: np.ndarray) -> "RunElements":
        idx = np.flatnonzero(mask)
        return RunElements(
            self.name,
            [self.rel_paths[i] for i in idx],
            self.timestamps[idx],
            self.times[idx],
            self.planar[idx],
            self.span,
        )

    def __len__(self) -> int:
        return len(self.rel_paths)


def in_squares(planar: np.ndarray, squares: Sequence[Sequence[float]]) -> np.ndarray:
    """(N,) bool: strictly inside any ``[northing, easting, half_size]`` square."""
    planar = np.asarray(planar, dtype=np.float64).reshape(-1, 2)
    inside = np.zeros(planar.shape[0], dtype=bool)
    for n, e, h in squares:
        inside |= (np.abs(planar[:, 0] - n) < h) & (np.abs(planar[:, 1] - e) < h)
    return inside


def densest_square(
    planar: np.ndarray, half_size: float, avoid: Sequence[Sequence[float]] = (), key: str = ""
) -> list[float]:
    """The square of ``half_size`` centred on one of ``planar`` that holds the most of them, among
    those not touching any square of ``avoid`` (deterministic: the first such position wins)."""
    planar = np.asarray(planar, dtype=np.float64).reshape(-1, 2)
    ok = np.ones(planar.shape[0], dtype=bool)
    for n, e, h in avoid:
        ok &= np.maximum(np.abs(planar[:, 0] - n), np.abs(planar[:, 1] - e)) >= half_size + h
    if not ok.any():
        raise ValueError(
            f"{key}: no position is {half_size} m clear of the other areas for an automatic square; set {key} or a "
            "smaller half size"
        )
    cand = planar[ok]
    tree = cKDTree(planar)
    counts = np.asarray([len(h) for h in tree.query_ball_point(cand, r=half_size * np.sqrt(2.0))])
    # exact Chebyshev count among the candidates with the most points within the circumscribed circle
    top = np.argsort(-counts, kind="stable")[:256]
    cheb = np.maximum(np.abs(cand[top, None, 0] - planar[None, :, 0]), np.abs(cand[top, None, 1] - planar[None, :, 1]))
    best = cand[top[int(np.argmax((cheb < half_size).sum(axis=1)))]]
    return [float(best[0]), float(best[1]), float(half_size)]


def _entries(run: RunElements) -> dict[int, dict]:
    return {
        i: {"query": rel, "northing": float(p[0]), "easting": float(p[1])}
        for i, (rel, p) in enumerate(zip(run.rel_paths, run.planar))
    }


def _truth(db_planar: np.ndarray, q_planar: np.ndarray, radius: float) -> list[list[int]]:
    if db_planar.shape[0] == 0 or q_planar.shape[0] == 0:
        return [[] for _ in range(q_planar.shape[0])]
    return [sorted(int(j) for j in h) for h in cKDTree(db_planar).query_ball_point(q_planar, r=radius)]


@dataclass
class TraversalSplit:
    """Every run is a database and a query set; true neighbours are the other runs' database
    submaps within the radius (the PointNetVLAD evaluation across traversals)."""

    def evaluation_sets(self, runs: Sequence[RunElements], radius: float) -> tuple[list[dict], list[dict]]:
        if len(runs) < 2:
            raise ValueError(
                f"data.benchmark.split: TraversalSplit needs >= 2 runs in the evaluation area, got {len(runs)}; "
                "for one trajectory use data/split=time"
            )
        db = [_entries(r) for r in runs]
        q = [_entries(r) for r in runs]
        for n, qr in enumerate(runs):
            truth = {m: _truth(dr.planar, qr.planar, radius) for m, dr in enumerate(runs) if m != n}
            for i in range(len(qr)):
                for m, t in truth.items():
                    q[n][i][m] = t[i]
        return db, q


@dataclass
class TimeSplit:
    """Each run split in time: the submaps before ``database_time_s`` seconds from the run's start (or,
    with ``database_time_s: null``, before that fraction of its duration) are its database, the later
    ones its queries; a query's true neighbours are its own run's database submaps within the radius.
    In a test area the cut stays where it is on the whole run (the KITTI protocol's 170 s).

    In the evaluation-set layout run ``2r`` holds run r's database and ``2r + 1`` its queries."""

    database_fraction: float = 0.5
    database_time_s: float | None = None

    def __post_init__(self) -> None:
        if not 0 < float(self.database_fraction) < 1:
            raise ValueError(f"data.benchmark.split.database_fraction must lie in (0, 1), got {self.database_fraction}")

    def cut(self, times: np.ndarray, span: tuple[float, float]) -> np.ndarray:
        """(N,) bool: in the database, for a run that lasts ``span`` = (first, last) time."""
        t = np.asarray(times, dtype=np.float64)
        if self.database_time_s is not None:
            return t - span[0] < float(self.database_time_s)
        return t - span[0] < float(self.database_fraction) * (span[1] - span[0])

    def evaluation_sets(self, runs: Sequence[RunElements], radius: float) -> tuple[list[dict], list[dict]]:
        if not runs:
            raise ValueError("data.benchmark.split: no run has submaps in the evaluation area")
        n_sets = 2 * len(runs)
        db: list[dict] = []
        q: list[dict] = []
        for r, run in enumerate(runs):
            in_db = self.cut(run.times, run.span)
            d, qq = run.take(in_db), run.take(~in_db)
            db += [_entries(d), {}]
            queries = _entries(qq)
            truth = _truth(d.planar, qq.planar, radius)
            for i in range(len(qq)):
                for m in range(n_sets):
                    if m != 2 * r + 1:
                        queries[i][m] = truth[i] if m == 2 * r else []
            q += [{}, queries]
        return db, q
