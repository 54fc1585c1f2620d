"""The conditions protocol (the paper's Tab. VII, RobotCar Seasons): queries of each condition localised
against one reference traversal.

A query is *localised* when the pose of its best database match (the top-1 by descriptor distance) lies within
``distance_m`` (5 m) and ``angle_deg`` (10 degrees) of the query's pose; beside it, Recall@1 under the usual
rule (the top-1 within ``recall_radius_m``, 25 m, of the query's recorded position). Both are reported per
descriptor and per condition, with the *oracle*: the database entry nearest to the query in position, scored by
the same criterion (what a perfect descriptor reaches with this database's sampling).

The split (which run is the database, which runs are which condition) and the poses come from
:mod:`minklocpp.data.conditions`; the ranking is the protocol's (:func:`minklocpp.evaluation.retrieval.retrieve`,
exact in float64 where float32 could swap the top-1) or a baseline's ``ranker``. Each query's *place* (for paired
statistics) is the ``place_m`` stretch of the reference trajectory its nearest database entry lies on.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from minklocpp.data.conditions import ConditionSplit, ElementPoses, run_of, split_by_condition, timestamp_of
from minklocpp.data.layout import EvalLayout, ground_truth_within
from minklocpp.evaluation.protocol import Ranker, check_finite_descriptors
from minklocpp.evaluation.retrieval import retrieve, true_neighbours

NIGHT = ("night", "night_headlights", "night_rain")
"""Conditions grouped as night in the table (the others are day), unless a config says otherwise."""


def heading_error_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Absolute difference of headings ``a`` and ``b`` (radians, any range), wrapped to [0, 180] degrees."""
    d = np.remainder(np.asarray(a, dtype=np.float64) - np.asarray(b, dtype=np.float64) + math.pi, 2 * math.pi) - math.pi
    return np.abs(np.degrees(d))


def localized(
    query_pos: np.ndarray,
    query_heading: np.ndarray,
    match_pos: np.ndarray,
    match_heading: np.ndarray,
    distance_m: float = 5.0,
    angle_deg: float = 10.0,
) -> np.ndarray:
    """(Q,) bool: the match's pose lies within ``distance_m`` (inclusive, positions (Q, 2) metres) and
    ``angle_deg`` (inclusive, headings (Q,) radians) of the query's."""
    dist = np.linalg.norm(np.asarray(query_pos, dtype=np.float64) - np.asarray(match_pos, dtype=np.float64), axis=1)
    return (dist <= distance_m) & (heading_error_deg(query_heading, match_heading) <= angle_deg)


def pose_truth(
    db_pos: np.ndarray,
    db_heading: np.ndarray,
    q_pos: np.ndarray,
    q_heading: np.ndarray,
    distance_m: float,
    angle_deg: float,
) -> list[np.ndarray]:
    """Per query, the sorted database indices whose pose satisfies :func:`localized`."""
    near = ground_truth_within(db_pos, q_pos, distance_m)
    return [n[heading_error_deg(db_heading[n], q_heading[i]) <= angle_deg] for i, n in enumerate(near)]


def truth_keys(truth: list[np.ndarray], n_db: int) -> np.ndarray:
    """Sorted keys ``row * n_db + index`` of :func:`minklocpp.evaluation.retrieval.retrieve`."""
    keys = [row * n_db + t for row, t in enumerate(truth) if len(t)]
    return np.concatenate(keys).astype(np.int64) if keys else np.zeros(0, dtype=np.int64)


def _bits(x: np.ndarray) -> str:
    return "".join("1" if v else "0" for v in x)


@dataclass
class ConditionsProtocol:
    """Per-condition localisation against a reference traversal (module docstring).

    Args:
        labels: which run is which condition and which is the database (``labels()`` -> ConditionLabels:
            :class:`~minklocpp.data.conditions.GeneratedConditions` or
            :class:`~minklocpp.data.conditions.RunConditions`).
        poses: the poses of the elements (``poses(layout)`` -> ElementPoses:
            :class:`~minklocpp.data.conditions.PoseFiles` or :class:`~minklocpp.data.conditions.TrajectoryHeadings`).
        distance_m, angle_deg: the localisation criterion (5 m and 10 degrees in the paper).
        recall_radius_m: the true-neighbour radius of the Recall@1 beside it (25 m).
        night: conditions shown in the table's night group (the others are day).
        place_m: length of the reference trajectory one place covers (paired statistics).
    """

    labels: Any
    poses: Any
    distance_m: float = 5.0
    angle_deg: float = 10.0
    recall_radius_m: float = 25.0
    night: list[str] = field(default_factory=lambda: list(NIGHT))
    place_m: float = 20.0

    def __post_init__(self) -> None:
        for key in ("distance_m", "recall_radius_m", "place_m"):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not v > 0:
                raise ValueError(f"eval.protocol.{key} must be a number > 0, got {v!r}")
        if (
            isinstance(self.angle_deg, bool)
            or not isinstance(self.angle_deg, (int, float))
            or not 0 < self.angle_deg <= 180
        ):
            raise ValueError(f"eval.protocol.angle_deg must lie in (0, 180], got {self.angle_deg!r}")
        if isinstance(self.night, str) or not all(isinstance(c, str) for c in self.night):
            raise ValueError(f"eval.protocol.night must be a list of condition names, got {self.night!r}")
        self.night = list(self.night)
        for key, method in (("labels", "labels"), ("poses", "poses")):
            if not callable(getattr(getattr(self, key), method, None)):
                raise ValueError(f"eval.protocol.{key}: {type(getattr(self, key)).__name__} has no {method}() method")

    def split(self, layout: EvalLayout) -> ConditionSplit:
        """The evaluation set split by condition (ValueError naming the config key when it cannot be)."""
        return split_by_condition(layout, self.labels.labels())

    def __call__(
        self, layout: EvalLayout, descriptors: Mapping[str, np.ndarray], rankers: Mapping[str, Ranker] | None = None
    ) -> dict[str, Any]:
        """Score every descriptor of ``descriptors`` (head -> (N, D), row e for element e of ``layout``).

        ``rankers``: head -> ``ranker(db_elements, query_elements, k)`` (database positions, best first) for a
        descriptor ranked by another distance than L2 (a training-free baseline); else L2 on the raw vectors.

        Returns:
            JSON-safe dict (docs/run_directory.md, ``conditions``): the protocol's settings, per condition its runs,
            query count, places and oracle, per head and condition the success rate and Recall@1 (%) with the
            per-query hits as '0'/'1' strings (``hits``: localised; ``recall_hits``: within the recall radius).
        """
        split = self.split(layout)
        poses: ElementPoses = self.poses.poses(layout)
        db = split.database
        db_pos, db_head = poses.position[db], poses.heading[db]
        places = self._places(layout, db, db_pos)
        tree = cKDTree(db_pos)
        conditions: dict[str, dict] = {}
        truth: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        for cond, q in split.queries.items():
            q_pos, q_head = poses.position[q], poses.heading[q]
            if not np.isfinite(q_head).all() or not np.isfinite(db_head).all():
                raise ValueError(f"eval.protocol.poses: some headings are not finite ({poses.source})")
            nearest = tree.query(q_pos)[1] if len(q) else np.zeros(0, dtype=np.int64)
            oracle = (
                localized(q_pos, q_head, db_pos[nearest], db_head[nearest], self.distance_m, self.angle_deg)
                if len(q)
                else np.zeros(0, bool)
            )
            n_db = len(db)
            pose_keys = truth_keys(pose_truth(db_pos, db_head, q_pos, q_head, self.distance_m, self.angle_deg), n_db)
            recall_keys = truth_keys(
                ground_truth_within(layout.position[db], layout.position[q], self.recall_radius_m), n_db
            )
            truth[cond] = (pose_keys, recall_keys)
            conditions[cond] = {
                "runs": list(split.runs[cond]),
                "group": "night" if cond in self.night else "day",
                "num_queries": int(len(q)),
                "oracle": _percent(oracle),
                "oracle_hits": _bits(oracle),
                "places": [int(p) for p in places[nearest]] if len(q) else [],
                "queries": [f"{run_of(layout.rel_path[e])}/{timestamp_of(layout.rel_path[e])}" for e in q],
            }
        heads: dict[str, dict] = {}
        for head, desc in descriptors.items():
            x = np.ascontiguousarray(np.asarray(desc), dtype=np.float64)
            if x.ndim != 2 or x.shape[0] != len(layout):
                raise ValueError(f"descriptors[{head!r}] must be ({len(layout)}, D), got shape {x.shape}")
            check_finite_descriptors(layout, x, head)
            ranker = (rankers or {}).get(head)
            heads[head] = {}
            for cond, q in split.queries.items():
                if not len(q):
                    heads[head][cond] = {"success": None, "recall_at_1": None, "hits": "", "recall_hits": ""}
                    continue
                pose_keys, recall_keys = truth[cond]
                if ranker is None:
                    ranks, hits = retrieve(x[db], x[q], 1, pose_keys)
                    _, recall = retrieve(x[db], x[q], 1, recall_keys)
                else:
                    ranks = np.asarray(ranker(db, q, 1), dtype=np.int64).reshape(len(q), 1)
                    rows = np.arange(len(q), dtype=np.int64)
                    hits, recall = (true_neighbours(ranks, rows, len(db), k) for k in (pose_keys, recall_keys))
                heads[head][cond] = {
                    "success": _percent(hits[:, 0]),
                    "recall_at_1": _percent(recall[:, 0]),
                    "hits": _bits(hits[:, 0]),
                    "recall_hits": _bits(recall[:, 0]),
                }
        return {
            "reference": split.reference,
            "database": int(len(db)),
            "distance_m": float(self.distance_m),
            "angle_deg": float(self.angle_deg),
            "recall_radius_m": float(self.recall_radius_m),
            "place_m": float(self.place_m),
            "poses": poses.source,
            "unlabelled": list(split.unlabelled),
            "conditions": conditions,
            "heads": heads,
        }

    def _places(self, layout: EvalLayout, db: np.ndarray, db_pos: np.ndarray) -> np.ndarray:
        """(M,) place of each database entry: the ``place_m`` stretch of the reference trajectory (in time order)."""
        order = np.argsort([timestamp_of(layout.rel_path[e]) for e in db], kind="stable")
        arc = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(db_pos[order], axis=0), axis=1))]
        out = np.empty(len(db), dtype=np.int64)
        out[order] = np.floor(arc / self.place_m).astype(np.int64)
        return out


def _percent(x: np.ndarray) -> float | None:
    return 100.0 * float(np.mean(x)) if len(x) else None
