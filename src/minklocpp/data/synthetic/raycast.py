"""2.5-D ray casting shared by the pushbroom LiDAR and the camera.

The scene is a set of vertical primitives standing on the ground plane z = 0:

* segments: vertical wall pieces between two ground points, spanning [z_bottom, z_top]
  (building façades, walls, fences, car sides);
* circles: vertical cylinders (poles, tree trunks) or ellipsoids (tree crowns) given by a ground
  circle and a height range.

A ray is cast in the ground plane (x east, y north, metres); every primitive it crosses is a hit
with a horizontal distance and a vertical extent, which is what both sensors need: the LiDAR beam
and the camera pixel row only differ in how they turn the horizontal distance into a height.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Primitives:
    """Vertical scene primitives.

    Segments run from ``seg_a`` to ``seg_b`` with the solid on their left, so the outward normal
    points right of a->b; one-sided segments are only hit from the outside (back-face culling).
    Global primitive ids are ``0..S-1`` for segments then ``S..S+C-1`` for circles.

    Attributes:
        seg_a, seg_b: (S, 2) float64 endpoints.
        seg_z: (S, 2) float64 bottom and top height.
        seg_two_sided: (S,) bool, hit from both sides (thin walls, fences).
        seg_u0: (S,) float64 texture coordinate (metres along the façade) at ``seg_a``.
        circ_c: (C, 2) float64 centres; circ_r: (C,) radii; circ_z: (C, 2) bottom, top.
        circ_ellipsoid: (C,) bool, an ellipsoid (vertical extent shrinks off-centre) instead of a cylinder.
    """

    seg_a: np.ndarray
    seg_b: np.ndarray
    seg_z: np.ndarray
    seg_two_sided: np.ndarray
    seg_u0: np.ndarray
    circ_c: np.ndarray
    circ_r: np.ndarray
    circ_z: np.ndarray
    circ_ellipsoid: np.ndarray

    @property
    def num_segments(self) -> int:
        return int(self.seg_a.shape[0])

    @property
    def num_circles(self) -> int:
        return int(self.circ_c.shape[0])

    @staticmethod
    def empty() -> Primitives:
        z2 = np.zeros((0, 2))
        return Primitives(z2, z2, z2, np.zeros(0, bool), np.zeros(0), z2, np.zeros(0), z2, np.zeros(0, bool))

    @staticmethod
    def concat(parts: list[Primitives]) -> tuple[Primitives, list[np.ndarray]]:
        """Concatenate primitive sets.

        Returns:
            the union, and for each part an int64 array mapping its global ids to the union's ids.
        """
        cat = lambda name: np.concatenate([getattr(p, name) for p in parts], axis=0)  # noqa: E731
        union = Primitives(*(cat(n) for n in Primitives.__dataclass_fields__))
        s_total = union.num_segments
        maps, s_off, c_off = [], 0, 0
        for p in parts:
            maps.append(np.concatenate([np.arange(p.num_segments) + s_off, np.arange(p.num_circles) + s_total + c_off]))
            s_off += p.num_segments
            c_off += p.num_circles
        return union, maps


@dataclass(frozen=True)
class Hits:
    """The ``k`` nearest hits of each ray, sorted by distance.

    Attributes:
        lam: (R, K) float64 ray parameter (horizontal distance for unit directions); inf = no hit.
        z_bottom, z_top: (R, K) float64 vertical extent of the primitive at the hit.
        prim: (R, K) int64 global primitive id, -1 = no hit.
        u: (R, K) float64 texture coordinate along the primitive (metres).
    """

    lam: np.ndarray
    z_bottom: np.ndarray
    z_top: np.ndarray
    prim: np.ndarray
    u: np.ndarray


class GridIndex:
    """Uniform grid over the ground plane mapping cells to the primitives whose bounding box touches them."""

    def __init__(self, prims: Primitives, cell: float = 20.0) -> None:
        self.cell = float(cell)
        lo_s = np.minimum(prims.seg_a, prims.seg_b)
        hi_s = np.maximum(prims.seg_a, prims.seg_b)
        lo_c = prims.circ_c - prims.circ_r[:, None]
        hi_c = prims.circ_c + prims.circ_r[:, None]
        lo = np.concatenate([lo_s, lo_c]) if lo_s.size + lo_c.size else np.zeros((0, 2))
        hi = np.concatenate([hi_s, hi_c]) if hi_s.size + hi_c.size else np.zeros((0, 2))
        self.num_segments = prims.num_segments
        self.origin = (lo.min(axis=0) if lo.size else np.zeros(2)) - self.cell
        i0 = np.floor((lo - self.origin) / self.cell).astype(np.int64)
        i1 = np.floor((hi - self.origin) / self.cell).astype(np.int64)
        self.shape = (int(i1[:, 0].max(initial=0)) + 2, int(i1[:, 1].max(initial=0)) + 2)
        nx, ny = i1[:, 0] - i0[:, 0] + 1, i1[:, 1] - i0[:, 1] + 1
        n = nx * ny
        ids_a = np.repeat(np.arange(lo.shape[0]), n)
        local = np.arange(ids_a.size) - np.repeat(np.cumsum(n) - n, n)
        gx = i0[ids_a, 0] + local // ny[ids_a]
        gy = i0[ids_a, 1] + local % ny[ids_a]
        cells_a = gx * self.shape[1] + gy
        order = np.argsort(cells_a, kind="stable")
        self._ids = ids_a[order]
        self._start = np.searchsorted(cells_a[order], np.arange(self.shape[0] * self.shape[1] + 1))

    def query_cells_near(self, points: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
        """Primitives in the cells whose centre lies within ``radius`` + half a diagonal of any of ``points`` (P, 2)."""
        points = np.atleast_2d(points)
        lo, hi = points.min(axis=0) - radius, points.max(axis=0) + radius
        i0 = np.clip(np.floor((lo - self.origin) / self.cell).astype(np.int64), 0, np.array(self.shape) - 1)
        i1 = np.clip(np.floor((hi - self.origin) / self.cell).astype(np.int64), 0, np.array(self.shape) - 1)
        gx, gy = np.meshgrid(np.arange(i0[0], i1[0] + 1), np.arange(i0[1], i1[1] + 1), indexing="ij")
        centres = self.origin + (np.stack([gx.ravel(), gy.ravel()], axis=1) + 0.5) * self.cell
        d2 = ((centres[:, None, :] - points[None, :, :]) ** 2).sum(-1).min(axis=1)
        keep = d2 <= (radius + self.cell * 0.7072) ** 2
        return self._split(self._gather((gx.ravel() * self.shape[1] + gy.ravel())[keep]))

    def _gather(self, cells: np.ndarray) -> np.ndarray:
        starts, ends = self._start[cells], self._start[cells + 1]
        n = ends - starts
        total = int(n.sum())
        if total == 0:
            return np.zeros(0, np.int64)
        idx = np.repeat(starts - (np.cumsum(n) - n), n) + np.arange(total)
        return np.unique(self._ids[idx])

    def _split(self, ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        s = ids[ids < self.num_segments]
        return s, ids[ids >= self.num_segments] - self.num_segments


def cast_rays(
    prims: Primitives,
    origins: np.ndarray,
    dirs: np.ndarray,
    seg_ids: np.ndarray,
    circ_ids: np.ndarray,
    k: int,
    near: float = 0.05,
    far: float = np.inf,
) -> Hits:
    """Intersect ground-plane rays ``origins + lam * dirs`` with candidate primitives.

    Args:
        origins, dirs: (R, 2) float64; ``dirs`` need not be unit (the camera uses depth-scaled ones).
        seg_ids: (Ns,) candidate segment ids; circ_ids: (Nc,) candidate circle ids (local, 0..C-1).
        k: hits kept per ray.
        near, far: accepted range of ``lam``.

    Returns:
        the ``k`` nearest hits per ray (fewer real hits are padded with lam = inf, prim = -1).
    """
    R = origins.shape[0]
    ox, oy = origins[:, 0:1], origins[:, 1:2]
    dx, dy = dirs[:, 0:1], dirs[:, 1:2]
    Ns, Nc = int(seg_ids.size), int(circ_ids.size)
    if Ns + Nc == 0:
        inf = np.full((R, k), np.inf)
        return Hits(inf, np.zeros((R, k)), np.zeros((R, k)), np.full((R, k), -1, np.int64), np.zeros((R, k)))
    lam = np.empty((R, Ns + Nc))
    if Ns:
        a, b = prims.seg_a[seg_ids], prims.seg_b[seg_ids]
        ex, ey = b[:, 0] - a[:, 0], b[:, 1] - a[:, 1]
        wx, wy = a[None, :, 0] - ox, a[None, :, 1] - oy
        den = dx * ey - dy * ex  # = d . outward normal: < 0 when the ray meets the front face
        two = prims.seg_two_sided[seg_ids]
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / den
            lam_s = (wx * ey - wy * ex) * inv
            mu = (wx * dy - wy * dx) * inv
        ok = (
            ((den < -1e-12) | (two & (np.abs(den) > 1e-12)))
            & (mu >= 0.0)
            & (mu <= 1.0)
            & (lam_s > near)
            & (lam_s < far)
        )
        lam[:, :Ns] = np.where(ok, lam_s, np.inf)
    if Nc:
        c, r = prims.circ_c[circ_ids], prims.circ_r[circ_ids]
        ocx, ocy = ox - c[None, :, 0], oy - c[None, :, 1]
        dd = dx * dx + dy * dy
        bh = dx * ocx + dy * ocy
        disc = bh * bh - dd * (ocx * ocx + ocy * ocy - r * r)
        lam_c = (-bh - np.sqrt(np.maximum(disc, 0.0))) / dd
        lam[:, Ns:] = np.where((disc > 0.0) & (lam_c > near) & (lam_c < far), lam_c, np.inf)
    # the k nearest finite hits per ray: sort the (few) finite entries by (ray, lam)
    r_idx, c_idx = np.nonzero(np.isfinite(lam))
    vals = lam[r_idx, c_idx]
    order = np.lexsort((vals, r_idx))
    r_idx, c_idx, vals = r_idx[order], c_idx[order], vals[order]
    rank = np.arange(r_idx.size) - np.searchsorted(r_idx, np.arange(R))[r_idx]
    keep = rank < k
    sel = np.zeros((R, k), dtype=np.int64)
    lam_k = np.full((R, k), np.inf)
    sel[r_idx[keep], rank[keep]] = c_idx[keep]
    lam_k[r_idx[keep], rank[keep]] = vals[keep]
    hit = np.isfinite(lam_k)
    zb_k, zt_k, u_k = np.zeros((R, k)), np.zeros((R, k)), np.zeros((R, k))
    pid_k = np.full((R, k), -1, dtype=np.int64)
    rows = np.broadcast_to(np.arange(R)[:, None], (R, k))
    is_seg = hit & (sel < Ns)
    if is_seg.any():
        j = seg_ids[sel[is_seg]]
        r_i = rows[is_seg]
        a, b = prims.seg_a[j], prims.seg_b[j]
        hx = origins[r_i, 0] + lam_k[is_seg] * dirs[r_i, 0] - a[:, 0]
        hy = origins[r_i, 1] + lam_k[is_seg] * dirs[r_i, 1] - a[:, 1]
        zb_k[is_seg], zt_k[is_seg] = prims.seg_z[j, 0], prims.seg_z[j, 1]
        u_k[is_seg] = prims.seg_u0[j] + np.hypot(hx, hy)
        pid_k[is_seg] = j
    is_circ = hit & (sel >= Ns)
    if is_circ.any():
        j = circ_ids[sel[is_circ] - Ns]
        r_i = rows[is_circ]
        c, r = prims.circ_c[j], prims.circ_r[j]
        o, d = origins[r_i], dirs[r_i]
        oc = o - c
        dd = (d * d).sum(1)
        bh = (d * oc).sum(1)
        kfac = np.sqrt(np.clip(1.0 - ((oc * oc).sum(1) - bh * bh / dd) / (r * r), 0.0, 1.0))
        z = prims.circ_z[j]
        zc, hz = 0.5 * (z[:, 0] + z[:, 1]), 0.5 * (z[:, 1] - z[:, 0])
        half = np.where(prims.circ_ellipsoid[j], hz * kfac, hz)
        zb_k[is_circ], zt_k[is_circ] = zc - half, zc + half
        h = o + lam_k[is_circ][:, None] * d - c
        u_k[is_circ] = np.arctan2(h[:, 1], h[:, 0]) * r
        pid_k[is_circ] = j + prims.num_segments
    return Hits(lam_k, zb_k, zt_k, pid_k, u_k)
