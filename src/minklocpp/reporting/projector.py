"""What TensorBoard's embedding projector shows of an evaluation set: which elements (all, or a subset chosen
by identity), one metadata row each (run, place, query or database, top-1 success) and a sprite cell each."""

from __future__ import annotations

import numpy as np

from minklocpp.data.datasets import element_key
from minklocpp.data.layout import EvalLayout
from minklocpp.reporting.maps import query_success
from minklocpp.reporting.retrievals import Retrievals
from minklocpp.reporting.thumbnails import ElementThumbnails

PLACE_M = 25.0
"""Side in metres of the square cells the ``place`` column names (the protocol's evaluation radius)."""
METADATA_HEADER = ["run", "role", "place", "northing", "easting", "top1", "file"]


def projector_elements(layout: EvalLayout, max_elements: int) -> np.ndarray:
    """Element ids shown: all when there are at most ``max_elements``, else the ``max_elements`` with the
    smallest CRC-32 of their submap path (the same ones in every run of the set); sorted."""
    n = len(layout)
    if n <= max_elements:
        return np.arange(n, dtype=np.int64)
    keys = np.array([element_key(p) for p in layout.rel_path], dtype=np.int64)
    return np.sort(np.lexsort((np.arange(n), keys))[: max(int(max_elements), 0)]).astype(np.int64)


def projector_metadata(layout: EvalLayout, retrievals: Retrievals | None, elements: np.ndarray) -> list[list[str]]:
    """One row per element (columns :data:`METADATA_HEADER`): ``place`` is the 25 m cell ``"<n>:<e>"`` of its
    position; ``top1`` the share of a query's evaluated database runs with a true top-1 (two decimals),
    ``-`` for a query never evaluated and ``database`` for database elements."""
    share = {}
    if retrievals is not None:
        q, s = query_success(retrievals)
        share = dict(zip(q.tolist(), s.tolist()))
    rows = []
    for e in elements.tolist():
        north, east = layout.position[e]
        query = bool(layout.is_query[e])
        top1 = (f"{share[e]:.2f}" if e in share else "-") if query else "database"
        rows.append(
            [
                str(int(layout.run[e])),
                "query" if query else "database",
                f"{int(np.floor(north / PLACE_M))}:{int(np.floor(east / PLACE_M))}",
                f"{north:.1f}",
                f"{east:.1f}",
                top1,
                layout.rel_path[e] or "-",
            ]
        )
    return rows


def sprite_cells(layout: EvalLayout, elements: np.ndarray, thumbs: ElementThumbnails, size: int) -> np.ndarray:
    """(len(elements), size, size, 3) uint8: the camera frame of each element, else its bird's-eye view."""
    out = np.empty((len(elements), size, size, 3), dtype=np.uint8)
    for i, e in enumerate(elements.tolist()):
        out[i] = thumbs.sprite_cell(layout.rel_path[e], size)
    return out
