"""The layout of an evaluation set and its ground truth (the PointNetVLAD database / query sets).

The data module builds it from the evaluation pickles or from positions; the protocol
(:mod:`minklocpp.evaluation.protocol`) scores descriptors against it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

DEFAULT_RADIUS = 25.0
"""True-neighbour radius (metres) of the PointNetVLAD evaluation sets."""

_EMPTY = np.zeros(0, dtype=np.int64)
_EMPTY.flags.writeable = False


# --------------------------------------------------------------------------- ground truth


def ground_truth_within(db_positions: np.ndarray, query_positions: np.ndarray, radius: float) -> list[np.ndarray]:
    """Database neighbours of each query within ``radius`` (inclusive, Euclidean), via a KD-tree.

    Args:
        db_positions: (M, 2) float positions [northing, easting] of the database.
        query_positions: (Q, 2) float positions of the queries.
        radius: search radius in the units of the positions (metres); a distance equal to it counts.

    Returns:
        Q sorted int64 arrays of database indices (each possibly empty).
    """
    db = _as_positions(db_positions, "db_positions")
    qp = _as_positions(query_positions, "query_positions")
    if not (math.isfinite(radius) and radius >= 0):
        raise ValueError(f"radius must be a finite number >= 0, got {radius}")
    if len(db) == 0 or len(qp) == 0:
        return [_EMPTY] * len(qp)
    hits = cKDTree(db).query_ball_point(qp, r=radius, return_sorted=True)
    return [np.asarray(h, dtype=np.int64) for h in hits]


def _as_positions(positions: np.ndarray, what: str) -> np.ndarray:
    arr = np.asarray(positions, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ValueError(f"{what}: expected an (N, 2) array of [northing, easting], got shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{what}: positions must be finite")
    return arr


# --------------------------------------------------------------------------- layout


@dataclass(frozen=True)
class DatabaseTruth:
    """Everything the protocol needs for one database run, in flat arrays (no per-query objects)."""

    db_elements: np.ndarray  # (M,) element ids of the database, in local order
    query_elements: np.ndarray  # (Q,) element ids of the queries of other runs with >= 1 true neighbour
    query_runs: np.ndarray  # (Q,) their run
    truth_keys: np.ndarray  # (nnz,) sorted keys row * M + db_local of all (query row, true neighbour) pairs


class EvalLayout:
    """Element layout and ground truth of one evaluation set (e.g. the 23 Oxford runs).

    An element is one database or one query entry. Attributes (N elements, R runs):

    * ``run``: (N,) int64 run of each element, in ``[0, R)``.
    * ``is_query``: (N,) bool, True for query entries.
    * ``local_index``: (N,) int64 index within its run's database or query set.
    * ``position``: (N, 2) float64 [northing, easting].
    * ``rel_path``: list of N relative file paths.
    * ``truth[n][i][m]``: sorted unique int64 array of the database indices of run ``m`` that are true
      neighbours of query ``i`` of run ``n`` (``truth[n][i][n]`` is empty and never used).

    Build it with `from_pnv` (the evaluation pickles) or `from_positions` (a KD-tree on positions).
    """

    def __init__(
        self,
        run: np.ndarray,
        is_query: np.ndarray,
        local_index: np.ndarray,
        position: np.ndarray,
        rel_path: Sequence[str],
        truth: Sequence[Sequence[Sequence[np.ndarray]]],
        num_runs: int,
        *,
        check_truth: bool = True,
    ) -> None:
        """Store and validate the arrays; see the class docstring for their meaning.

        ``check_truth=False`` trusts ``truth`` to hold sorted unique in-range int64 arrays already (as
        `from_positions` builds them) and skips the per-list conversion.
        """
        self.run = np.asarray(run, dtype=np.int64)
        self.is_query = np.asarray(is_query, dtype=bool)
        self.local_index = np.asarray(local_index, dtype=np.int64)
        self.position = np.asarray(position, dtype=np.float64)
        self.rel_path = [str(p) for p in rel_path]
        self.num_runs = int(num_runs)
        n = len(self.run)
        if self.run.shape != (n,) or self.is_query.shape != (n,) or self.local_index.shape != (n,):
            raise ValueError(
                f"run, is_query and local_index must be 1-D of one length, got shapes "
                f"{self.run.shape}, {self.is_query.shape}, {self.local_index.shape}"
            )
        if self.position.shape != (n, 2):
            raise ValueError(f"position must be ({n}, 2), got {self.position.shape}")
        if len(self.rel_path) != n:
            raise ValueError(f"rel_path has {len(self.rel_path)} entries for {n} elements")
        if n and (self.run.min() < 0 or self.run.max() >= self.num_runs):
            raise ValueError(f"run labels must lie in [0, {self.num_runs}), got [{self.run.min()}, {self.run.max()}]")

        self._db_elements: list[np.ndarray] = []
        self._query_elements: list[np.ndarray] = []
        for r in range(self.num_runs):
            for is_q, store, what in ((False, self._db_elements, "database"), (True, self._query_elements, "query")):
                ids = np.flatnonzero((self.run == r) & (self.is_query == is_q))
                ids = ids[np.argsort(self.local_index[ids], kind="stable")]
                if not np.array_equal(self.local_index[ids], np.arange(len(ids))):
                    raise ValueError(f"run {r}: the {what} local indices must be 0..{len(ids) - 1} without repeats")
                store.append(ids)

        if len(truth) != self.num_runs:
            raise ValueError(f"truth has {len(truth)} runs, expected {self.num_runs}")
        self.truth: list[list[list[np.ndarray]]] = []
        for qn in range(self.num_runs):
            if len(truth[qn]) != len(self._query_elements[qn]):
                raise ValueError(
                    f"truth[{qn}] has {len(truth[qn])} queries, run {qn} has {len(self._query_elements[qn])}"
                )
            run_truth = []
            for i, per_db in enumerate(truth[qn]):
                if len(per_db) != self.num_runs:
                    raise ValueError(
                        f"truth[{qn}][{i}] has {len(per_db)} entries, expected one per run ({self.num_runs})"
                    )
                if check_truth:
                    row = [
                        _EMPTY if m == qn else _truth_array(per_db[m], qn, i, m, self.num_db(m))
                        for m in range(self.num_runs)
                    ]
                else:
                    row = list(per_db)
                    row[qn] = _EMPTY
                run_truth.append(row)
            self.truth.append(run_truth)
        self._cache: dict[int, DatabaseTruth] = {}

    def subset(self, element_ids: Sequence[int] | np.ndarray) -> "EvalLayout":
        """The layout restricted to ``element_ids`` (local indices renumbered, ground truth
        filtered to the kept database elements). Used for smoke runs that see part of a set."""
        keep = np.zeros(len(self), dtype=bool)
        keep[np.asarray(element_ids, dtype=np.int64)] = True
        sel = np.flatnonzero(keep)
        new_local = np.full(len(self), -1, dtype=np.int64)
        db_maps = []
        for r in range(self.num_runs):
            db = self._db_elements[r]
            m = np.full(len(db), -1, dtype=np.int64)
            m[keep[db]] = np.arange(int(keep[db].sum()))
            new_local[db[keep[db]]] = m[keep[db]]
            db_maps.append(m)
            q = self._query_elements[r]
            new_local[q[keep[q]]] = np.arange(int(keep[q].sum()))
        truth = []
        for n in range(self.num_runs):
            rows = []
            for i in np.flatnonzero(keep[self._query_elements[n]]):
                row = []
                for m in range(self.num_runs):
                    t = db_maps[m][self.truth[n][i][m]] if m != n else _EMPTY
                    row.append(np.sort(t[t >= 0]) if m != n else _EMPTY)
                rows.append(row)
            truth.append(rows)
        return EvalLayout(
            self.run[sel],
            self.is_query[sel],
            new_local[sel],
            self.position[sel],
            [self.rel_path[i] for i in sel],
            truth,
            self.num_runs,
            check_truth=False,
        )

    # ------------------------------------------------------------------ construction

    @classmethod
    def from_pnv(
        cls, database_sets: Sequence[Mapping[Any, Any]], query_sets: Sequence[Mapping[Any, Any]]
    ) -> "EvalLayout":
        """Build from the contents of ``<loc>_evaluation_database.pickle`` / ``_query.pickle``.

        Args:
            database_sets: one dict per run, ``idx -> {'query': rel_path, 'northing': float, 'easting': float}``.
            query_sets: one dict per run, entries as above plus integer keys ``m`` (every other run)
                -> list of indices into ``database_sets[m]`` within 25 m. A key equal to the query's own
                run, if present, is ignored (the protocol never pairs a run with itself).

        Dict keys must be ``0..len-1`` in order (the original code indexes entries by key and embeds them
        in dict order). Elements are ordered run by run: database entries, then query entries.
        """
        if not isinstance(database_sets, Sequence) or not isinstance(query_sets, Sequence):
            raise ValueError("database_sets and query_sets must be lists with one dict per run")
        if len(database_sets) != len(query_sets):
            raise ValueError(f"{len(database_sets)} database runs but {len(query_sets)} query runs")
        num_runs = len(database_sets)
        run, is_query, local, pos, paths = [], [], [], [], []
        truth: list[list[list[Any]]] = []
        for r in range(num_runs):
            run_truth: list[list[Any]] = []
            for is_q, sets, what in ((False, database_sets, "database"), (True, query_sets, "query")):
                entries = sets[r]
                if not isinstance(entries, Mapping):
                    raise ValueError(f"{what} run {r}: expected a dict idx -> entry, got {type(entries).__name__}")
                keys = list(entries.keys())
                if keys != list(range(len(keys))):
                    bad = next(k for j, k in enumerate(keys + [None]) if j >= len(keys) or k != j)
                    raise ValueError(f"{what} run {r}: keys must be 0..{len(keys) - 1} in order, found key {bad!r}")
                for i, entry in entries.items():
                    where = f"{what} run {r}, index {i}"
                    if not isinstance(entry, Mapping):
                        raise ValueError(f"{where}: expected a dict entry, got {type(entry).__name__}")
                    for key in ("query", "northing", "easting"):
                        if key not in entry:
                            raise ValueError(f"{where}: missing key {key!r}")
                    if not isinstance(entry["query"], str):
                        raise ValueError(f"{where}: 'query' must be a str path, got {type(entry['query']).__name__}")
                    try:
                        northing, easting = float(entry["northing"]), float(entry["easting"])
                    except (TypeError, ValueError) as e:
                        raise ValueError(f"{where}: northing/easting must be numbers ({e})") from e
                    if not (math.isfinite(northing) and math.isfinite(easting)):
                        raise ValueError(f"{where}: northing/easting must be finite")
                    run.append(r)
                    is_query.append(is_q)
                    local.append(i)
                    pos.append((northing, easting))
                    paths.append(entry["query"])
                    if is_q:
                        extra = [k for k in entry if not isinstance(k, str) and k not in range(num_runs)]
                        if extra:
                            raise ValueError(f"{where}: key {extra[0]!r} is not a run index in [0, {num_runs})")
                        per_db: list[Any] = []
                        for m in range(num_runs):
                            if m == r:
                                per_db.append([])
                            elif m not in entry:
                                raise ValueError(f"{where}: missing the ground-truth key {m} (database run {m})")
                            else:
                                per_db.append(entry[m])
                        run_truth.append(per_db)
            truth.append(run_truth)
        return cls(
            np.asarray(run, dtype=np.int64),
            np.asarray(is_query, dtype=bool),
            np.asarray(local, dtype=np.int64),
            np.asarray(pos, dtype=np.float64).reshape(-1, 2),
            paths,
            truth,
            num_runs,
        )

    @classmethod
    def from_positions(
        cls,
        runs: np.ndarray,
        positions: np.ndarray,
        is_query: np.ndarray,
        radius: float = DEFAULT_RADIUS,
        rel_paths: Sequence[str] | None = None,
        num_runs: int | None = None,
    ) -> "EvalLayout":
        """Build from positions, with true neighbours within ``radius`` (inclusive) found by a KD-tree.

        Args:
            runs: (N,) int run of each element, >= 0.
            positions: (N, 2) float [northing, easting].
            is_query: (N,) bool, True for query entries.
            radius: true-neighbour radius (25 m in PointNetVLAD).
            rel_paths: N relative paths (default: empty strings).
            num_runs: number of runs R (default ``max(runs) + 1``; runs may be empty).

        Elements keep the given order; ``local_index`` numbers each run's database and query entries in
        order of appearance. Ground truth for query i of run n and database run m != n is every database
        entry of m within ``radius``.
        """
        runs_arr = np.asarray(runs)
        if runs_arr.ndim != 1 or (runs_arr.size and runs_arr.dtype.kind not in "iu"):
            raise ValueError(f"runs must be a 1-D integer array, got dtype {runs_arr.dtype}, shape {runs_arr.shape}")
        runs_arr = runs_arr.astype(np.int64)
        n = len(runs_arr)
        pos = np.asarray(positions, dtype=np.float64)
        pos = _as_positions(pos.reshape(0, 2) if n == 0 and pos.size == 0 else pos, "positions")
        q = np.asarray(is_query)
        if q.shape != (n,) or (n and q.dtype != bool):
            raise ValueError(f"is_query must be a ({n},) bool array, got dtype {q.dtype}, shape {q.shape}")
        if len(pos) != n:
            raise ValueError(f"positions has {len(pos)} rows for {n} run labels")
        if n and runs_arr.min() < 0:
            raise ValueError(f"run labels must be >= 0, got {runs_arr.min()}")
        num = int(runs_arr.max()) + 1 if n else 0
        if num_runs is not None:
            if num_runs < num:
                raise ValueError(f"num_runs={num_runs} but a run label is {num - 1}")
            num = int(num_runs)
        local = np.zeros(n, dtype=np.int64)
        for r in range(num):
            for flag in (False, True):
                ids = np.flatnonzero((runs_arr == r) & (q == flag))
                local[ids] = np.arange(len(ids))
        paths = [""] * n if rel_paths is None else list(rel_paths)
        q_ids = [np.flatnonzero((runs_arr == r) & q) for r in range(num)]
        all_q = np.concatenate(q_ids) if num else np.zeros(0, dtype=np.int64)
        starts = np.cumsum([0] + [len(ids) for ids in q_ids])
        truth: list[list[list[np.ndarray]]] = [[[_EMPTY] * num for _ in ids] for ids in q_ids]
        for m in range(num):  # one KD-tree per database run, queried with the queries of all runs
            db_ids = np.flatnonzero((runs_arr == m) & ~q)
            found = ground_truth_within(pos[db_ids], pos[all_q], radius)
            for qn in range(num):
                if qn != m:
                    for i in range(len(q_ids[qn])):
                        truth[qn][i][m] = found[starts[qn] + i]
        return cls(runs_arr, q, local, pos, paths, truth, num, check_truth=False)

    def to_pnv(self) -> tuple[list[dict[int, dict[Any, Any]]], list[dict[int, dict[Any, Any]]]]:
        """Export as PointNetVLAD evaluation-pickle contents ``(database_sets, query_sets)``.

        Query entries carry integer keys for every other run with their true neighbours as lists of int.
        ``EvalLayout.from_pnv(*layout.to_pnv())`` gives back this layout (in run-by-run order).
        """
        database_sets: list[dict[int, dict[Any, Any]]] = []
        query_sets: list[dict[int, dict[Any, Any]]] = []
        for r in range(self.num_runs):
            db: dict[int, dict[Any, Any]] = {}
            for i, e in enumerate(self._db_elements[r]):
                db[i] = {
                    "query": self.rel_path[e],
                    "northing": float(self.position[e, 0]),
                    "easting": float(self.position[e, 1]),
                }
            qs: dict[int, dict[Any, Any]] = {}
            for i, e in enumerate(self._query_elements[r]):
                entry: dict[Any, Any] = {
                    "query": self.rel_path[e],
                    "northing": float(self.position[e, 0]),
                    "easting": float(self.position[e, 1]),
                }
                for m in range(self.num_runs):
                    if m != r:
                        entry[m] = self.truth[r][i][m].tolist()
                qs[i] = entry
            database_sets.append(db)
            query_sets.append(qs)
        return database_sets, query_sets

    # ------------------------------------------------------------------ accessors

    def __len__(self) -> int:
        """Number of elements N."""
        return len(self.run)

    def num_db(self, run: int) -> int:
        """Number of database entries of ``run``."""
        return len(self._db_elements[run])

    def num_queries(self, run: int) -> int:
        """Number of query entries of ``run``."""
        return len(self._query_elements[run])

    def database_elements(self, run: int) -> np.ndarray:
        """(M,) element ids of the database of ``run``, in local order."""
        return self._db_elements[run]

    def query_elements(self, run: int) -> np.ndarray:
        """(Q,) element ids of the queries of ``run``, in local order."""
        return self._query_elements[run]

    def database_truth(self, m: int) -> DatabaseTruth:
        """Flat ground truth of database run ``m`` against the queries of all other runs (cached)."""
        cached = self._cache.get(m)
        if cached is not None:
            return cached
        n_db = self.num_db(m)
        elems, runs, keys = [], [], []
        row = 0
        for qn in range(self.num_runs):
            if qn == m:
                continue
            for i, e in enumerate(self._query_elements[qn]):
                t = self.truth[qn][i][m]
                if len(t):
                    elems.append(e)
                    runs.append(qn)
                    keys.append(row * n_db + t)
                    row += 1
        entry = DatabaseTruth(
            db_elements=self._db_elements[m],
            query_elements=np.asarray(elems, dtype=np.int64),
            query_runs=np.asarray(runs, dtype=np.int64),
            truth_keys=np.concatenate(keys) if keys else np.zeros(0, dtype=np.int64),
        )
        self._cache[m] = entry
        return entry


def _truth_array(value: Any, n: int, i: int, m: int, n_db: int) -> np.ndarray:
    """Validate one ground-truth list (query i of run n, database run m) into a sorted unique int64 array."""
    arr = np.asarray(value)
    where = f"query run {n}, index {i}, key {m}"
    if arr.size == 0:
        return np.zeros(0, dtype=np.int64)
    if arr.ndim != 1 or arr.dtype.kind not in "iu":
        raise ValueError(f"{where}: ground truth must be a flat list of int, got dtype {arr.dtype}, shape {arr.shape}")
    arr = np.unique(arr.astype(np.int64))
    if arr[0] < 0 or arr[-1] >= n_db:
        bad = arr[0] if arr[0] < 0 else arr[-1]
        raise ValueError(f"{where}: index {bad} is out of range for database run {m} ({n_db} entries)")
    return arr
