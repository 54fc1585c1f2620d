"""Verification of a localisation: the matches of :meth:`~minklocpp.localization.Localizer.localize` registered
onto the query, re-ranked, and the query's pose in the map frame with its confidence (or why there is none).

What it needs beside the index: the database submaps (``cloud_root``: where the index's relative paths start,
recorded by ``src/index.py``) with their metric files (:mod:`minklocpp.data.metric`), and the query's own way back
to metres (its row in a metric file beside it, or a stated nominal scale). A match or a query without them is
left unverified.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from minklocpp.data.conditions import timestamp_of
from minklocpp.data.formats import DataFormatError, read_cloud_bin
from minklocpp.data.metric import METRIC_CSV, MetricFiles, SubmapMetric, read_metric_csv
from minklocpp.verification import PoseAnswer, Verification, Verifier, answer, verify_candidates
from minklocpp.verification.se3 import world_pose, yaw_of


def query_metric(path: str | os.PathLike, nominal_scale: float | None = None) -> SubmapMetric | None:
    """The query's metric row: from the metric file of its run (``<run>/<folder>/<timestamp>.bin`` beside
    ``<run>/pointcloud_metric_20m.csv``), else ``nominal_scale`` metres per unit (centroid at the origin, negated,
    flagged nominal), else None."""
    path = Path(path)
    table_path = path.parent.parent / METRIC_CSV
    if table_path.is_file():
        try:
            ts = timestamp_of(path.name)
        except DataFormatError:
            ts = None
        table = read_metric_csv(table_path)
        hit = np.flatnonzero(table.timestamps == ts) if ts is not None else []
        if len(hit):
            return table.row(int(hit[0]))
    if nominal_scale is not None:
        return SubmapMetric(0.0, 0.0, 0.0, np.zeros(3), float(nominal_scale), True, nominal=True)
    return None


@dataclass(frozen=True)
class VerifiedPose:
    """:class:`~minklocpp.verification.PoseAnswer` with the pose as the suite prints it: ``northing``, ``easting``,
    ``heading_deg`` (counter-clockwise from east) and ``z`` (None when unverified), and the matches' reasons."""

    answer: PoseAnswer
    northing: float | None
    easting: float | None
    heading_deg: float | None
    z: float | None
    reasons: list[str]

    def to_dict(self) -> dict:
        a = self.answer
        return {
            "verified": a.verified,
            "confidence": a.confidence,
            "reason": a.reason,
            "candidate_rank": a.candidate + 1,
            "reranked": [int(i) + 1 for i in a.order],
            "northing": self.northing,
            "easting": self.easting,
            "heading_deg": self.heading_deg,
            "z": self.z,
            "pose": None if a.pose is None else a.pose.tolist(),
            "match_reasons": self.reasons,
        }


def verify_matches(
    matches: list,
    cloud: np.ndarray,
    query: SubmapMetric | None,
    cloud_root: str | os.PathLike,
    verifier: Verifier | None = None,
    distance_weight: float = 1.0,
    max_distance_ratio: float = 1.3,
) -> VerifiedPose:
    """Register the normalised query ``cloud`` (N, 3) onto each match (``rel_path``, ``distance``) under
    ``cloud_root`` and answer with the re-ranked best verified one."""
    verifier = verifier or Verifier()
    rels = [m.rel_path for m in matches]
    try:
        rows = MetricFiles(str(cloud_root)).rows(rels)
    except DataFormatError:
        rows = [None] * len(rels)  # no metric files beside the database: every match unverified
    q = None if query is None else verifier.prepare_query(query.to_metric(cloud))
    poses = [None if row is None else world_pose(row.northing, row.easting, row.heading) for row in rows]

    def one(i: int) -> Verification:
        path = Path(cloud_root) / rels[i]
        row = rows[i]
        ok = row is not None and path.is_file()
        return verifier.verify(q, verifier.prepare_candidate(row.to_metric(read_cloud_bin(path, None))) if ok else None)

    distances = np.array([m.distance for m in matches], dtype=np.float64)
    vers = verify_candidates(one, distances, distance_weight, max_distance_ratio)  # skips what cannot change it
    ans = answer(poses, vers, distances, distance_weight, max_distance_ratio)
    reasons = [v.reason or "verified" for v in vers]
    if ans.pose is None:
        return VerifiedPose(ans, None, None, None, None, reasons)
    T = ans.pose
    return VerifiedPose(ans, float(T[1, 3]), float(T[0, 3]), float(np.degrees(yaw_of(T))), float(T[2, 3]), reasons)
