"""Forward-looking pinhole camera: a 2.5-D column ray caster with procedural textures and conditions.

Per image column one ground-plane ray is cast through the scene (:func:`raycast.cast_rays`); every
hit becomes a vertical interval in that column, and each pixel row shows the nearest hit whose
interval covers it, else the road (below the horizon) or the sky. Occlusion is therefore exact for
vertical geometry on a flat ground. Surfaces are then textured (façade patterns, windows, shop
fronts, road markings, foliage) and lit by the traversal's :class:`Condition` (sun, sky light, fog,
headlights, street lamps, lit windows), and weather effects are laid over the image.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from minklocpp.data.synthetic.conditions import Condition
from minklocpp.data.synthetic.raycast import Hits, cast_rays
from minklocpp.data.synthetic.scene import RunScene
from minklocpp.data.synthetic.town import (
    BANDS,
    BRICK,
    CAR,
    CROWN,
    FACADE,
    FENCE,
    HEDGE,
    PANELS,
    PILASTERS,
    PLAIN,
    POLE,
    TRUNK,
    WALL,
)

_GLASS = np.array([0.10, 0.12, 0.16], dtype=np.float32)
_WARM = np.array([1.0, 0.8, 0.5], dtype=np.float32)
_SNOW = np.array([0.93, 0.93, 0.95], dtype=np.float32)


@dataclass
class CameraConfig:
    """The forward camera.

    Attributes:
        image_size: (H, W) pixels (the paper uses 240 x 320).
        hfov_deg: horizontal field of view.
        mount_height_m: camera height above the road.
        horizon: row of the horizon (principal point) as a fraction of H from the top.
        view_distance_m: far clipping depth (the fog hides the cut).
        max_hits: nearest primitives kept per column.
        frame_rate_hz: camera frame rate; frames are timestamped along the whole traversal.
    """

    image_size: tuple[int, int] = (96, 128)
    hfov_deg: float = 66.0
    mount_height_m: float = 1.8
    horizon: float = 0.45
    view_distance_m: float = 90.0
    max_hits: int = 8
    frame_rate_hz: float = 3.0


def hash01(*keys: np.ndarray, seed: int = 0) -> np.ndarray:
    """Deterministic pseudo-random numbers in [0, 1) from integer keys of equal shape."""
    h = np.full(np.shape(keys[0]), (seed * 0x9E3779B97F4A7C15 + 0x632BE59BD9B4E019) % (1 << 64), dtype=np.uint64)
    for k in keys:
        h ^= np.asarray(k, dtype=np.int64).view(np.uint64)
        h *= np.uint64(0xFF51AFD7ED558CCD)
        h ^= h >> np.uint64(33)
        h *= np.uint64(0xC4CEB9FE1A85EC53)
        h ^= h >> np.uint64(29)
    return (h >> np.uint64(40)).astype(np.float32) / np.float32(1 << 24)


def _frac(x: np.ndarray) -> np.ndarray:
    return x - np.floor(x)


def render(
    scene: RunScene,
    xy: np.ndarray,
    heading: float,
    cond: Condition,
    rng: np.random.Generator,
    cfg: CameraConfig,
    sky_phase: np.ndarray,
) -> np.ndarray:
    """Render one frame: xy (2,) camera position (local metres), heading radians (0 = east).

    Returns:
        (H, W, 3) uint8 RGB.
    """
    return render_frames(scene, np.asarray(xy)[None], np.array([heading]), cond, [rng], cfg, sky_phase)[0]


def render_frames(
    scene: RunScene,
    xy: np.ndarray,
    heading: np.ndarray,
    cond: Condition,
    rngs: list[np.random.Generator],
    cfg: CameraConfig,
    sky_phase: np.ndarray,
) -> np.ndarray:
    """Render a batch of frames; batching is only for speed (a frame renders the same alone or in any batch).

    Args:
        xy: (B, 2) camera positions (local metres); heading: (B,) radians (0 = east).
        rngs: B generators for the per-frame sensor noise and weather.
        sky_phase: (3,) phases of the run's cloud pattern.

    Returns:
        (B, H, W, 3) uint8 RGB.
    """
    B = xy.shape[0]
    H, W = cfg.image_size
    f = (W / 2) / np.tan(np.deg2rad(cfg.hfov_deg) / 2)
    cx, cy, hc, far = W / 2, cfg.horizon * H, cfg.mount_height_m, cfg.view_distance_m
    fwd = np.stack([np.cos(heading), np.sin(heading)], axis=1)  # (B, 2)
    left = np.stack([-fwd[:, 1], fwd[:, 0]], axis=1)
    a = (cx - (np.arange(W) + 0.5)) / f  # tan(azimuth), + = left
    el = (cy - (np.arange(H) + 0.5)) / f  # tan(elevation), + = up
    dirs = fwd[:, None] + a[None, :, None] * left[:, None]  # (B, W, 2): lam along these is the depth

    half = np.tan(np.deg2rad(cfg.hfov_deg) / 2)
    depth = np.linspace(0.0, far, 6)
    lat = np.array([-1.0, -0.5, 0.0, 0.5, 1.0])
    parts = []
    for b in range(B):  # one cast per frame keeps each frame independent of the batch it is in
        probe = xy[b] + depth[:, None, None] * (fwd[b] + lat[None, :, None] * half * left[b])
        seg_ids, circ_ids = scene.index.query_cells_near(probe.reshape(-1, 2), 12.0)
        seg_ids, circ_ids = _in_frustum(scene, xy[b], fwd[b], left[b], half, seg_ids, circ_ids)
        parts.append(
            cast_rays(
                scene.prims, np.broadcast_to(xy[b], (W, 2)), dirs[b], seg_ids, circ_ids, cfg.max_hits, near=0.5, far=far
            )
        )
    hits = Hits(*(np.concatenate([getattr(h, n) for h in parts]) for n in Hits.__dataclass_fields__))
    K = cfg.max_hits
    lam_h = hits.lam.reshape(B, 1, W, K)
    with np.errstate(divide="ignore", invalid="ignore"):
        v_top = cy - f * (hits.z_top.reshape(B, 1, W, K) - hc) / lam_h
        v_bot = cy - f * (hits.z_bottom.reshape(B, 1, W, K) - hc) / lam_h
    v_top = np.where(np.isfinite(lam_h), v_top, np.inf)
    vr = (np.arange(H) + 0.5)[None, :, None, None]
    cov = (vr >= v_top) & (vr <= v_bot)  # (B, H, W, K)
    first = np.argmax(cov, axis=3).ravel()  # (B*H*W,)
    fi = np.repeat(np.arange(B), H * W)
    vi = np.tile(np.repeat(np.arange(H), W), B)
    wi = np.tile(np.arange(W), B * H)
    ray = fi * W + wi
    obj = cov.reshape(-1, K)[np.arange(first.size), first]
    gnd = ~obj & (vi + 0.5 > cy)
    sky = ~(obj | gnd)
    with np.errstate(divide="ignore"):
        lam_g = np.where(np.arange(H) + 0.5 > cy, f * hc / (np.arange(H) + 0.5 - cy), 0.0)
    lam = np.where(obj, hits.lam[ray, first], np.where(gnd, lam_g[vi], 0.0))
    dray = dirs.reshape(-1, 2)[ray]
    px = xy[fi] + lam[:, None] * dray
    pz = np.where(obj, hc + el[vi] * lam, 0.0)
    dist = (lam * np.sqrt(1.0 + a[wi] ** 2 + el[vi] ** 2)).astype(np.float32)

    N = B * H * W
    albedo = np.zeros((N, 3), dtype=np.float32)
    emission = np.zeros((N, 3), dtype=np.float32)
    light = np.zeros(N, dtype=np.float32)
    sun_el, sun_az = np.deg2rad(cond.sun_elevation_deg), np.deg2rad(cond.sun_azimuth_deg)
    sun_xy = np.cos(sun_el) * np.array([np.cos(sun_az), np.sin(sun_az)])
    sun = cond.sun if cond.sun_elevation_deg > 0 else 0.0

    oi = np.nonzero(obj)[0]
    if oi.size:
        col, em, lit = _shade_objects(
            scene, cond, hits, np.repeat(xy, W, axis=0), dirs.reshape(-1, 2), ray[oi] * K + first[oi], pz[oi], sun_xy
        )
        albedo[oi], emission[oi] = col, em
        light[oi] = cond.ambient + sun * lit
    gi = np.nonzero(gnd)[0]
    if gi.size:
        albedo[gi] = _ground(scene, px[gi], dist[gi], cond)
        light[gi] = cond.ambient + sun * max(np.sin(sun_el), 0.0)

    lit_px = np.nonzero(~sky)[0]
    if cond.headlights > 0 and lit_px.size:
        ah, av = np.arctan(a[wi[lit_px]]), np.arctan(el[vi[lit_px]])
        cone = np.exp(-((ah / cond.headlight_width) ** 2) - ((av + cond.headlight_aim) / cond.headlight_height) ** 2)
        light[lit_px] += cond.headlights * cone / (1.0 + (dist[lit_px] / cond.headlight_falloff_m) ** 2)
    if cond.lamps > 0 and lit_px.size and scene.lamps.size:
        frame_of = fi[lit_px]
        p3 = np.concatenate([px[lit_px], pz[lit_px, None]], axis=1)
        bounds = np.searchsorted(frame_of, np.arange(B + 1))
        for b in range(B):
            rel = scene.lamps[:, :2] - xy[b]
            lamps = scene.lamps[(np.linalg.norm(rel, axis=1) < 0.6 * far) & (rel @ fwd[b] > -10.0)]
            q = p3[bounds[b] : bounds[b + 1]]
            if lamps.size and q.size:
                d2 = (q * q).sum(1)[:, None] + (lamps * lamps).sum(1)[None] - 2.0 * q @ lamps.T
                light[lit_px[bounds[b] : bounds[b + 1]]] += cond.lamps * (1.0 / (1.0 + np.maximum(d2, 0.0) / 18.0)).sum(
                    1
                )

    rgb = albedo * light[:, None] + emission
    fog = np.where(sky, 1.0, np.exp(-dist / cond.fog_distance_m)).astype(np.float32)[:, None]
    rgb = rgb * fog + np.asarray(cond.fog_colour, dtype=np.float32)[None] * (1.0 - fog)
    si = np.nonzero(sky)[0]
    if si.size:
        rgb[si] = _sky(cond, heading[fi[si]] + np.arctan(a[wi[si]]), np.arctan(el[vi[si]]), sky_phase)
    rgb *= (cond.exposure * np.asarray(cond.tint, dtype=np.float32))[None]
    if cond.saturation != 1.0:
        grey = rgb.mean(axis=1, keepdims=True)
        rgb = grey + np.float32(cond.saturation) * (rgb - grey)

    mu = scene.murals
    if mu.on.any() and oi.size:
        prim = hits.prim[ray[oi], first[oi]]
        z, z_top = pz[oi], hits.z_top[ray[oi], first[oi]]
        on = (
            mu.shown_from(xy)[fi[oi]] & mu.on[prim] & (z > mu.z_range[0]) & (z < np.minimum(mu.z_range[1], z_top - 0.6))
        )
        if on.any():
            p, u = prim[on], hits.u[ray[oi[on]], first[oi[on]]]
            rgb[oi[on]] = mu.colour(mu.s0[p] + mu.slope[p] * (u - mu.u0[p]), u)

    imgs = rgb.reshape(B, H, W, 3)
    out = np.empty((B, H, W, 3), dtype=np.uint8)
    for b in range(B):
        img = _weather(imgs[b], cond, rngs[b])
        img = img + np.float32(cond.noise_std) * rngs[b].standard_normal(img.shape, dtype=np.float32)
        out[b] = (np.clip(img, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)
    return out


def _in_frustum(
    scene: RunScene,
    xy: np.ndarray,
    fwd: np.ndarray,
    left: np.ndarray,
    half: float,
    seg_ids: np.ndarray,
    circ_ids: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Drop candidates entirely behind the camera or entirely outside one side of the field of view."""
    a, b = scene.prims.seg_a[seg_ids] - xy, scene.prims.seg_b[seg_ids] - xy
    da, db, la, lb = a @ fwd, b @ fwd, a @ left, b @ left
    keep = (
        ~((da < 0.5) & (db < 0.5)) & ~((la > half * da) & (lb > half * db)) & ~((la < -half * da) & (lb < -half * db))
    )
    c = scene.prims.circ_c[circ_ids] - xy
    r = scene.prims.circ_r[circ_ids] * np.sqrt(1.0 + half * half)
    dc, lc = c @ fwd, c @ left
    keep_c = (dc > -r) & (lc < half * dc + r) & (lc > -half * dc - r)
    return seg_ids[keep], circ_ids[keep_c]


def _shade_objects(
    scene: RunScene,
    cond: Condition,
    hits: Hits,
    origins: np.ndarray,
    dirs: np.ndarray,
    h: np.ndarray,
    z: np.ndarray,
    sun_xy: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Albedo (n, 3), emission (n, 3) and sun term (n,) of the pixels showing a primitive.

    Args:
        hits: (R, K) column hits; origins, dirs: (R, 2) column rays.
        h: (n,) flat hit index (ray * K + k) of each pixel; z: (n,) height of the pixel's point.
    """
    m = scene.materials
    # per hit (a few per column) rather than per pixel: material, normal, sun term
    lam, prim_all = hits.lam.ravel(), hits.prim.ravel()
    hit = np.nonzero(prim_all >= 0)[0]
    ph = prim_all[hit]
    ray = hit // hits.lam.shape[1]
    normal = m.normal[ph]
    circ = ph >= scene.prims.num_segments
    if circ.any():
        px = origins[ray[circ]] + lam[hit[circ], None] * dirs[ray[circ]]
        d = px - scene.prims.circ_c[ph[circ] - scene.prims.num_segments]
        normal[circ] = d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-9)
    normal[(normal * dirs[ray]).sum(1) > 0] *= -1  # two-sided walls seen from behind
    ndot = normal @ sun_xy
    kind_h = m.kind[ph]
    sun_h = np.where(kind_h == CROWN, 0.5 + 0.5 * ndot, np.maximum(ndot, 0.0))
    slot = np.full(prim_all.size, -1, dtype=np.int64)
    slot[hit] = np.arange(hit.size)
    j = slot[h]  # per pixel -> index into the per-hit arrays
    prim = ph[j]
    u, z_top, z_bot = hits.u.ravel()[h], hits.z_top.ravel()[h], hits.z_bottom.ravel()[h]
    kind, group = kind_h[j], m.group[prim]
    col = m.colour[prim]
    em = np.zeros_like(col)
    sky_ref = (0.3 * np.asarray(cond.sky_horizon)).astype(np.float32)

    fac = kind == FACADE
    if fac.any():
        i = np.nonzero(fac)[0]
        pi = prim[i]
        uu, zz, top, g = u[i], z[i], z_top[i], group[i]
        pat, fh, sp = m.pattern[pi], m.floor_h[pi].astype(np.float64), m.win_sp[pi].astype(np.float64)
        row = np.floor(zz / 0.3).astype(np.int64)
        mod = np.ones(i.size, dtype=np.float32)
        brick = pat == BRICK
        if brick.any():
            var = 0.86 + 0.28 * hash01(
                g[brick], row[brick], np.floor(uu[brick] / 0.7 + 0.5 * (row[brick] % 2)).astype(np.int64), seed=1
            )
            mod[brick] = np.where(_frac(zz[brick] / 0.3) < 0.15, 0.75, var)
        mod[(pat == BANDS) & (np.floor(zz / (fh / 2)).astype(np.int64) % 2 == 1)] = 0.8
        mod[(pat == PANELS) & ((_frac(uu / 1.6) < 0.06) | (_frac(zz / 1.6) < 0.06))] = 0.7
        plain = pat == PLAIN
        if plain.any():
            mod[plain] = 0.94 + 0.12 * hash01(
                g[plain], np.floor(uu[plain] / 1.3).astype(np.int64), np.floor(zz[plain] / 1.3).astype(np.int64), seed=2
            )
        mod[zz > top - 0.45] *= 0.72  # cornice
        c = col[i] * mod[:, None]
        pil = (pat == PILASTERS) & (_frac(uu / sp + 0.5) < 0.14)
        c[pil] = m.accent[pi[pil]]
        e = np.zeros_like(c)
        fl = np.floor(zz / fh).astype(np.int64)
        fz = zz - fl * fh
        fu = np.mod(uu, sp) - sp / 2
        win = (
            m.windows[pi]
            & (fl >= 1)
            & (np.abs(fu) < m.win_w[pi] / 2)
            & (fz > 0.85)
            & (fz < 0.85 + m.win_h[pi])
            & (zz < top - 0.6)
        )
        c[win] = _GLASS + sky_ref
        if cond.lit_windows > 0 and win.any():
            w = np.nonzero(win)[0]
            lit = (
                hash01(g[w], np.floor(uu[w] / sp[w]).astype(np.int64), fl[w], seed=scene.window_seed) < cond.lit_windows
            )
            e[w[lit]] = _WARM * (0.5 + 0.4 * hash01(g[w[lit]], fl[w[lit]], seed=3))[:, None]
        shop = m.shop[pi] & (zz < fh)
        if shop.any():
            glass = shop & (zz > 0.3) & (zz < fh - 0.95) & (_frac(uu / 5.0) > 0.08)
            sign = shop & (zz >= fh - 0.85) & (zz < fh - 0.15)
            c[glass] = _GLASS * 1.3 + sky_ref
            e[glass] = _WARM * 0.35 * min(1.0, 3 * cond.lit_windows)
            c[sign] = m.accent[pi[sign]]
            e[sign] = m.accent[pi[sign]] * 0.5 * cond.lamp_glow
        col[i], em[i] = c, e

    for k, fn in (
        (WALL, _wall),
        (FENCE, _fence),
        (HEDGE, _hedge),
        (CAR, _car),
        (POLE, _pole),
        (TRUNK, _trunk),
        (CROWN, _crown),
    ):
        sel = np.nonzero(kind == k)[0]
        if sel.size:
            col[sel], em[sel] = fn(col[sel], u[sel], z[sel], z_bot[sel], z_top[sel], group[sel], cond)
    sun_term = sun_h[j]
    return col, em, sun_term


def _wall(c, u, z, zb, zt, g, cond):
    c = c * np.where(_frac(z / 0.45) < 0.1, 0.8, 1.0)[:, None]
    return c, np.zeros_like(c)


def _fence(c, u, z, zb, zt, g, cond):
    c = c * np.where(_frac(u / 0.2) < 0.3, 0.55, 1.0)[:, None]
    return c, np.zeros_like(c)


def _hedge(c, u, z, zb, zt, g, cond):
    c = (
        c
        * (0.7 + 0.6 * hash01(g, np.floor(u / 0.35).astype(np.int64), np.floor(z / 0.35).astype(np.int64), seed=4))[
            :, None
        ]
    )
    snow = (cond.snow_cover * (z > zt - 0.4))[:, None]
    return c * (1 - snow) + _SNOW * snow, np.zeros_like(c)


def _car(c, u, z, zb, zt, g, cond):
    glass = z > zb + 0.62 * (zt - zb)
    c = c.copy()
    c[glass] = _GLASS + 0.3 * np.asarray(cond.sky_horizon)
    c[z < 0.35] = 0.05
    snow = (cond.snow_cover * (z > zt - 0.12))[:, None]
    return c * (1 - snow) + _SNOW * snow, np.zeros_like(c)


def _pole(c, u, z, zb, zt, g, cond):
    head = (z > zt - 0.35) & (zt > 5.0)
    c = c.copy()
    c[head] = (0.8, 0.8, 0.75)
    e = np.zeros_like(c)
    e[head] = np.array([1.0, 0.9, 0.7]) * cond.lamp_glow
    return c, e


def _trunk(c, u, z, zb, zt, g, cond):
    return c * (0.8 + 0.4 * hash01(g, np.floor(u / 0.12).astype(np.int64), seed=5))[:, None], np.zeros_like(c)


def _crown(c, u, z, zb, zt, g, cond):
    c = (
        c
        * (0.6 + 0.8 * hash01(g, np.floor(u / 0.45).astype(np.int64), np.floor(z / 0.45).astype(np.int64), seed=6))[
            :, None
        ]
    )
    snow = 0.5 * cond.snow_cover
    return c * (1 - snow) + _SNOW * snow, np.zeros_like(c)


def _ground(scene: RunScene, p: np.ndarray, dist: np.ndarray, cond: Condition) -> np.ndarray:
    """Albedo (N, 3) of road, sidewalk and yards at ground points ``p`` (N, 2)."""
    x, y = p[:, 0], p[:, 1]

    def nearest(lines: np.ndarray, v: np.ndarray) -> np.ndarray:
        i = np.clip(np.searchsorted(lines, v), 1, lines.size - 1)
        return np.minimum(np.abs(v - lines[i - 1]), np.abs(lines[i] - v))

    dx, dy = nearest(scene.xs, x), nearest(scene.ys, y)
    rw, sw = scene.road_half_width, scene.sidewalk
    on_v, on_h = dx < rw, dy < rw
    road = on_v | on_h
    d = np.minimum(dx, dy)
    walk = ~road & (d < rw + sw)
    ix, iy = np.floor(x / 0.7).astype(np.int64), np.floor(y / 0.7).astype(np.int64)
    noise = hash01(ix, iy, seed=7)
    out = np.empty((x.size, 3))
    out[:] = np.array([0.30, 0.38, 0.20]) * (0.8 + 0.4 * noise)[:, None]  # yards
    slab = (_frac(x / 1.8) < 0.05) | (_frac(y / 1.8) < 0.05)
    out[walk] = np.array([0.58, 0.56, 0.53]) * np.where(slab[walk], 0.82, 1.0)[:, None]
    out[road] = np.array([0.27, 0.27, 0.29]) * (0.92 + 0.16 * noise[road])[:, None]
    mark = (on_v & ~on_h & (dx < 0.13) & (_frac(y / 9.0) < 0.45)) | (
        on_h & ~on_v & (dy < 0.13) & (_frac(x / 9.0) < 0.45)
    )
    out[mark] = (0.85, 0.85, 0.8)
    kerb = (d > rw - 0.25) & (d < rw + 0.05)
    out[kerb] = (0.62, 0.62, 0.6)
    if cond.wet > 0:
        sheen = cond.wet * 0.3 * np.asarray(cond.sky_horizon)[None] * (1.0 - np.exp(-dist / 15.0))[:, None]
        damp = np.where(road, 1.0 - 0.4 * cond.wet, np.where(walk, 1.0 - 0.25 * cond.wet, 1.0))[:, None]
        out = out * damp + np.where(road[:, None], sheen, 0.0)
    if cond.snow_cover > 0:
        s = np.where(road, 0.55, 1.0)[:, None] * cond.snow_cover
        out = out * (1 - s) + _SNOW[None] * s
    return out


def _sky(cond: Condition, az: np.ndarray, elev: np.ndarray, phase: np.ndarray) -> np.ndarray:
    """Sky colour (N, 3) at azimuths / elevations (radians)."""
    t = np.clip(elev / 0.6, 0.0, 1.0)[:, None]
    base = np.asarray(cond.sky_horizon)[None] * (1 - t) + np.asarray(cond.sky_top)[None] * t
    wave = np.sin(3 * az + phase[0] + 2.0 * np.sin(5 * elev + phase[1])) * np.sin(7 * az + 4 * elev + phase[2])
    cloud = (np.clip(0.5 + 0.6 * wave, 0.0, 1.0) ** 2 * cond.cloudiness)[:, None]
    grey = 1.1 * np.mean(cond.sky_horizon)
    return base * (1 - cloud) + grey * cloud


def _box_blur(img: np.ndarray, r: int) -> np.ndarray:
    """Separable box blur of radius ``r`` pixels with edge padding. (H, W, 3) -> (H, W, 3)."""
    if r <= 0:
        return img
    H, W = img.shape[:2]
    p = img[np.clip(np.arange(-r, H + r), 0, H - 1)]
    acc = p[:H].copy()
    for i in range(1, 2 * r + 1):
        acc += p[i : H + i]
    p = acc[:, np.clip(np.arange(-r, W + r), 0, W - 1)]
    out = p[:, :W].copy()
    for i in range(1, 2 * r + 1):
        out += p[:, i : W + i]
    return out * np.float32(1.0 / (2 * r + 1) ** 2)


def _weather(img: np.ndarray, cond: Condition, rng: np.random.Generator) -> np.ndarray:
    """Blur, lens drops, rain streaks and snowflakes."""
    H, W, _ = img.shape
    img = _box_blur(img, cond.blur_px)
    if cond.drops > 0:
        for _ in range(cond.drops):  # lens drops: a disc washed out towards the local mean colour
            cy, cx, r = rng.uniform(0, H), rng.uniform(0, W), rng.uniform(0.03, 0.08) * W
            y0, y1 = max(int(cy - r) - 4, 0), min(int(cy + r) + 5, H)
            x0, x1 = max(int(cx - r) - 4, 0), min(int(cx + r) + 5, W)
            if y1 <= y0 or x1 <= x0:
                continue
            yy, xx = np.mgrid[y0:y1, x0:x1]
            inside = (yy - cy) ** 2 + (xx - cx) ** 2 < r * r
            win = img[y0:y1, x0:x1]
            win[inside] = 0.45 * win[inside] + 0.6 * win.reshape(-1, 3).mean(axis=0)
    if cond.rain_streaks > 0:
        n = cond.rain_streaks
        y0, x0 = rng.uniform(-10, H, n), rng.uniform(0, W, n)
        length = rng.integers(4, 12, n)
        slant = rng.uniform(0.1, 0.25)
        t = np.arange(12)
        keep = t[None] < length[:, None]
        ys = (y0[:, None] + t[None]).astype(np.int64)[keep]
        xs = (x0[:, None] + slant * t[None]).astype(np.int64)[keep]
        ok = (ys >= 0) & (ys < H) & (xs >= 0) & (xs < W)
        np.add.at(img, (ys[ok], xs[ok]), 0.12)
    if cond.snowflakes > 0:
        n = cond.snowflakes
        ys, xs = rng.integers(0, H, n), rng.integers(0, W, n)
        big = rng.random(n) < 0.2
        img[ys, xs] = 0.2 * img[ys, xs] + 0.8 * _SNOW
        yb, xb = np.minimum(ys[big] + 1, H - 1), np.minimum(xs[big] + 1, W - 1)
        for yy_, xx_ in ((yb, xs[big]), (ys[big], xb), (yb, xb)):
            img[yy_, xx_] = 0.2 * img[yy_, xx_] + 0.8 * _SNOW
    return img
