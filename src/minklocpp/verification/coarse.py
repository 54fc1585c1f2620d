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
from dataclasses import dataclass, field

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


@dataclass(eq=False)
class BevCloud:
    """A cloud made ready for many coarse searches, each part computed on first use and kept: ``xy`` (N, 2) its
    kept planar points; ``target``: the real FFTs of its occupancy on the first level's grid (2 cells, ``size / 2``
    per side) and the second's, with their occupied-cell counts (a database entry is the target of many queries);
    ``source_cache``: level -> yaw index -> (conjugate spectrum, count) of the cloud rotated to that yaw (a query's
    rotations are shared by all its candidates)."""

    xy: np.ndarray
    target: tuple | None = None
    source_cache: dict = field(default_factory=dict)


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
    hypotheses: int = 2
    coarse_points: int = 1000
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

    def prepare(self, points: np.ndarray) -> BevCloud:
        """A (N, 3) metric cloud's :class:`BevCloud` (its spectra are computed when a search first needs them)."""
        return BevCloud(self._keep(points))

    def prepare_source(self, cloud: BevCloud) -> None:
        """Compute now the first level's rotated spectra of ``cloud`` as a source (else on its first search)."""
        self._source_spectra(cloud, 0, np.arange(int(self.yaw_steps)))

    def prepare_target(self, cloud: BevCloud) -> None:
        """Compute now the spectra of ``cloud`` as a target (else on its first search)."""
        self._target_spectra(cloud)

    def _target_spectra(self, cloud: BevCloud) -> tuple:
        """((spectrum level 0, spectrum level 1), (count level 0, count level 1)) of ``cloud`` as a target."""
        if cloud.target is None:
            g = [self.grids(cloud.xy[None], *self._grid(level))[0] for level in (0, 1)]
            cloud.target = (tuple(sfft.rfft2(x, workers=1) for x in g), tuple(float(x.sum()) for x in g))
        return cloud.target

    def _grid(self, level: int) -> tuple[float, int]:
        """(cell metres, cells per side) of a level's grid."""
        return (2.0 * self.cell_m, int(self.size) // 2) if level == 0 else (self.cell_m, int(self.size))

    def _yaws(self, level: int) -> np.ndarray:
        """The yaws of a level: 0, every ``360 / yaw_steps`` degrees; 1, every third of that."""
        count = int(self.yaw_steps) * (1 if level == 0 else 3)
        return (2.0 * math.pi / count) * np.arange(count)

    def _source_spectra(self, cloud: BevCloud, level: int, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(len(idx), n, n // 2 + 1) conjugate spectra and (len(idx),) occupied counts of ``cloud`` rotated to the
        level's yaws ``idx``, cached in ``cloud`` (one cloud is the source of many pairs)."""
        cache = cloud.source_cache.setdefault(level, {})
        missing = [int(i) for i in dict.fromkeys(idx.tolist()) if int(i) not in cache]
        if missing:
            cell, n = self._grid(level)
            src = cloud.xy[:: max(1, len(cloud.xy) // int(self.coarse_points))] if level == 0 else cloud.xy
            yaws = self._yaws(level)[missing]
            c, s = np.cos(yaws)[:, None], np.sin(yaws)[:, None]
            rotated = np.stack(
                [c * src[None, :, 0] - s * src[None, :, 1], s * src[None, :, 0] + c * src[None, :, 1]], axis=2
            )
            g = self.grids(rotated, cell, n)
            spec = np.conj(sfft.rfft2(g, workers=1))
            counts = g.reshape(len(missing), -1).sum(axis=1)
            for j, i in enumerate(missing):
                cache[i] = (spec[j], float(counts[j]))
        return np.stack([cache[int(i)][0] for i in idx]), np.array([cache[int(i)][1] for i in idx])

    def _search(self, source: BevCloud, target: BevCloud, level: int, idx: np.ndarray) -> tuple[np.ndarray, ...]:
        """Per yaw ``idx`` of the level: (score, shift x, shift y in metres) of the best translation."""
        cell, n = self._grid(level)
        spec, counts = self._source_spectra(source, level, idx)
        t_spec, t_count = self._target_spectra(target)
        # corr[y, x] = sum_u tgt(u + (y, x)) * src(u): the shift that carries the rotated source onto the target
        corr = sfft.irfft2(t_spec[level][None] * spec, s=(n, n), workers=1)
        norm = np.sqrt(counts * t_count[level])
        flat = corr.reshape(len(idx), -1)
        peak = flat.argmax(axis=1)
        scores = flat[np.arange(len(idx)), peak] / np.maximum(norm, 1.0)
        dy, dx = np.divmod(peak, n)
        dy = np.where(dy >= n // 2, dy - n, dy)
        dx = np.where(dx >= n // 2, dx - n, dx)
        return scores, dx * cell, dy * cell

    def align(self, source: np.ndarray | BevCloud, target: np.ndarray | BevCloud) -> CoarseAlignment:
        """The planar ``T_target_source`` that best overlays the ``source`` on the ``target`` ((N, 3) metres, or
        their :meth:`prepare`'d :class:`BevCloud`).

        Two levels: every yaw on a grid of twice the cell size (``2 * cell_m``, ``size / 2`` cells, at most
        ``coarse_points`` source points), then the ``hypotheses`` best yaws, each with its neighbours a third of a
        step away, on the full grid."""
        src = source if isinstance(source, BevCloud) else self.prepare(source)
        tgt = target if isinstance(target, BevCloud) else self.prepare(target)
        if len(src.xy) == 0 or len(tgt.xy) == 0:
            return CoarseAlignment(np.eye(4), 0.0, (0.0, 0.0), 0.0)
        steps = int(self.yaw_steps)
        yaws = self._yaws(0)
        first, _, _ = self._search(src, tgt, 0, np.arange(steps))
        best = np.argsort(-first, kind="stable")[: int(self.hypotheses)]
        fine_idx = np.remainder(3 * best[:, None] + np.array([-1, 0, 1])[None], 3 * steps).reshape(-1)
        scores, tx, ty = self._search(src, tgt, 1, fine_idx)
        i = int(np.argmax(scores))
        yaw = float(self._yaws(1)[fine_idx[i]])
        # the first level's best score at yaws more than 30 degrees away (the other way along a street included)
        apart = np.abs(np.remainder(yaws - yaw + math.pi, 2.0 * math.pi) - math.pi) > math.radians(30.0)
        rival = float(first[apart].max() / max(first.max(), 1e-12)) if apart.any() else 0.0
        pose = planar_pose(float(tx[i]), float(ty[i]), yaw)
        return CoarseAlignment(pose, yaw, (float(tx[i]), float(ty[i])), float(min(1.0, scores[i])), rival)
