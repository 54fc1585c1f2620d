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

import os
import pickle
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from minklocpp.data.formats import DataFormatError, read_locations_csv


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


_SHIM_CLASSES = {
    ("datasets.oxford", "TrainingTuple"),
    ("datasets.base_datasets", "TrainingTuple"),
    ("minklocpp.data.tuples", "TrainingTuple"),
}


class _TupleUnpickler(pickle.Unpickler):
    """Maps the authors' ``TrainingTuple`` class paths to ours; everything else is numpy/builtins only."""

    _ALLOWED_PREFIXES = ("numpy", "builtins", "collections", "copyreg", "_codecs")

    def find_class(self, module: str, name: str):  # noqa: ANN201 - pickle API
        if (module, name) in _SHIM_CLASSES:
            return TrainingTuple
        if module.split(".")[0] in self._ALLOWED_PREFIXES:
            return super().find_class(module, name)
        raise pickle.UnpicklingError(f"refusing to load class {module}.{name} from a dataset pickle")


def load_pickle(path: str | os.PathLike) -> object:
    """Load a dataset pickle with the TrainingTuple shim (and nothing but numpy/builtins)."""
    path = Path(path)
    try:
        with open(path, "rb") as f:
            return _TupleUnpickler(f).load()
    except FileNotFoundError:
        raise DataFormatError(f"{path}: file not found") from None
    except (OSError, pickle.UnpicklingError, EOFError, AttributeError, ImportError) as e:
        raise DataFormatError(f"{path}: cannot unpickle ({e})") from e


def load_training_tuples(path: str | os.PathLike, root: str | os.PathLike | None = None) -> dict[int, TrainingTuple]:
    """Read a training/validation tuple pickle in either the MinkLoc++ or the PointNetVLAD format.

    For the PointNetVLAD dict format, ``non_negatives`` is the complement of ``negatives`` and the
    positions are looked up in the ``pointcloud_locations_*.csv`` next to each submap folder
    (``root`` is required then).
    """
    path = Path(path)
    obj = load_pickle(path)
    if not isinstance(obj, dict) or not obj:
        raise DataFormatError(f"{path}: expected a non-empty dict id -> tuple, got {type(obj).__name__}")
    first = next(iter(obj.values()))
    if isinstance(first, TrainingTuple):
        out = {}
        for k, t in obj.items():
            for attr in ("id", "timestamp", "rel_scan_filepath", "positives", "non_negatives"):
                if not hasattr(t, attr):
                    raise DataFormatError(f"{path}: tuple {k} has no field '{attr}'")
            pos = np.asarray(getattr(t, "position", np.full(2, np.nan)), dtype=np.float64)
            out[int(k)] = TrainingTuple(int(t.id), int(t.timestamp), str(t.rel_scan_filepath),
                                        np.sort(np.asarray(t.positives, dtype=np.int64)),
                                        np.sort(np.asarray(t.non_negatives, dtype=np.int64)), pos)
        _check_tuple_ids(path, out)
        return out
    if isinstance(first, dict):
        return _from_pnv_dict(path, obj, root)
    raise DataFormatError(f"{path}: unknown tuple element type {type(first).__name__}")


def _from_pnv_dict(path: Path, obj: dict, root: str | os.PathLike | None) -> dict[int, TrainingTuple]:
    n = len(obj)
    for k, v in obj.items():
        for key in ("query", "positives", "negatives"):
            if key not in v:
                raise DataFormatError(f"{path}: element {k} has no key '{key}' (PointNetVLAD format needs query, positives, negatives)")
    positions = _positions_from_csvs(path, [obj[k]["query"] for k in sorted(obj)], root)
    out = {}
    all_ids = np.arange(n, dtype=np.int64)
    for row, k in enumerate(sorted(obj)):
        v = obj[k]
        neg = np.asarray(v["negatives"], dtype=np.int64)
        non_neg = np.setdiff1d(all_ids, neg)
        rel = str(v["query"])
        out[int(k)] = TrainingTuple(int(k), int(Path(rel).stem), rel, np.sort(np.asarray(v["positives"], dtype=np.int64)),
                                    non_neg, positions[row])
    _check_tuple_ids(path, out)
    return out


def _positions_from_csvs(path: Path, rel_paths: list[str], root: str | os.PathLike | None) -> np.ndarray:
    if root is None:
        raise DataFormatError(f"{path}: PointNetVLAD-format tuples carry no positions; give the dataset root to read them from the CSVs")
    cache: dict[Path, dict[int, tuple[float, float]]] = {}
    out = np.zeros((len(rel_paths), 2))
    for i, rel in enumerate(rel_paths):
        folder = Path(root) / Path(rel).parent
        csv = folder.parent / f"pointcloud_locations_{folder.name.removeprefix('pointcloud_')}.csv"
        if csv not in cache:
            loc = read_locations_csv(csv)
            cache[csv] = {int(t): (n, e) for t, n, e in zip(loc.timestamps, loc.northing, loc.easting)}
        ts = int(Path(rel).stem)
        if ts not in cache[csv]:
            raise DataFormatError(f"{csv}: no row for timestamp {ts} referenced by {path}")
        out[i] = cache[csv][ts]
    return out


def _check_tuple_ids(path: Path, tuples: dict[int, TrainingTuple]) -> None:
    n = len(tuples)
    if sorted(tuples) != list(range(n)):
        raise DataFormatError(f"{path}: tuple ids are not consecutive 0..{n - 1}")
    for k, t in tuples.items():
        if t.id != k:
            raise DataFormatError(f"{path}: key {k} holds a tuple with id {t.id}")
        for name in ("positives", "non_negatives"):
            ids = getattr(t, name)
            if ids.size and (ids.min() < 0 or ids.max() >= n):
                raise DataFormatError(f"{path}: tuple {k} '{name}' references ids outside 0..{n - 1}")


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
        out[i] = TrainingTuple(i, int(timestamps[i]), rel_paths[i], p, np.asarray(sorted(non_neg[i]), dtype=np.int64), positions[i].copy())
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
        {i: {"query": rel, "northing": float(p[0]), "easting": float(p[1])} for i, (rel, p) in enumerate(zip(paths, np.asarray(pos).reshape(-1, 2)))}
        for paths, pos in database
    ]
    q_sets = [
        {i: {"query": rel, "northing": float(p[0]), "easting": float(p[1])} for i, (rel, p) in enumerate(zip(paths, np.asarray(pos).reshape(-1, 2)))}
        for paths, pos in queries
    ]
    for m, (_, db_pos) in enumerate(database):
        db_pos = np.asarray(db_pos, dtype=np.float64).reshape(-1, 2)
        tree = cKDTree(db_pos) if db_pos.shape[0] else None
        for n, (_, q_pos) in enumerate(queries):
            if m == n:
                continue
            q_pos = np.asarray(q_pos, dtype=np.float64).reshape(-1, 2)
            hits = tree.query_ball_point(q_pos, r=radius) if tree is not None and q_pos.shape[0] else [[] for _ in range(q_pos.shape[0])]
            for i, h in enumerate(hits):
                q_sets[n][i][m] = sorted(int(j) for j in h)
    return db_sets, q_sets


def load_evaluation_sets(database_path: str | os.PathLike, query_path: str | os.PathLike) -> tuple[list[dict], list[dict]]:
    """Read and check a pair of PointNetVLAD evaluation pickles."""
    db, q = load_pickle(database_path), load_pickle(query_path)
    for path, sets in ((database_path, db), (query_path, q)):
        if not isinstance(sets, list):
            raise DataFormatError(f"{path}: expected a list with one dict per run, got {type(sets).__name__}")
        for r, s in enumerate(sets):
            if not isinstance(s, dict):
                raise DataFormatError(f"{path}: run {r} is a {type(s).__name__}, expected a dict")
            for k, e in s.items():
                for key in ("query", "northing", "easting"):
                    if not isinstance(e, dict) or key not in e:
                        raise DataFormatError(f"{path}: run {r} element {k} has no key '{key}'")
    if len(db) != len(q):
        raise DataFormatError(f"{query_path}: {len(q)} runs, but {database_path} has {len(db)}")
    for n, s in enumerate(q):
        for k, e in s.items():
            for m in range(len(db)):
                if m == n:
                    continue
                if m not in e:
                    raise DataFormatError(f"{query_path}: run {n} query {k} has no key {m} (database indices of run {m})")
                bad = [j for j in e[m] if not 0 <= int(j) < len(db[m])]
                if bad:
                    raise DataFormatError(f"{query_path}: run {n} query {k} lists database indices {bad[:3]} outside run {m} (size {len(db[m])})")
    return db, q
