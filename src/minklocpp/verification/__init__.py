"""Geometric verification after retrieval: coarse BEV yaw search, fine registration (small_gicp), re-ranking and the
query's metric 6-DoF pose (docs/verification.md)."""

from minklocpp.verification.coarse import BevYawSearch, CoarseAlignment
from minklocpp.verification.fine import FineResult, SmallGicp
from minklocpp.verification.verifier import (
    PoseAnswer,
    PreparedCloud,
    Verification,
    Verifier,
    answer,
    rerank,
    rerank_scores,
)

__all__ = [
    "BevYawSearch",
    "CoarseAlignment",
    "FineResult",
    "PoseAnswer",
    "PreparedCloud",
    "SmallGicp",
    "Verification",
    "Verifier",
    "answer",
    "rerank",
    "rerank_scores",
]
