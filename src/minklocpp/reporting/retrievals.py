"""What each query retrieved, from descriptors alone: the top-k database elements of every evaluated
(database run, query) pair of the PointNetVLAD protocol, ranked as the protocol ranks them
(:func:`minklocpp.evaluation.retrieval.retrieve`), so top-1 here is top-1 in ``results.json``'s ``pair_top1``.

The galleries (:mod:`minklocpp.reporting.gallery`), the failure maps (:mod:`minklocpp.reporting.maps`) and the
TensorBoard callback (:mod:`minklocpp.training.views`) draw from it; it reads ``descriptors.npz`` of old runs
as well as the descriptors of a running validation.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from minklocpp.data.datasets import element_key
from minklocpp.data.layout import DEFAULT_RADIUS, EvalLayout
from minklocpp.evaluation.retrieval import retrieve
from minklocpp.heads import HEADS
from minklocpp.run_dir import RunDir

GALLERY_DEPTH = 5
"""Retrieved elements shown per query (top-5)."""


@dataclass(frozen=True)
class Retrievals:
    """The top-k of one head for every evaluated (database run m, query) pair, P pairs in all, in the
    protocol's order (database run outer, then the queries of the other runs in layout order).

    Attributes:
        query: (P,) int64 element ids (layout rows) of the queries.
        database_run: (P,) int64 database run m of each pair.
        neighbours: (P, k) int64 element ids retrieved from the database of m, best first.
        distances: (P, k) float64 Euclidean descriptor distances of those.
        correct: (P, k) bool, True where the retrieved element is a true neighbour (within the radius).
    """

    query: np.ndarray
    database_run: np.ndarray
    neighbours: np.ndarray
    distances: np.ndarray
    correct: np.ndarray

    def __len__(self) -> int:
        return len(self.query)

    @property
    def top1(self) -> np.ndarray:
        """(P,) bool: the first retrieved element is a true neighbour."""
        return self.correct[:, 0]

    def rows_of(self, query: int) -> np.ndarray:
        """Indices into the P pairs of one query element (one per database run it was evaluated against)."""
        return np.flatnonzero(self.query == int(query))


def compute_retrievals(layout: EvalLayout, descriptors: np.ndarray, k: int = GALLERY_DEPTH) -> Retrievals:
    """Top-``k`` of every evaluated pair for one head's (N, D) ``descriptors`` (rows = layout elements).

    A database with fewer than ``k`` elements is searched in full; its missing ranks are -1, distance inf.
    """
    x = np.ascontiguousarray(np.asarray(descriptors), dtype=np.float64)
    if x.ndim != 2 or len(x) != len(layout):
        raise ValueError(f"descriptors must be ({len(layout)}, D), got shape {x.shape}")
    if k < 1:
        raise ValueError(f"k must be >= 1, got {k}")
    parts: list[tuple[np.ndarray, ...]] = []
    for m in range(layout.num_runs):
        info = layout.database_truth(m)
        n_db = len(info.db_elements)
        if n_db == 0 or len(info.query_elements) == 0:
            continue
        depth = min(k, n_db)
        ranks, hits = retrieve(x[info.db_elements], x[info.query_elements], depth, info.truth_keys)
        elems = info.db_elements[ranks]  # (Q, depth) element ids
        dist = np.sqrt(np.square(x[elems] - x[info.query_elements][:, None, :]).sum(axis=-1))
        if depth < k:
            pad = k - depth
            elems = np.pad(elems, ((0, 0), (0, pad)), constant_values=-1)
            dist = np.pad(dist, ((0, 0), (0, pad)), constant_values=np.inf)
            hits = np.pad(hits, ((0, 0), (0, pad)), constant_values=False)
        parts.append((info.query_elements, np.full(len(elems), m, dtype=np.int64), elems, dist, hits))
    if not parts:
        empty = np.zeros(0, dtype=np.int64)
        return Retrievals(empty, empty, np.zeros((0, k), np.int64), np.zeros((0, k)), np.zeros((0, k), bool))
    cols = [np.concatenate([p[i] for p in parts]) for i in range(5)]
    return Retrievals(cols[0].astype(np.int64), cols[1], cols[2].astype(np.int64), cols[3], cols[4].astype(bool))


def macro_ar1(layout: EvalLayout, retrievals: Retrievals) -> float:
    """AR@1 in % as the protocol averages it: the mean over (database, query run) pairs of the top-1 rate."""
    runs = layout.run[retrievals.query]
    rates = [
        retrievals.top1[(retrievals.database_run == m) & (runs == n)].mean()
        for m in range(layout.num_runs)
        for n in range(layout.num_runs)
        if m != n and ((retrievals.database_run == m) & (runs == n)).any()
    ]
    return float(100.0 * np.mean(rates)) if rates else float("nan")


def gallery_queries(layout: EvalLayout, retrievals: Retrievals, n: int) -> np.ndarray:
    """``n`` evaluated query elements chosen by their identity (the CRC-32 of the submap's relative path,
    smallest first): the same queries in every epoch and every run on the same evaluation set."""
    evaluated = np.unique(retrievals.query)
    keys = np.array([element_key(layout.rel_path[e]) for e in evaluated], dtype=np.int64)
    order = np.lexsort((evaluated, keys))
    return evaluated[order[: max(int(n), 0)]]


def gallery_row(layout: EvalLayout, retrievals: Retrievals, query: int) -> int:
    """The pair a gallery shows for ``query`` (an index into the P pairs): against the database of the next
    run after the query's own (run n + 1, n + 2, ... cyclically) that holds a true neighbour of it. The choice
    depends on the ground truth only, so every head of a run shows the same database."""
    rows = retrievals.rows_of(query)
    if not len(rows):
        raise ValueError(f"element {query} ({layout.rel_path[query]}) is not an evaluated query")
    own, r = int(layout.run[query]), layout.num_runs
    order = (retrievals.database_run[rows] - own) % r
    return int(rows[np.argmin(order)])


def top1_wrong(layout: EvalLayout, retrievals: Retrievals, queries: np.ndarray) -> np.ndarray:
    """(len(queries),) bool: the top-1 of each query's gallery pair (:func:`gallery_row`) is wrong."""
    return np.array([not retrievals.top1[gallery_row(layout, retrievals, int(q))] for q in queries], dtype=bool)


# --------------------------------------------------------------------------- descriptors.npz of a run


@dataclass
class RunDescriptors:
    """descriptors.npz of one run: the layout of its evaluated set and the descriptors per head."""

    layout: EvalLayout
    descriptors: dict[str, np.ndarray]

    @property
    def heads(self) -> list[str]:
        return [h for h in HEADS if h in self.descriptors]


def load_run_descriptors(
    path: str | Path, radius: float = DEFAULT_RADIUS, dataset_layouts: Mapping[str, EvalLayout] | None = None
) -> RunDescriptors:
    """Read ``<run>/descriptors.npz`` (or the file itself). Its layout is the dataset's evaluation set whose
    elements it lists in the same order, when ``dataset_layouts`` holds one (its ground truth exactly), else
    rebuilt from the stored positions with true neighbours within ``radius`` metres.

    Raises:
        FileNotFoundError: no descriptors.npz; ValueError: a file without the arrays of docs/run_directory.md.
    """
    p = Path(path)
    f = p / RunDir.DESCRIPTORS if p.is_dir() else p
    if not f.is_file():
        raise FileNotFoundError(f"{f}: no descriptors.npz (the run was not tested, or it predates the file)")
    with np.load(f, allow_pickle=False) as d:
        arrays = {k: d[k] for k in d.files}
    missing = [k for k in ("run", "is_query", "position") if k not in arrays]
    if missing:
        raise ValueError(f"{f}: lacks the arrays {missing} (see docs/run_directory.md)")
    heads = {h: arrays[h] for h in HEADS if h in arrays}
    if not heads:
        raise ValueError(f"{f}: holds no descriptor ({', '.join(HEADS)})")
    rel = [str(s) for s in arrays["rel_path"]] if "rel_path" in arrays else None
    layout = None
    for candidate in (dataset_layouts or {}).values():
        if (
            rel is not None
            and candidate.rel_path == rel
            and np.array_equal(candidate.is_query, arrays["is_query"])
            and np.array_equal(candidate.run, arrays["run"])
        ):
            layout = candidate
            break
    if layout is None:
        layout = EvalLayout.from_positions(
            arrays["run"].astype(np.int64),
            arrays["position"],
            arrays["is_query"].astype(bool),
            radius=radius,
            rel_paths=rel,
        )
    return RunDescriptors(layout, heads)
