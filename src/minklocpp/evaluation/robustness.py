"""Robustness evaluation: queries with degraded or missing sensor data against a clean database.

The fused descriptor needs both sensors. When every query lacks one modality, the model answers
with the other: the query's descriptor of the available branch against the database's descriptors
of the same branch (both are stored), and the result says which modality it used. A descriptor of a
missing modality is never used.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from minklocpp.data.layout import EvalLayout
from minklocpp.evaluation.protocol import RecallResult, evaluate


@dataclass
class RobustResult:
    """One descriptor's result under one corruption: ``used`` names the descriptor that answered
    (``fused`` normally, ``cloud`` / ``image`` for a fallback); ``result`` is None when it cannot answer."""

    result: RecallResult | None
    used: str | None

    def to_dict(self) -> dict:
        if self.result is None:
            return {"ar1": None, "ar1p": None, "used": None}
        return {
            "ar1": self.result.ar1,
            "ar1p": self.result.ar1p,
            "recall_at_n": list(map(float, self.result.recall_at_n)),
            "used": self.used,
        }


def fallback_descriptor(name: str, has_cloud: bool, has_image: bool, available: set[str]) -> str | None:
    """Which descriptor answers for ``name`` when the queries have (or lack) each sensor."""
    if name == "fused":
        if has_cloud and has_image:
            return "fused"
        if has_cloud and "cloud" in available:
            return "cloud"
        if has_image and "image" in available:
            return "image"
        return None
    if name == "cloud":
        return "cloud" if has_cloud else None
    if name == "image":
        return "image" if has_image else None
    raise KeyError(f"unknown descriptor name '{name}'")


def evaluate_corrupted(
    layout: EvalLayout,
    clean: dict[str, np.ndarray],
    corrupted_queries: dict[str, np.ndarray],
    has_cloud: np.ndarray,
    has_image: np.ndarray,
) -> dict[str, RobustResult]:
    """AR@1 / AR@1% per descriptor with corrupted queries and the clean database.

    Args:
        layout: the evaluation set.
        clean: name -> (N, D) clean descriptors of every element (layout order).
        corrupted_queries: name -> (Q, D) descriptors of the query elements (``layout.is_query`` order)
            computed from the corrupted inputs.
        has_cloud, has_image: (Q,) bool, whether each corrupted query still had the sensor's data.
    """
    q_idx = np.flatnonzero(layout.is_query)
    for flag, what in ((has_cloud, "has_cloud"), (has_image, "has_image")):
        if flag.shape != (q_idx.size,):
            raise ValueError(f"{what} must have one entry per query ({q_idx.size}), got {flag.shape}")
        if flag.any() and not flag.all():
            raise ValueError(f"{what}: some queries have the sensor and others do not; evaluate them as separate sets")
    with_cloud, with_image = bool(has_cloud.all()), bool(has_image.all())
    available = set(clean) & set(corrupted_queries)
    out = {}
    for name in clean:
        used = fallback_descriptor(name, with_cloud, with_image, available)
        if used is None or used not in available:
            out[name] = RobustResult(None, None)
            continue
        mixed = clean[used].copy()
        mixed[q_idx] = corrupted_queries[used]
        out[name] = RobustResult(evaluate(layout, mixed, name=f"{used} (corrupted queries)"), used)
    return out
