"""Coarse alignment of two metric clouds on a bird's-eye-view occupancy grid: an exhaustive search over yaw, with the
best translation at each yaw found by FFT cross-correlation.

Each cloud becomes a binary ``size x size`` grid of ``cell_m`` cells centred on its origin (points beyond
``max_range_m`` horizontally, or outside the grid, are dropped). For every yaw of ``yaw_steps`` evenly spaced over
360 degrees the source points are rotated, gridded and correlated with the target grid (one batched FFT, on a grid
of twice the cell size first, the best yaws then refined on the full grid); the yaw and shift with the highest
correlation, normalised by the geometric mean of the two occupied-cell counts, give ``T_target_source`` with a
planar rotation and translation (no z offset). A 180 degree revisit (the same street driven the other way) is one of
the yaws searched, so it needs no special case.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.fft as sfft

from minklocpp.verification.se3 import planar_pose


@dataclass(frozen=True)
class CoarseAlignment:
    """The best planar alignment: ``T_target_source`` (4, 4), its yaw (radians), translation (x, y metres) and
    ``score`` (normalised correlation in [0, 1]: the fraction of occupied cells that coincide) and ``rival``: the best
    score of the first level at yaws more than 30 degrees from the chosen one, relative to its best (near 1: the
    scene fits another way as well, e.g. a featureless street both ways)."""

    T_target_source: np.ndarray
    yaw: float
    translation: tuple[float, float]
    score: float
    rival: float = 0.0


@dataclass
class BevYawSearch:
    """Exhaustive yaw search with FFT translation on BEV occupancy grids (module docstring).

    Attributes:
        cell_m: grid cell size (metres); size: cells per side (a power of two is fastest); shifts up to
            ``size * cell_m / 2 - max_range_m`` are found without wrap-around.
        yaw_steps: yaws searched over 360 degrees (36: every 10 degrees; the fine registration corrects the rest).
        max_range_m: horizontal range kept around the origin.
        hypotheses: yaws of the first level refined on the full grid; coarse_points: source points of the first level.
        min_z_m, max_z_m: height band kept (e.g. to drop the ground or overhanging trees); None: no bound.
    """

    cell_m: float = 1.0
    size: int = 128
    yaw_steps: int = 36
    max_range_m: float = 40.0
    hypotheses: int = 3
    coarse_points: int = 2000
    min_z_m: float | None = None
    max_z_m: float | None = None

    def __post_init__(self) -> None:
        if (
            not self.cell_m > 0
            or int(self.size) < 16
            or int(self.yaw_steps) < 1
            or not self.max_range_m > 0
            or int(self.hypotheses) < 1
            or int(self.coarse_points) < 1
        ):
            raise ValueError(
                "verify.coarse: cell_m and max_range_m must be > 0, size >= 16, yaw_steps, hypotheses and "
                f"coarse_points >= 1; got {self}"
            )

    def _keep(self, points: np.ndarray) -> np.ndarray:
        p = np.asarray(points, dtype=np.float64)[:, :3]
        keep = np.hypot(p[:, 0], p[:, 1]) <= self.max_range_m
        if self.min_z_m is not None:
            keep &= p[:, 2] >= self.min_z_m
        if self.max_z_m is not None:
            keep &= p[:, 2] <= self.max_z_m
        return p[keep, :2]

    @staticmethod
    def grids(xy: np.ndarray, cell: float, n: int) -> np.ndarray:
        """(Y, N, 2) planar points -> (Y, n, n) float32 binary occupancy of ``cell`` metre cells centred on the origin
        (row: y cell, column: x cell)."""
        cells = np.floor(xy / cell).astype(np.int64) + n // 2
        ok = ((cells >= 0) & (cells < n)).all(axis=2)
        batch = np.broadcast_to(np.arange(xy.shape[0])[:, None], ok.shape)
        flat = (batch[ok] * n + cells[..., 1][ok]) * n + cells[..., 0][ok]
        occ = np.zeros(xy.shape[0] * n * n, dtype=np.float32)
        occ[flat] = 1.0
        return occ.reshape(xy.shape[0], n, n)

    def _search(
        self, src: np.ndarray, g_tgt_hat: np.ndarray, n_tgt: float, yaws: np.ndarray, cell: float, n: int
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per yaw: (score, shift x, shift y in metres) of the best translation on a grid of ``cell`` metres."""
        c, s = np.cos(yaws)[:, None], np.sin(yaws)[:, None]
        rotated = np.stack(
            [c * src[None, :, 0] - s * src[None, :, 1], s * src[None, :, 0] + c * src[None, :, 1]], axis=2
        )
        g_src = self.grids(rotated, cell, n)
        # corr[y, x] = sum_u tgt(u + (y, x)) * src(u): the shift that carries the rotated source onto the target
        corr = sfft.irfft2(g_tgt_hat[None] * np.conj(sfft.rfft2(g_src, workers=1)), s=(n, n), workers=1)
        norm = np.sqrt(g_src.reshape(len(yaws), -1).sum(axis=1) * n_tgt)
        flat = corr.reshape(len(yaws), -1)
        peak = flat.argmax(axis=1)
        scores = flat[np.arange(len(yaws)), peak] / np.maximum(norm, 1.0)
        dy, dx = np.divmod(peak, n)
        dy = np.where(dy >= n // 2, dy - n, dy)
        dx = np.where(dx >= n // 2, dx - n, dx)
        return scores, dx * cell, dy * cell

    def align(self, source: np.ndarray, target: np.ndarray) -> CoarseAlignment:
        """The planar ``T_target_source`` that best overlays the (N, 3) ``source`` on the (M, 3) ``target`` (metres).

        Two levels: every yaw on a grid of twice the cell size (``2 * cell_m``, ``size / 2`` cells, at most
        ``coarse_points`` source points), then the ``hypotheses`` best yaws, each with its neighbours a third of a
        step away, on the full grid."""
        src, tgt = self._keep(source), self._keep(target)
        if len(src) == 0 or len(tgt) == 0:
            return CoarseAlignment(np.eye(4), 0.0, (0.0, 0.0), 0.0)
        n, step = int(self.size), 2.0 * math.pi / int(self.yaw_steps)
        yaws = step * np.arange(int(self.yaw_steps))
        sub = src[:: max(1, len(src) // int(self.coarse_points))]
        g_small = self.grids(tgt[None], 2.0 * self.cell_m, n // 2)[0]
        scores, _, _ = self._search(
            sub, sfft.rfft2(g_small, workers=1), float(g_small.sum()), yaws, 2.0 * self.cell_m, n // 2
        )
        first = scores
        best = np.argsort(-scores, kind="stable")[: int(self.hypotheses)]
        fine_yaws = (yaws[best][:, None] + step / 3.0 * np.array([-1.0, 0.0, 1.0])[None]).reshape(-1)
        g_tgt = self.grids(tgt[None], self.cell_m, n)[0]
        scores, tx, ty = self._search(src, sfft.rfft2(g_tgt, workers=1), float(g_tgt.sum()), fine_yaws, self.cell_m, n)
        i = int(np.argmax(scores))
        yaw = float(np.remainder(fine_yaws[i], 2.0 * math.pi))
        # the first level's best score at yaws more than 30 degrees away (the other way along a street included)
        apart = np.abs(np.remainder(yaws - yaw + math.pi, 2.0 * math.pi) - math.pi) > math.radians(30.0)
        rival = float(first[apart].max() / max(first.max(), 1e-12)) if apart.any() else 0.0
        pose = planar_pose(float(tx[i]), float(ty[i]), yaw)
        return CoarseAlignment(pose, yaw, (float(tx[i]), float(ty[i])), float(min(1.0, scores[i])), rival)
