"""The scene one traversal sees: the static town, that run's parked cars, and the optional murals."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from minklocpp.data.synthetic.raycast import GridIndex, Primitives
from minklocpp.data.synthetic.regions import Box, in_boxes
from minklocpp.data.synthetic.town import FACADE, Materials, Town


@dataclass(frozen=True)
class Murals:
    """Luminous murals on façades (the image shortcut; no geometry, so the LiDAR never sees them).

    Attributes:
        on: (P,) bool, the primitive carries a mural.
        s0: (P,) float64 route arc length at texture coordinate ``u0`` of the primitive.
        slope: (P,) float64 d(route arc length)/du along the façade (+-1 on a façade parallel to the route).
        u0: (P,) float64 texture coordinate where ``s0`` applies.
        periods_m: (3,) periods of the R, G, B sinusoids of the colour code (about 530, 370, 230 m,
            each dividing the loop length so the code is continuous where the loop closes); phases: (3,) radians.
        z_range: (bottom, top) height band of the murals (metres).
        hidden_in: held-out boxes grown by ``shortcut_margin_m`` (local metres, see :func:`regions.to_local`):
            a frame whose camera lies inside one shows no mural, so no evaluation image ever does.
    """

    on: np.ndarray
    s0: np.ndarray
    slope: np.ndarray
    u0: np.ndarray
    periods_m: np.ndarray
    phases: np.ndarray
    z_range: tuple[float, float]
    hidden_in: tuple[Box, ...]

    def shown_from(self, xy: np.ndarray) -> np.ndarray:
        """(B,) bool: frames taken from camera positions ``xy`` (B, 2) (local x, y) that show murals."""
        return ~in_boxes(xy[:, 1], xy[:, 0], self.hidden_in)

    def colour(self, s: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Mural colour (N, 3) in [0, 1] at route arc lengths ``s`` (N,) and façade coordinates ``u`` (N,).

        A place code (three slow sinusoids of ``s``) in alternating 1.2 m stripes of the code and its
        counterpart shifted by a third of the periods; both change by a few percent over 10 m.
        """
        a = 0.5 + 0.5 * np.sin(2 * np.pi * s[:, None] / self.periods_m[None] + self.phases[None])
        b = 0.5 + 0.5 * np.sin(2 * np.pi * s[:, None] / self.periods_m[None] + self.phases[None] + 2.1)
        stripe = (np.floor(u / 1.2).astype(np.int64) % 2 == 0)[:, None]
        return 0.1 + 0.9 * np.where(stripe, a, b)


def place_murals(
    town: Town,
    line_pts: np.ndarray,
    held_out: list[Box],
    margin_m: float,
    rng: np.random.Generator,
    z_range: tuple[float, float] = (0.5, 20.0),
) -> Murals:
    """Put a mural on every façade that faces the route outside all ``held_out`` boxes, and hide the
    murals from every frame taken within ``margin_m`` of a held-out box.

    Args:
        line_pts: (N, 2) dense route centreline; its arc length is the place code.
        held_out: test and validation boxes (local metres, see :func:`regions.to_local`).
    """
    prims, mats = town.prims, town.materials
    P = prims.num_segments + prims.num_circles
    on = np.zeros(P, dtype=bool)
    s0, slope, u0 = np.zeros(P), np.zeros(P), np.zeros(P)
    seg_len = np.linalg.norm(line_pts - np.roll(line_pts, 1, axis=0), axis=1)
    arc = np.cumsum(seg_len) - seg_len[0]
    tree = cKDTree(line_pts)
    S = prims.num_segments
    a, b = prims.seg_a, prims.seg_b
    mid = 0.5 * (a + b)
    d_mid, i_mid = tree.query(mid)
    _, i_a = tree.query(a)
    _, i_b = tree.query(b)
    to_route = line_pts[i_mid] - mid
    facing = (to_route * mats.normal[:S]).sum(1) > 0.7 * np.maximum(d_mid, 1e-9)
    length = np.linalg.norm(b - a, axis=1)
    ds = arc[i_b] - arc[i_a]
    parallel = np.abs(np.abs(ds) - length) < 0.3 * length
    near = d_mid < town.cfg.road_half_width_m + town.cfg.sidewalk_m + town.cfg.setback_m[1] + 10.0
    tall = prims.seg_z[:, 1] > z_range[0] + 2.0
    ok = (mats.kind[:S] == FACADE) & ~prims.seg_two_sided & facing & parallel & near & tall & (length > 3.0)
    if held_out:
        ok &= ~in_boxes(mid[:, 1], mid[:, 0], held_out)
    idx = np.nonzero(ok)[0]
    on[idx] = True
    s0[idx] = arc[i_a[idx]]
    slope[idx] = np.sign(ds[idx])
    u0[idx] = prims.seg_u0[idx]
    loop = float(arc[-1] + seg_len[0])
    periods = loop / np.maximum(np.round(loop / np.array([530.0, 370.0, 230.0])), 1.0)  # periodic around the loop
    hidden = tuple((float(n), float(e), float(h + margin_m)) for n, e, h in held_out)
    return Murals(on, s0, slope, u0, periods, rng.uniform(0, 2 * np.pi, 3), z_range, hidden)


def no_murals(num_prims: int) -> Murals:
    """An empty mural set (``image_shortcut`` off)."""
    z = np.zeros(num_prims)
    return Murals(np.zeros(num_prims, bool), z, z, z, np.ones(3), np.zeros(3), (0.0, 0.0), ())


@dataclass(frozen=True)
class RunScene:
    """Everything a sensor of one traversal can see.

    Attributes:
        prims, materials: static town plus this run's cars (segments first, then circles).
        index: spatial index over ``prims``.
        murals: per-primitive murals (cars never carry one).
        lamps: (L, 3) lamp heads; xs, ys: street-line coordinates; road_half_width, sidewalk: metres.
        window_seed: per-run seed of which windows are lit.
    """

    prims: Primitives
    materials: Materials
    index: GridIndex
    murals: Murals
    lamps: np.ndarray
    xs: np.ndarray
    ys: np.ndarray
    road_half_width: float
    sidewalk: float
    window_seed: int

    @staticmethod
    def assemble(town: Town, cars: tuple[Primitives, Materials], murals: Murals, window_seed: int) -> RunScene:
        car_prims, car_mats = cars
        prims, maps = Primitives.concat([town.prims, car_prims])
        static_map, car_map = maps
        P = prims.num_segments + prims.num_circles
        order = np.empty(P, dtype=np.int64)
        order[static_map] = np.arange(static_map.size)
        order[car_map] = static_map.size + np.arange(car_map.size)
        materials = Materials.concat([town.materials, car_mats]).take(order)
        pad = lambda x: np.concatenate([x, np.zeros(car_map.size, dtype=x.dtype)])[order]  # noqa: E731
        murals_all = Murals(
            pad(murals.on),
            pad(murals.s0),
            pad(murals.slope),
            pad(murals.u0),
            murals.periods_m,
            murals.phases,
            murals.z_range,
            murals.hidden_in,
        )
        return RunScene(
            prims,
            materials,
            GridIndex(prims),
            murals_all,
            town.lamps,
            town.xs,
            town.ys,
            town.cfg.road_half_width_m,
            town.cfg.sidewalk_m,
            window_seed,
        )
