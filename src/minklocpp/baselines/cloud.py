"""Training-free LiDAR descriptors: Scan Context and a bird's-eye-view grid.

Both read a PointNetVLAD submap (P, 3) float in the normalised [-1, 1] frame (ground removed).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from minklocpp.baselines.base import Baseline


@dataclass
class ScanContext(Baseline):
    """Scan Context (Kim & Kim, IROS 2018): the maximum height in each (ring, sector) bin of a polar grid
    around the submap centre; retrieval by the ring key (the mean of each ring, rotation invariant) for
    ``num_candidates`` candidates, re-ranked by the column-shift distance
    ``min_s 1 - mean_j cos(q[:, j], d[:, j + s])`` over the columns (sectors) non-empty in both.

    Args:
        rings: radial bins over [0, max_radius].
        sectors: angular bins over the full circle.
        max_radius: radius of the grid in the submap frame (1.0: the edge of the normalised submap).
        num_candidates: ring-key candidates re-ranked by the full distance (the paper: 10); the rest of
            the ranking follows the ring key.
    """

    rings: int = 20
    sectors: int = 60
    max_radius: float = 1.0
    num_candidates: int = 10
    modality: str = "cloud"

    def __post_init__(self) -> None:
        for key in ("rings", "sectors", "num_candidates"):
            if int(getattr(self, key)) < 1:
                raise ValueError(f"baseline.{key} must be >= 1, got {getattr(self, key)}")
        if not self.max_radius > 0:
            raise ValueError(f"baseline.max_radius must be > 0, got {self.max_radius}")

    @property
    def dim(self) -> int:
        return self.rings * self.sectors

    def describe(self, points: np.ndarray) -> np.ndarray:
        """(P, 3) -> (rings * sectors,) float32: the (rings, sectors) matrix, row-major; 0 for an empty bin.

        Heights are ``z + 1`` (>= 0 in the normalised frame), so an occupied bin is never 0.
        """
        x, y, z = points[:, 0], points[:, 1], points[:, 2]
        rho = np.hypot(x, y)
        keep = rho < self.max_radius
        ring = np.minimum((rho[keep] / self.max_radius * self.rings).astype(np.int64), self.rings - 1)
        theta = np.arctan2(y[keep], x[keep]) + np.pi  # [0, 2 pi]
        sector = np.minimum((theta / (2 * np.pi) * self.sectors).astype(np.int64), self.sectors - 1)
        desc = np.zeros(self.rings * self.sectors, dtype=np.float64)
        np.maximum.at(desc, ring * self.sectors + sector, np.maximum(z[keep] + 1.0, 1e-6))
        return desc.astype(np.float32)

    def ring_keys(self, desc: np.ndarray) -> np.ndarray:
        """(N, rings * sectors) -> (N, rings): the mean of each ring."""
        return desc.reshape(len(desc), self.rings, self.sectors).mean(axis=2)

    def distances(self, queries: np.ndarray, db: np.ndarray) -> np.ndarray:
        """(Q, R*S), (M, R*S) -> (Q, M): the column-shift distance, minimised over all S shifts.

        Circular cross-correlation over sectors by FFT: for each shift s,
        ``sum_j <q_j / |q_j|, d_{j+s} / |d_{j+s}|>`` and the number of columns non-empty in both.
        """
        r, s = self.rings, self.sectors
        q = queries.reshape(len(queries), r, s).astype(np.float64)
        d = db.reshape(len(db), r, s).astype(np.float64)
        qn, dn = _unit_columns(q), _unit_columns(d)
        qv, dv = (np.linalg.norm(q, axis=1) > 0).astype(np.float64), (np.linalg.norm(d, axis=1) > 0).astype(np.float64)
        fq, fd = np.fft.rfft(qn, axis=2), np.fft.rfft(dn, axis=2)  # (Q, R, F), (M, R, F)
        # corr[q, m, t] = sum_j sum_r qn[q, r, j] dn[m, r, j + t]
        corr = np.fft.irfft(np.einsum("qrf,mrf->qmf", np.conj(fq), fd), n=s, axis=2)
        count = np.fft.irfft(np.conj(np.fft.rfft(qv, axis=1))[:, None, :] * np.fft.rfft(dv, axis=1)[None], n=s, axis=2)
        count = np.rint(count)
        sim = np.where(count > 0, corr / np.maximum(count, 1), 0.0)
        return 1.0 - sim.max(axis=2)

    def rank(self, queries: np.ndarray, db: np.ndarray, k: int) -> np.ndarray:
        """Top-k database positions of each query: ring-key candidates re-ranked by the shift distance."""
        qk, dk = self.ring_keys(queries), self.ring_keys(db)
        key_dist = np.square(qk[:, None, :] - dk[None]).sum(axis=2)  # (Q, M)
        order = np.argsort(key_dist, axis=1, kind="stable")
        c = min(max(self.num_candidates, 1), db.shape[0])
        cand = order[:, :c]
        full = self.distances(queries, db)  # (Q, M); cheap at benchmark sizes, so computed for all
        cand_dist = np.take_along_axis(full, cand, axis=1)
        resorted = np.take_along_axis(cand, np.lexsort((cand, cand_dist), axis=-1), axis=1)
        return np.concatenate([resorted, order[:, c:]], axis=1)[:, :k]


def _unit_columns(x: np.ndarray) -> np.ndarray:
    """(N, R, S) -> each column x[n, :, j] scaled to unit norm (empty columns stay 0)."""
    norm = np.linalg.norm(x, axis=1, keepdims=True)
    return np.where(norm > 0, x / np.maximum(norm, 1e-12), 0.0)


@dataclass
class BEVGrid(Baseline):
    """A bird's-eye-view grid of the submap: per cell of a ``cells`` x ``cells`` grid over [-1, 1]^2, the
    point count (log(1 + n)) and the maximum height (z + 1, 0 when empty); the two channels are each
    scaled to unit norm and concatenated. Retrieval by L2 distance.

    Args:
        cells: cells per axis.
        height_weight: weight of the height channel against the occupancy channel.
    """

    cells: int = 16
    height_weight: float = 1.0
    modality: str = "cloud"

    def __post_init__(self) -> None:
        if int(self.cells) < 1:
            raise ValueError(f"baseline.cells must be >= 1, got {self.cells}")
        if self.height_weight < 0:
            raise ValueError(f"baseline.height_weight must be >= 0, got {self.height_weight}")

    @property
    def dim(self) -> int:
        return 2 * self.cells * self.cells

    def describe(self, points: np.ndarray) -> np.ndarray:
        """(P, 3) -> (2 * cells^2,) float32."""
        g = self.cells
        ij = np.clip(((points[:, :2] + 1.0) / 2.0 * g).astype(np.int64), 0, g - 1)
        cell = ij[:, 0] * g + ij[:, 1]
        occ = np.log1p(np.bincount(cell, minlength=g * g).astype(np.float64))
        height = np.zeros(g * g)
        np.maximum.at(height, cell, np.maximum(points[:, 2] + 1.0, 1e-6))
        return np.concatenate([_unit(occ), self.height_weight * _unit(height)]).astype(np.float32)


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v)
    return v / n if n > 0 else v
