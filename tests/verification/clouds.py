"""Hand-made metric clouds for the verification tests: an irregular street scene (walls with gaps, poles, boxes)."""

from __future__ import annotations

import numpy as np


def street(rng: np.random.Generator, n: int = 6000, length: float = 40.0) -> np.ndarray:
    """(n, 3) points in metres on a street scene around the origin: two broken façades, poles, a few boxes."""
    parts = []
    for side, y0 in ((1, 8.0), (-1, -9.5)):  # façades at different distances, with gaps and set-backs
        for x0 in np.arange(-length / 2, length / 2, 6.0):
            if rng.random() < 0.25:
                continue
            w, h = rng.uniform(3.0, 5.5), rng.uniform(4.0, 12.0)
            y = y0 + side * rng.uniform(0.0, 2.5)
            m = 400
            parts.append(np.c_[x0 + rng.uniform(0, w, m), np.full(m, y), rng.uniform(0.3, h, m)])
            parts.append(
                np.c_[np.full(m // 3, x0), y + side * rng.uniform(0, 3.0, m // 3), rng.uniform(0.3, h, m // 3)]
            )
    for _ in range(10):  # poles
        x, y = rng.uniform(-length / 2, length / 2), rng.choice([-6.0, 5.0]) + rng.normal(0, 0.3)
        a = rng.uniform(0, 2 * np.pi, 80)
        parts.append(np.c_[x + 0.15 * np.cos(a), y + 0.15 * np.sin(a), rng.uniform(0.3, 5.0, 80)])
    for _ in range(5):  # boxes (parked cars)
        x, y = rng.uniform(-length / 2, length / 2), rng.choice([-4.0, 3.5])
        parts.append(
            np.c_[x + rng.uniform(-2.0, 2.0, 150), y + rng.uniform(-0.9, 0.9, 150), rng.uniform(0.3, 1.5, 150)]
        )
    pts = np.concatenate(parts)
    return pts[rng.choice(len(pts), min(n, len(pts)), replace=False)]
