"""Training tuples and evaluation sets: the pickled files of MinkLoc++ and PointNetVLAD.

Two training-tuple formats are read:

* MinkLoc++ / MinkLoc3D: ``Dict[int, TrainingTuple]`` pickles of the class
  ``datasets.oxford.TrainingTuple`` (``datasets.base_datasets`` in MinkLoc3Dv2), loaded through a
  class-path shim so the authors' code is not needed;
* PointNetVLAD: ``{i: {'query': rel_path, 'positives': [...], 'negatives': [...]}}``.

Evaluation sets are always the PointNetVLAD format: a list with one dict per run,
``idx -> {'query': rel_path, 'northing': float, 'easting': float}``; query dicts additionally
map every other run index ``m`` to the database indices of run ``m`` within 25 m.
"""

from __future__ import annotations

import logging
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from minklocpp.data.formats import DataFormatError, read_locations_csv, read_pickle

log = logging.getLogger(__name__)


@dataclass
class TrainingTuple:
    """One training/validation element (same fields as the authors' ``datasets.oxford.TrainingTuple``).

    Attributes:
        id: element index, consecutive from 0.
        timestamp: LiDAR timestamp (the .bin file stem).
        rel_scan_filepath: path of the .bin relative to the dataset root.
        positives: sorted int64 ids within the positive radius (10 m), never ``id`` itself.
        non_negatives: sorted int64 ids within the negative radius (50 m), ``id`` included.
        position: (2,) float64 [northing, easting].
    """

    id: int
    timestamp: int
    rel_scan_filepath: str
    positives: np.ndarray
    non_negatives: np.ndarray
    position: np.ndarray = field(default_factory=lambda: np.full(2, np.nan))


# the authors' record class paths (MinkLoc++ / MinkLoc3D, MinkLoc3Dv2) and ours, all read as ours
TUPLE_CLASSES: dict[tuple[str, str], type] = {
    ("datasets.oxford", "TrainingTuple"): TrainingTuple,
    ("datasets.base_datasets", "TrainingTuple"): TrainingTuple,
    ("minklocpp.data.tuples", "TrainingTuple"): TrainingTuple,
}


def load_pickle(path: str | os.PathLike) -> object:
    """Load a dataset pickle (tuples, evaluation sets) through the restricted unpickler: plain data,
    numpy arrays and the ``TrainingTuple`` shim, nothing that can run code (:func:`read_pickle`)."""
    return read_pickle(path, TUPLE_CLASSES)


def load_training_tuples(path: str | os.PathLike, root: str | os.PathLike | None = None) -> dict[int, TrainingTuple]:
    """Read a training/validation tuple pickle in either the MinkLoc++ or the PointNetVLAD format.

    Keys must be the ids 0..N-1. A dict stored in another key order (e.g. 2, 0, 1) is returned in key
    order (element ``i`` of ``values()`` is tuple ``i``, as the masks assume), with a warning naming
    the file. For the PointNetVLAD dict format, ``non_negatives`` is the complement of ``negatives``
    and the positions are looked up in the ``pointcloud_locations_*.csv`` next to each submap folder
    (``root`` is required then).
    """
    path = Path(path)
    obj = load_pickle(path)
    if not isinstance(obj, dict) or not obj:
        raise DataFormatError(f"{path}: expected a non-empty dict id -> tuple, got {type(obj).__name__}")
    bad_keys = [k for k in obj if not isinstance(k, (int, np.integer)) or isinstance(k, bool)]
    if bad_keys:
        raise DataFormatError(f"{path}: tuple keys must be integer ids 0..{len(obj) - 1}, found key {bad_keys[0]!r}")
    keys = [int(k) for k in obj]
    if keys != sorted(keys):
        log.warning(
            "%s: tuple keys are stored in the order %s..., not 0..%d; reading them in id order",
            path,
            keys[:3],
            len(keys) - 1,
        )
    first = next(iter(obj.values()))
    if isinstance(first, TrainingTuple):
        out = {}
        for k in sorted(obj, key=int):
            t = obj[k]
            if not isinstance(t, TrainingTuple):
                raise DataFormatError(f"{path}: tuple {k} is a {type(t).__name__}, the others are TrainingTuple")
            for attr in ("id", "timestamp", "rel_scan_filepath", "positives", "non_negatives"):
                if not hasattr(t, attr):
                    raise DataFormatError(f"{path}: tuple {k} has no field '{attr}'")
            pos = np.asarray(getattr(t, "position", np.full(2, np.nan)), dtype=np.float64)
            try:
                out[int(k)] = TrainingTuple(
                    int(t.id),
                    int(t.timestamp),
                    str(t.rel_scan_filepath),
                    np.sort(np.asarray(t.positives, dtype=np.int64)),
                    np.sort(np.asarray(t.non_negatives, dtype=np.int64)),
                    pos,
                )
            except (TypeError, ValueError) as e:
                raise DataFormatError(f"{path}: tuple {k} has a field of the wrong type ({e})") from None
        check_training_tuples(out, path)
        return out
    if isinstance(first, dict):
        return _from_pnv_dict(path, obj, root)
    raise DataFormatError(f"{path}: unknown tuple element type {type(first).__name__}")


def _from_pnv_dict(path: Path, obj: dict, root: str | os.PathLike | None) -> dict[int, TrainingTuple]:
    n = len(obj)
    for k, v in obj.items():
        if not isinstance(v, dict):
            raise DataFormatError(f"{path}: element {k} is a {type(v).__name__}, the others are dicts")
        for key in ("query", "positives", "negatives"):
            if key not in v:
                raise DataFormatError(
                    f"{path}: element {k} has no key '{key}' (PointNetVLAD format needs query, positives, negatives)"
                )
    positions = _positions_from_csvs(path, [obj[k]["query"] for k in sorted(obj)], root)
    out = {}
    all_ids = np.arange(n, dtype=np.int64)
    for row, k in enumerate(sorted(obj)):
        v = obj[k]
        neg = np.asarray(v["negatives"], dtype=np.int64)
        non_neg = np.setdiff1d(all_ids, neg)
        rel = str(v["query"])
        out[int(k)] = TrainingTuple(
            int(k),
            int(Path(rel).stem),
            rel,
            np.sort(np.asarray(v["positives"], dtype=np.int64)),
            non_neg,
            positions[row],
        )
    check_training_tuples(out, path)
    return out


def _positions_from_csvs(path: Path, rel_paths: list[str], root: str | os.PathLike | None) -> np.ndarray:
    if root is None:
        raise DataFormatError(
            f"{path}: PointNetVLAD-format tuples carry no positions; give the dataset root to read them from the CSVs"
        )
    cache: dict[Path, dict[int, tuple[float, float]]] = {}
    out = np.zeros((len(rel_paths), 2))
    for i, rel in enumerate(rel_paths):
        folder = Path(root) / Path(rel).parent
        csv = folder.parent / f"pointcloud_locations_{folder.name.removeprefix('pointcloud_')}.csv"
        if not csv.is_file():  # the in-house datasets: pointcloud_25m_25/ beside pointcloud_centroids_25.csv
            centroids = folder.parent / f"pointcloud_centroids_{folder.name.rsplit('_', 1)[-1]}.csv"
            csv = centroids if centroids.is_file() else csv
        if csv not in cache:
            loc = read_locations_csv(csv)
            cache[csv] = {int(t): (n, e) for t, n, e in zip(loc.timestamps, loc.northing, loc.easting)}
        ts = int(Path(rel).stem)
        if ts not in cache[csv]:
            raise DataFormatError(f"{csv}: no row for timestamp {ts} referenced by {path}")
        out[i] = cache[csv][ts]
    return out


def check_training_tuples(tuples: dict[int, TrainingTuple], where: str | os.PathLike) -> None:
    """Raise DataFormatError naming ``where`` unless ``tuples`` are keyed 0..N-1 in order, each key
    holds the tuple of that id and every positive / non-negative id is in range."""
    n = len(tuples)
    if list(tuples) != list(range(n)):
        raise DataFormatError(f"{where}: tuple ids are not consecutive 0..{n - 1}")
    for k, t in tuples.items():
        if t.id != k:
            raise DataFormatError(f"{where}: key {k} holds a tuple with id {t.id}")
        for name in ("positives", "non_negatives"):
            ids = getattr(t, name)
            if ids.size and (ids.min() < 0 or ids.max() >= n):
                raise DataFormatError(f"{where}: tuple {k} '{name}' references ids outside 0..{n - 1}")


def build_training_tuples(
    rel_paths: list[str],
    timestamps: np.ndarray,
    positions: np.ndarray,
    positive_radius: float = 10.0,
    negative_radius: float = 50.0,
) -> dict[int, TrainingTuple]:
    """Tuples for elements with (N, 2) ``positions``: positives within ``positive_radius`` (self
    excluded), non-negatives within ``negative_radius`` (self included), both sorted."""
    if not 0 < positive_radius <= negative_radius:
        raise ValueError(f"need 0 < positive_radius ({positive_radius}) <= negative_radius ({negative_radius})")
    positions = np.asarray(positions, dtype=np.float64).reshape(-1, 2)
    tree = cKDTree(positions)
    pos = tree.query_ball_point(positions, r=positive_radius)
    non_neg = tree.query_ball_point(positions, r=negative_radius)
    out = {}
    for i in range(positions.shape[0]):
        p = np.asarray(sorted(j for j in pos[i] if j != i), dtype=np.int64)
        out[i] = TrainingTuple(
            i, int(timestamps[i]), rel_paths[i], p, np.asarray(sorted(non_neg[i]), dtype=np.int64), positions[i].copy()
        )
    return out


def build_evaluation_sets(
    database: list[tuple[list[str], np.ndarray]],
    queries: list[tuple[list[str], np.ndarray]],
    radius: float = 25.0,
) -> tuple[list[dict], list[dict]]:
    """PointNetVLAD evaluation sets.

    Args:
        database, queries: per run, (rel_paths, positions (N, 2)).
        radius: true-neighbour radius in metres.

    Returns:
        ``(database_sets, query_sets)``; ``query_sets[n][i][m]`` = sorted database indices of run m
        within ``radius`` of query i of run n, for every m != n.
    """
    if len(database) != len(queries):
        raise ValueError("database and queries must list the same runs")
    db_sets = [
        {
            i: {"query": rel, "northing": float(p[0]), "easting": float(p[1])}
            for i, (rel, p) in enumerate(zip(paths, np.asarray(pos).reshape(-1, 2)))
        }
        for paths, pos in database
    ]
    q_sets = [
        {
            i: {"query": rel, "northing": float(p[0]), "easting": float(p[1])}
            for i, (rel, p) in enumerate(zip(paths, np.asarray(pos).reshape(-1, 2)))
        }
        for paths, pos in queries
    ]
    for m, (_, db_pos) in enumerate(database):
        db_pos = np.asarray(db_pos, dtype=np.float64).reshape(-1, 2)
        tree = cKDTree(db_pos) if db_pos.shape[0] else None
        for n, (_, q_pos) in enumerate(queries):
            if m == n:
                continue
            q_pos = np.asarray(q_pos, dtype=np.float64).reshape(-1, 2)
            hits = (
                tree.query_ball_point(q_pos, r=radius)
                if tree is not None and q_pos.shape[0]
                else [[] for _ in range(q_pos.shape[0])]
            )
            for i, h in enumerate(hits):
                q_sets[n][i][m] = sorted(int(j) for j in h)
    return db_sets, q_sets


def load_evaluation_sets(
    database_path: str | os.PathLike, query_path: str | os.PathLike
) -> tuple[list[dict], list[dict]]:
    """Read and check a pair of PointNetVLAD evaluation pickles (:func:`check_evaluation_sets`)."""
    db, q = load_pickle(database_path), load_pickle(query_path)
    check_evaluation_sets(db, q, database_path, query_path)
    return db, q


def check_evaluation_sets(
    db: object, q: object, database_where: str | os.PathLike, query_where: str | os.PathLike
) -> None:
    """Check evaluation sets the way the protocol (:meth:`EvalLayout.from_pnv`) reads them, naming
    the file (``database_where`` / ``query_where``), the run and the key of the first problem.

    Both are lists with one dict per run, keyed 0..N-1 in that order; each entry has a ``query`` path
    (str) and finite ``northing`` / ``easting``; each query entry maps every other run ``m`` to a list
    of integer indices into the database of run ``m``, and has no integer key that is not a run.
    """
    for where, sets in ((database_where, db), (query_where, q)):
        if not isinstance(sets, list):
            raise DataFormatError(f"{where}: expected a list with one dict per run, got {type(sets).__name__}")
        for r, s in enumerate(sets):
            if not isinstance(s, dict):
                raise DataFormatError(f"{where}: run {r} is a {type(s).__name__}, expected a dict")
            for j, k in enumerate(s):
                if k != j or isinstance(k, bool):
                    raise DataFormatError(
                        f"{where}: run {r}: keys must be 0..{len(s) - 1} in order, found key {k!r} at position {j}"
                    )
            for k, e in s.items():
                if not isinstance(e, dict):
                    raise DataFormatError(f"{where}: run {r} element {k} is a {type(e).__name__}, expected a dict")
                for key in ("query", "northing", "easting"):
                    if key not in e:
                        raise DataFormatError(f"{where}: run {r} element {k} has no key '{key}'")
                if not isinstance(e["query"], str):
                    raise DataFormatError(
                        f"{where}: run {r} element {k}: 'query' must be a relative path (str), got "
                        f"{type(e['query']).__name__}"
                    )
                try:
                    ok = math.isfinite(float(e["northing"])) and math.isfinite(float(e["easting"]))
                except (TypeError, ValueError):
                    ok = False
                if not ok:
                    raise DataFormatError(f"{where}: run {r} element {k}: northing / easting must be finite numbers")
    if len(db) != len(q):
        raise DataFormatError(f"{query_where}: {len(q)} runs, but {database_where} has {len(db)}")
    num_runs = len(db)
    for n, s in enumerate(q):
        for k, e in s.items():
            extra = [
                m
                for m in e
                if not isinstance(m, str) and (not isinstance(m, (int, np.integer)) or not 0 <= m < num_runs)
            ]
            if extra:
                raise DataFormatError(
                    f"{query_where}: run {n} query {k}: key {extra[0]!r} is not a run index in 0..{num_runs - 1}"
                )
            for m in range(num_runs):
                if m == n:
                    continue
                if m not in e:
                    raise DataFormatError(
                        f"{query_where}: run {n} query {k} has no key {m} (database indices of run {m})"
                    )
                try:
                    ids = [int(j) for j in e[m]]
                    if any(j != float(x) for j, x in zip(ids, e[m])):
                        raise ValueError("not integers")
                except (TypeError, ValueError):
                    raise DataFormatError(
                        f"{query_where}: run {n} query {k} key {m}: expected a list of database indices, got "
                        f"{e[m]!r:.60}"
                    ) from None
                bad = [j for j in ids if not 0 <= j < len(db[m])]
                if bad:
                    raise DataFormatError(
                        f"{query_where}: run {n} query {k} lists database indices {bad[:3]} outside run {m} (size "
                        f"{len(db[m])})"
                    )
