"""Geometric verification after retrieval: coarse BEV yaw search, fine registration (small_gicp), re-ranking and the
query's metric 6-DoF pose (docs/verification.md)."""

from minklocpp.verification.coarse import BevCloud, BevYawSearch, CoarseAlignment
from minklocpp.verification.fine import FineResult, GicpCloud, GicpStage, SmallGicp
from minklocpp.verification.verifier import (
    PoseAnswer,
    PreparedCloud,
    Verification,
    Verifier,
    answer,
    rerank,
    rerank_scores,
    verify_candidates,
    within_distance_gate,
)

__all__ = [
    "BevCloud",
    "BevYawSearch",
    "CoarseAlignment",
    "FineResult",
    "GicpCloud",
    "GicpStage",
    "PoseAnswer",
    "PreparedCloud",
    "SmallGicp",
    "Verification",
    "Verifier",
    "answer",
    "rerank",
    "rerank_scores",
    "verify_candidates",
    "within_distance_gate",
]
