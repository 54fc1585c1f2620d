"""Late fusion of two training-free descriptors, by their distances."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from minklocpp.baselines.base import Baseline


@dataclass
class DistanceFusion(Baseline):
    """A cloud and an image baseline fused by a weighted sum of their distances, each divided by its
    median over the (queries x database) matrix: ``(1 - w) d_cloud / med + w d_image / med``.

    For two L2 baselines with unit-norm descriptors this ranks as the concatenation of the
    descriptors scaled by ``sqrt(1 - w)`` and ``sqrt(w)`` (up to the per-matrix medians).
    The descriptor stored in descriptors.npz is the concatenation ``[cloud, image]``.

    Args:
        cloud, image: the two baselines.
        image_weight: w in [0, 1].
    """

    cloud: Baseline | None = None
    image: Baseline | None = None
    image_weight: float = 0.5
    modality: str = "fused"

    def __post_init__(self) -> None:
        if self.cloud is None or self.image is None or self.cloud.modality != "cloud" or self.image.modality != "image":
            raise ValueError("baseline.cloud must be a cloud baseline and baseline.image an image baseline")
        if not 0.0 <= self.image_weight <= 1.0:
            raise ValueError(f"baseline.image_weight must be in [0, 1], got {self.image_weight}")

    def params(self) -> dict:
        return {
            "cloud": {"name": type(self.cloud).__name__, **self.cloud.params()},
            "image": {"name": type(self.image).__name__, **self.image.params()},
            "image_weight": self.image_weight,
        }

    def describe(self, x: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
        """(points (P, 3), image (H, W, 3) uint8) -> (Dc + Di,) float32: both descriptors concatenated."""
        c, i = self.cloud.describe(x[0]), self.image.describe(x[1])
        self._cloud_dim = len(c)
        return np.concatenate([c, i]).astype(np.float32)

    def split(self, desc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N, Dc + Di) -> the cloud and image parts."""
        dc = getattr(self, "_cloud_dim", None)
        if dc is None:
            raise RuntimeError("DistanceFusion.split() before describe(): the cloud part's size is unknown")
        return desc[:, :dc], desc[:, dc:]

    def distances(self, queries: np.ndarray, db: np.ndarray) -> np.ndarray:
        """(Q, Dc + Di), (M, Dc + Di) -> (Q, M) fused distances."""
        (qc, qi), (dc, di) = self.split(queries), self.split(db)
        out = np.zeros((len(queries), len(db)))
        for part, w, q, d in ((self.cloud, 1.0 - self.image_weight, qc, dc), (self.image, self.image_weight, qi, di)):
            if w == 0:
                continue
            dist = part.distances(q, d)
            med = float(np.median(dist))
            out += w * dist / (med if med > 0 else 1.0)
        return out
