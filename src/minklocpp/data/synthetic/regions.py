"""Square regions that split the route into training, validation and test areas (PointNetVLAD style).

A box is ``(northing_centre, easting_centre, half_size_m)``; a position is inside when both
``|northing - centre| < half`` and ``|easting - centre| < half`` (strict, as PointNetVLAD's
``generate_training_tuples_baseline.py``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

Box = tuple[float, float, float]


def in_boxes(northing: np.ndarray, easting: np.ndarray, boxes: Sequence[Sequence[float]]) -> np.ndarray:
    """(N,) bool: which positions lie inside any of ``boxes``."""
    northing, easting = np.asarray(northing, dtype=np.float64), np.asarray(easting, dtype=np.float64)
    inside = np.zeros(northing.shape, dtype=bool)
    for n, e, h in boxes:
        inside |= (np.abs(northing - n) < h) & (np.abs(easting - e) < h)
    return inside


def to_local(boxes: Sequence[Sequence[float]], origin_northing: float, origin_easting: float) -> list[Box]:
    """Boxes in UTM -> boxes in the town's local metres (northing -> y, easting -> x)."""
    return [(float(n) - origin_northing, float(e) - origin_easting, float(h)) for n, e, h in boxes]
