"""Place indexes on disk and localisation of new readings against them."""

from minklocpp.localization.index import ExactIndex, HNSWIndex, IndexMismatchError, IVFIndex, PlaceIndex
from minklocpp.localization.localizer import (
    Localization,
    Localizer,
    Match,
    QueryPipeline,
    model_fingerprint,
    read_query_cloud,
)

__all__ = [
    "ExactIndex",
    "HNSWIndex",
    "IVFIndex",
    "IndexMismatchError",
    "Localization",
    "Localizer",
    "Match",
    "PlaceIndex",
    "QueryPipeline",
    "model_fingerprint",
    "read_query_cloud",
]
