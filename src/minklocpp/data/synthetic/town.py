"""The procedural town: a street grid, a loop route through it, buildings, street furniture, parking.

Everything static here is shared by all traversals, so the same place looks (and scans) the same in
every run; only the parked cars (:func:`sample_cars`) change between runs.

Coordinates are local metres: x = easting - ``origin_easting``, y = northing - ``origin_northing``,
with the origin at the south-west street crossing of the route grid.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from minklocpp.data.synthetic.raycast import Primitives

# material kinds
FACADE, WALL, FENCE, HEDGE, CAR, POLE, TRUNK, CROWN, SIGN = range(9)
# façade surface patterns
PLAIN, BRICK, BANDS, PILASTERS, PANELS = range(5)

_FACADE_PALETTE = np.array(
    [
        [0.80, 0.72, 0.56],  # Oxford sandstone
        [0.72, 0.64, 0.48],  # darker limestone
        [0.56, 0.28, 0.20],  # red brick
        [0.40, 0.23, 0.18],  # dark brick
        [0.90, 0.87, 0.78],  # cream render
        [0.93, 0.93, 0.91],  # white render
        [0.60, 0.60, 0.60],  # concrete
        [0.45, 0.47, 0.50],  # dark grey cladding
        [0.62, 0.72, 0.80],  # pastel blue
        [0.70, 0.80, 0.66],  # pastel green
        [0.86, 0.68, 0.66],  # pastel pink
        [0.84, 0.74, 0.42],  # ochre
    ]
)
_CAR_PALETTE = np.array(
    [
        [0.92, 0.92, 0.92],
        [0.08, 0.08, 0.09],
        [0.62, 0.63, 0.66],
        [0.35, 0.36, 0.38],
        [0.70, 0.08, 0.08],
        [0.10, 0.20, 0.55],
        [0.10, 0.32, 0.18],
        [0.85, 0.75, 0.20],
        [0.55, 0.30, 0.12],
        [0.40, 0.10, 0.35],
    ]
)
_SIGN_PALETTE = np.array(
    [[0.05, 0.25, 0.75], [0.80, 0.05, 0.05], [0.95, 0.95, 0.95], [0.05, 0.45, 0.15], [0.95, 0.75, 0.05]]
)


@dataclass
class TownConfig:
    """Street grid, route and object statistics of the town.

    The route is the boundary of the blocks marked ``#`` in ``route_map`` (rows north to south, one
    character per block column west to east); it must be one simple loop. One ring of extra blocks
    of ``margin_block_m`` surrounds the grid so the route has buildings on both sides everywhere.
    Ranges are ``(low, high)`` of a uniform draw.

    The town's character (issue 31: ``data=synthetic_campus`` / ``_residential`` / ``_business``) is set by the
    statistics below; three of them were constants of the standard town and default to its values, so that its bytes
    stay as they were: ``gap_tree_prob`` (an unfilled gap between buildings holds a tree), ``gap_fill_weights``
    (relative odds of a wall, fence or hedge filling a gap; None: equal odds, drawn as the standard town draws them)
    and ``tower_floors`` (the extra floors of a tower, inclusive range).
    """

    origin_northing: float = 5734850.0
    origin_easting: float = 619700.0
    block_widths_m: list[float] = field(default_factory=lambda: [112.0, 94.0, 126.0, 101.0, 88.0])
    block_heights_m: list[float] = field(default_factory=lambda: [96.0, 118.0, 86.0, 107.0, 92.0])
    route_map: list[str] = field(default_factory=lambda: ["##.##", "#..#.", "####.", "#.###", "#...#"])
    margin_block_m: float = 90.0
    road_half_width_m: float = 6.5
    sidewalk_m: float = 3.5
    building_width_m: tuple[float, float] = (7.0, 26.0)
    building_depth_m: tuple[float, float] = (9.0, 20.0)
    floors: tuple[int, int] = (1, 7)
    floor_height_m: tuple[float, float] = (3.0, 3.8)
    setback_m: tuple[float, float] = (0.5, 5.0)
    flush_prob: float = 0.5
    gap_prob: float = 0.3
    gap_m: tuple[float, float] = (2.0, 10.0)
    tower_prob: float = 0.15
    window_prob: float = 0.9
    shop_prob: float = 0.35
    gap_fill_prob: float = 0.7
    lamp_spacing_m: float = 30.0
    tree_side_prob: float = 0.45
    tree_spacing_m: tuple[float, float] = (8.0, 16.0)
    sign_side_prob: float = 0.5
    parking_side_prob: float = 0.6
    parking_pitch_m: float = 6.0
    intersection_clearance_m: float = 14.0
    gap_tree_prob: float = 0.5
    gap_fill_weights: tuple[float, float, float] | None = None
    tower_floors: tuple[int, int] = (2, 5)

    def __post_init__(self) -> None:
        if not 0.0 <= float(self.gap_tree_prob) <= 1.0:
            raise ValueError(f"town.gap_tree_prob must lie in [0, 1], got {self.gap_tree_prob}")
        w = self.gap_fill_weights
        if w is not None and (len(w) != 3 or min(float(x) for x in w) < 0 or not sum(float(x) for x in w) > 0):
            raise ValueError(
                f"town.gap_fill_weights must be 3 weights >= 0 (wall, fence, hedge) with a positive sum, "
                f"or null, got {list(w)}"
            )
        lo, hi = self.tower_floors
        if not 0 <= int(lo) <= int(hi):
            raise ValueError(
                f"town.tower_floors must be [low, high] with 0 <= low <= high, got {list(self.tower_floors)}"
            )


@dataclass(frozen=True)
class Materials:
    """Per-primitive appearance, indexed by global primitive id.

    Attributes:
        kind: (P,) int8 material kind (FACADE, WALL, ...).
        colour: (P, 3) float32 base albedo in [0, 1].
        group: (P,) int64 object id (a building, a car), used to hash per-object details.
        pattern: (P,) int8 façade pattern; windows: (P,) bool; shop: (P,) bool ground-floor shop front.
        floor_h, win_sp, win_w, win_h: (P,) float32 window grid (floor height, spacing, window width and height).
        accent: (P, 3) float32 second colour (shop sign, brick mortar, stripes, car glass tint).
        normal: (P, 2) float64 outward unit normal of a segment (0 for circles).
    """

    kind: np.ndarray
    colour: np.ndarray
    group: np.ndarray
    pattern: np.ndarray
    windows: np.ndarray
    shop: np.ndarray
    floor_h: np.ndarray
    win_sp: np.ndarray
    win_w: np.ndarray
    win_h: np.ndarray
    accent: np.ndarray
    normal: np.ndarray

    @staticmethod
    def concat(parts: list[Materials]) -> Materials:
        return Materials(
            *(np.concatenate([getattr(p, n) for p in parts], axis=0) for n in Materials.__dataclass_fields__)
        )

    def take(self, ids: np.ndarray) -> Materials:
        return Materials(*(getattr(self, n)[ids] for n in Materials.__dataclass_fields__))


class _Builder:
    """Accumulates segments and circles with their materials."""

    def __init__(self) -> None:
        self.seg: list[tuple] = []
        self.circ: list[tuple] = []
        self.seg_mat: list[dict] = []
        self.circ_mat: list[dict] = []
        self.next_group = 0

    def new_group(self) -> int:
        self.next_group += 1
        return self.next_group

    def segment(self, a, b, z0: float, z1: float, two_sided: bool, u0: float, **mat) -> None:
        self.seg.append((tuple(a), tuple(b), (z0, z1), two_sided, u0))
        self.seg_mat.append(mat)

    def rectangle(self, corners: np.ndarray, z0: float, z1: float, **mat) -> None:
        """(4, 2) corners in counter-clockwise order; texture coordinates run around the perimeter."""
        u = 0.0
        for i in range(4):
            a, b = corners[i], corners[(i + 1) % 4]
            self.segment(a, b, z0, z1, False, u, **mat)
            u += float(np.hypot(*(b - a)))

    def circle(self, c, r: float, z0: float, z1: float, ellipsoid: bool, **mat) -> None:
        self.circ.append((tuple(c), r, (z0, z1), ellipsoid))
        self.circ_mat.append(mat)

    def build(self) -> tuple[Primitives, Materials]:
        S, C = len(self.seg), len(self.circ)
        a = np.array([s[0] for s in self.seg], dtype=np.float64).reshape(S, 2)
        b = np.array([s[1] for s in self.seg], dtype=np.float64).reshape(S, 2)
        prims = Primitives(
            seg_a=a,
            seg_b=b,
            seg_z=np.array([s[2] for s in self.seg], dtype=np.float64).reshape(S, 2),
            seg_two_sided=np.array([s[3] for s in self.seg], dtype=bool).reshape(S),
            seg_u0=np.array([s[4] for s in self.seg], dtype=np.float64).reshape(S),
            circ_c=np.array([c[0] for c in self.circ], dtype=np.float64).reshape(C, 2),
            circ_r=np.array([c[1] for c in self.circ], dtype=np.float64).reshape(C),
            circ_z=np.array([c[2] for c in self.circ], dtype=np.float64).reshape(C, 2),
            circ_ellipsoid=np.array([c[3] for c in self.circ], dtype=bool).reshape(C),
        )
        e = b - a
        ln = np.maximum(np.hypot(e[:, 0], e[:, 1]), 1e-12)
        normals = np.concatenate([np.stack([e[:, 1] / ln, -e[:, 0] / ln], axis=1), np.zeros((C, 2))])
        mats = self.seg_mat + self.circ_mat
        P = S + C

        def col(name: str, default, dtype, width: int | None = None) -> np.ndarray:
            vals = [m.get(name, default) for m in mats]
            shape = (P,) if width is None else (P, width)
            return np.array(vals, dtype=dtype).reshape(shape)

        materials = Materials(
            kind=col("kind", FACADE, np.int8),
            colour=col("colour", (0.5, 0.5, 0.5), np.float32, 3),
            group=col("group", 0, np.int64),
            pattern=col("pattern", PLAIN, np.int8),
            windows=col("windows", False, bool),
            shop=col("shop", False, bool),
            floor_h=col("floor_h", 3.3, np.float32),
            win_sp=col("win_sp", 3.0, np.float32),
            win_w=col("win_w", 1.2, np.float32),
            win_h=col("win_h", 1.5, np.float32),
            accent=col("accent", (0.2, 0.2, 0.2), np.float32, 3),
            normal=normals,
        )
        return prims, materials


@dataclass(frozen=True)
class ParkingSlots:
    """Parallel-parking slots along the kerbs.

    Attributes:
        centre: (Q, 2) slot centres; direction: (Q, 2) unit vectors along the street.
    """

    centre: np.ndarray
    direction: np.ndarray


def route_polygon(cfg: TownConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The route loop from ``route_map``.

    Returns:
        vertices: (M, 2) corners of the loop, counter-clockwise (blocks inside on the left);
        xs, ys: street-line coordinates of the route grid (len(block_widths)+1, len(block_heights)+1).
    """
    widths, heights = list(cfg.block_widths_m), list(cfg.block_heights_m)
    rows = list(cfg.route_map)
    if len(rows) != len(heights) or any(len(r) != len(widths) for r in rows):
        raise ValueError(
            f"route_map must have {len(heights)} rows (block_heights_m) of {len(widths)} characters "
            f"(block_widths_m), got {[len(r) for r in rows]}"
        )
    if any(w < 4 * 9.0 for w in widths + heights):
        raise ValueError("every block must be at least 36 m long so corners can be rounded")
    xs = np.concatenate([[0.0], np.cumsum(widths)])
    ys = np.concatenate([[0.0], np.cumsum(heights)])
    inside = np.array([[rows[len(heights) - 1 - j][i] == "#" for j in range(len(heights))] for i in range(len(widths))])
    if not inside.any():
        raise ValueError("route_map marks no block with '#'")

    def cell(i: int, j: int) -> bool:
        return 0 <= i < inside.shape[0] and 0 <= j < inside.shape[1] and bool(inside[i, j])

    nxt: dict[tuple[int, int], tuple[int, int]] = {}
    for i, j in zip(*np.nonzero(inside)):
        for nb, a, b in (
            ((i, j - 1), (i, j), (i + 1, j)),
            ((i + 1, j), (i + 1, j), (i + 1, j + 1)),
            ((i, j + 1), (i + 1, j + 1), (i, j + 1)),
            ((i - 1, j), (i, j + 1), (i, j)),
        ):
            if not cell(*nb):
                if a in nxt:
                    raise ValueError(
                        f"route_map: the loop touches itself at grid vertex {a} (blocks meeting only at a corner)"
                    )
                nxt[a] = b
    start = min(nxt)
    loop, v = [start], nxt[start]
    while v != start:
        loop.append(v)
        v = nxt[v]
        if len(loop) > len(nxt):
            break
    if len(loop) != len(nxt):
        raise ValueError("route_map: the marked blocks must form one region without holes (a single loop)")
    pts = np.array([[xs[i], ys[j]] for i, j in loop], dtype=np.float64)
    # keep only the corners
    prev, nxt_pts = np.roll(pts, 1, axis=0), np.roll(pts, -1, axis=0)
    d0, d1 = pts - prev, nxt_pts - pts
    turn = np.abs(d0[:, 0] * d1[:, 1] - d0[:, 1] * d1[:, 0]) > 1e-9
    return pts[turn], xs, ys


def route_grid_vertices(cfg: TownConfig) -> set[tuple[int, int]]:
    """Grid vertices (i, j) on the route loop, in route-grid indices."""
    verts, xs, ys = route_polygon(cfg)
    out: set[tuple[int, int]] = set()
    vi = [(int(np.searchsorted(xs, x)), int(np.searchsorted(ys, y))) for x, y in verts]
    for (i0, j0), (i1, j1) in zip(vi, vi[1:] + vi[:1]):
        if i0 == i1:
            for j in range(min(j0, j1), max(j0, j1) + 1):
                out.add((i0, j))
        else:
            for i in range(min(i0, i1), max(i0, i1) + 1):
                out.add((i, j0))
    return out


@dataclass
class Town:
    """The static scene.

    Attributes:
        cfg: the configuration it was built from.
        route: (M, 2) loop corners (counter-clockwise); xs, ys: all street-line coordinates.
        prims, materials: static primitives and their appearance.
        lamps: (L, 3) street-lamp heads (x, y, z).
        parking: kerb-side parking slots.
    """

    cfg: TownConfig
    route: np.ndarray
    xs: np.ndarray
    ys: np.ndarray
    prims: Primitives
    materials: Materials
    lamps: np.ndarray
    parking: ParkingSlots

    @staticmethod
    def build(cfg: TownConfig, rng: np.random.Generator) -> Town:
        """Lay out buildings, walls, lamps, trees, signs and parking along every street of the blocks next to the
        route."""
        route, rxs, rys = route_polygon(cfg)
        on_route = route_grid_vertices(cfg)
        m = cfg.margin_block_m
        xs = np.concatenate([[rxs[0] - m], rxs, [rxs[-1] + m]])
        ys = np.concatenate([[rys[0] - m], rys, [rys[-1] + m]])
        bld = _Builder()
        lamps: list[tuple[float, float, float]] = []
        slots_c: list[np.ndarray] = []
        slots_d: list[np.ndarray] = []
        off = cfg.road_half_width_m + cfg.sidewalk_m
        for i in range(len(xs) - 1):
            for j in range(len(ys) - 1):
                # padded block (i, j) has route-grid corners (i-1..i, j-1..j)
                corners = {(i - 1 + a, j - 1 + b) for a in (0, 1) for b in (0, 1)}
                if not corners & on_route:
                    continue
                x0, x1, y0, y1 = xs[i], xs[i + 1], ys[j], ys[j + 1]
                ix0, ix1, iy0, iy1 = x0 + off, x1 - off, y0 + off, y1 - off
                sides = (
                    (np.array([ix0, iy0]), np.array([1.0, 0.0]), ix1 - ix0, False),
                    (np.array([ix1, iy0]), np.array([0.0, 1.0]), iy1 - iy0, True),
                    (np.array([ix1, iy1]), np.array([-1.0, 0.0]), ix1 - ix0, False),
                    (np.array([ix0, iy1]), np.array([0.0, -1.0]), iy1 - iy0, True),
                )
                d_corner = cfg.building_depth_m[1] + cfg.setback_m[1] + 1.0
                for a, t, length, short in sides:
                    nin = np.array([-t[1], t[0]])
                    lo, hi = (d_corner, length - d_corner) if short else (0.0, length)
                    _frontage(bld, cfg, rng, a, t, nin, lo, hi)
                    _street_furniture(
                        bld, cfg, rng, a - nin * off - t * off, t, nin, length + 2 * off, lamps, slots_c, slots_d
                    )
        prims, materials = bld.build()
        parking = ParkingSlots(
            np.array(slots_c, dtype=np.float64).reshape(-1, 2), np.array(slots_d, dtype=np.float64).reshape(-1, 2)
        )
        return Town(cfg, route, xs, ys, prims, materials, np.array(lamps, dtype=np.float64).reshape(-1, 3), parking)


def _frontage(
    bld: _Builder,
    cfg: TownConfig,
    rng: np.random.Generator,
    a: np.ndarray,
    t: np.ndarray,
    nin: np.ndarray,
    lo: float,
    hi: float,
) -> None:
    """Buildings, gaps, walls, fences and hedges along one block side, from ``lo`` to ``hi`` metres."""
    p = lo
    w_min = cfg.building_width_m[0]
    while hi - p >= w_min:
        if p > lo and rng.random() < cfg.gap_prob:
            g = min(rng.uniform(*cfg.gap_m), hi - p)
            if rng.random() < cfg.gap_fill_prob:
                if cfg.gap_fill_weights is None:  # the standard town's draw
                    kind = int(rng.choice([WALL, FENCE, HEDGE]))
                else:
                    w = np.asarray(cfg.gap_fill_weights, dtype=np.float64)
                    kind = int(rng.choice([WALL, FENCE, HEDGE], p=w / w.sum()))
                h = {WALL: rng.uniform(1.2, 2.4), FENCE: rng.uniform(1.0, 1.9), HEDGE: rng.uniform(1.1, 2.0)}[kind]
                colour = {
                    WALL: _jitter(rng, _FACADE_PALETTE[rng.choice([0, 1, 2, 6])], 0.05),
                    FENCE: _jitter(rng, np.array([0.45, 0.32, 0.2]), 0.06),
                    HEDGE: _jitter(rng, np.array([0.16, 0.34, 0.12]), 0.04),
                }[kind]
                s0, s1 = a + t * p + nin * 0.2, a + t * (p + g) + nin * 0.2
                bld.segment(
                    s0, s1, 0.0, h, True, 0.0, kind=kind, colour=colour, group=bld.new_group(), accent=colour * 0.6
                )
            elif rng.random() < cfg.gap_tree_prob:
                _tree(bld, rng, a + t * (p + g / 2) + nin * rng.uniform(2.5, 5.0), scale=1.1)
            p += g
            continue
        w = min(rng.uniform(*cfg.building_width_m), hi - p)
        if hi - p - w < w_min:
            w = hi - p
        sb = 0.0 if rng.random() < cfg.flush_prob else rng.uniform(*cfg.setback_m)
        d = rng.uniform(*cfg.building_depth_m)
        floors = int(rng.integers(cfg.floors[0], cfg.floors[1] + 1))
        fh = rng.uniform(*cfg.floor_height_m)
        height = floors * fh + rng.uniform(0.3, 1.5)
        mat = _facade_material(bld, cfg, rng, fh)
        f0 = a + t * p + nin * sb
        bld.rectangle(np.array([f0, f0 + t * w, f0 + t * w + nin * d, f0 + nin * d]), 0.0, height, **mat)
        if rng.random() < cfg.tower_prob and w > 10.0:
            tw = rng.uniform(0.4, 0.8) * w
            ts = rng.uniform(0.0, w - tw)
            back = rng.uniform(2.0, 4.0)
            g0 = f0 + t * ts + nin * back
            extra = int(rng.integers(cfg.tower_floors[0], cfg.tower_floors[1] + 1)) * fh
            bld.rectangle(
                np.array([g0, g0 + t * tw, g0 + t * tw + nin * (d - back), g0 + nin * (d - back)]),
                0.0,
                height + extra,
                **mat,
            )
        p += w


def _facade_material(bld: _Builder, cfg: TownConfig, rng: np.random.Generator, floor_h: float) -> dict:
    colour = _jitter(rng, _FACADE_PALETTE[rng.integers(len(_FACADE_PALETTE))], 0.05)
    pattern = int(rng.choice([PLAIN, BRICK, BANDS, PILASTERS, PANELS], p=[0.3, 0.25, 0.15, 0.15, 0.15]))
    shop = bool(rng.random() < cfg.shop_prob)
    accent = _SIGN_PALETTE[rng.integers(len(_SIGN_PALETTE))] if shop else colour * rng.uniform(0.6, 0.85)
    win_sp = rng.uniform(2.2, 4.5)
    return dict(
        kind=FACADE,
        colour=colour,
        group=bld.new_group(),
        pattern=pattern,
        windows=bool(rng.random() < cfg.window_prob),
        shop=shop,
        floor_h=floor_h,
        win_sp=win_sp,
        win_w=win_sp * rng.uniform(0.35, 0.65),
        win_h=floor_h * rng.uniform(0.35, 0.6),
        accent=accent,
    )


def _street_furniture(
    bld: _Builder,
    cfg: TownConfig,
    rng: np.random.Generator,
    kerb_start: np.ndarray,
    t: np.ndarray,
    nin: np.ndarray,
    length: float,
    lamps: list,
    slots_c: list,
    slots_d: list,
) -> None:
    """Lamps, trees, sign poles and parking slots along one block side.

    ``kerb_start`` is where this side's street centreline meets the previous cross street; the kerb is
    ``road_half_width_m`` inside, the sidewalk after it.
    """
    rw, sw, clear = cfg.road_half_width_m, cfg.sidewalk_m, cfg.intersection_clearance_m
    lo, hi = rw + sw + 2.0, length - rw - sw - 2.0
    lamp_ps = []
    p = lo + rng.uniform(0, cfg.lamp_spacing_m / 2)
    while p < hi:
        lamp_ps.append(p)
        c = kerb_start + t * p + nin * (rw + 0.5)
        top = rng.uniform(6.0, 7.5)
        bld.circle(c, 0.13, 0.0, top, False, kind=POLE, colour=(0.22, 0.23, 0.24), group=bld.new_group())
        lamps.append((c[0], c[1], top))
        p += cfg.lamp_spacing_m + rng.uniform(-4.0, 4.0)
    if rng.random() < cfg.tree_side_prob:
        p = lo + rng.uniform(0, 6.0)
        while p < hi:
            if all(abs(p - q) > 2.5 for q in lamp_ps):
                _tree(bld, rng, kerb_start + t * p + nin * (rw + sw * 0.55), scale=1.0)
            p += rng.uniform(*cfg.tree_spacing_m)
    if rng.random() < cfg.sign_side_prob:
        p = rng.uniform(lo, hi) if hi > lo else lo
        c = kerb_start + t * p + nin * (rw + 0.35)
        bld.circle(c, 0.05, 0.0, 2.9, False, kind=POLE, colour=(0.5, 0.5, 0.52), group=bld.new_group())
        face = _SIGN_PALETTE[rng.integers(len(_SIGN_PALETTE))]
        half = rng.uniform(0.3, 0.5)
        bld.segment(
            c - t * half - nin * 0.06,
            c + t * half - nin * 0.06,
            2.0,
            2.9,
            True,
            0.0,
            kind=SIGN,
            colour=face,
            group=bld.new_group(),
        )
    if rng.random() < cfg.parking_side_prob:
        p = clear
        while p + cfg.parking_pitch_m <= length - clear:
            slots_c.append(kerb_start + t * (p + cfg.parking_pitch_m / 2) + nin * (rw - 1.15))
            slots_d.append(t.copy())
            p += cfg.parking_pitch_m


def _tree(bld: _Builder, rng: np.random.Generator, c: np.ndarray, scale: float) -> None:
    trunk_h = rng.uniform(2.0, 3.2) * scale
    r = rng.uniform(1.6, 3.0) * scale
    hz = rng.uniform(1.8, 3.0) * scale
    g = bld.new_group()
    bld.circle(
        c,
        rng.uniform(0.15, 0.3),
        0.0,
        trunk_h + hz * 0.5,
        False,
        kind=TRUNK,
        colour=_jitter(rng, np.array([0.33, 0.24, 0.16]), 0.04),
        group=g,
    )
    bld.circle(
        c,
        r,
        trunk_h - 0.3,
        trunk_h - 0.3 + 2 * hz,
        True,
        kind=CROWN,
        colour=_jitter(rng, np.array([0.2, 0.38, 0.14]), 0.06),
        group=g,
    )


def sample_cars(town: Town, rng: np.random.Generator, occupancy: float) -> tuple[Primitives, Materials]:
    """Parked cars of one traversal: each slot is taken with probability ``occupancy``; car size,
    position in the slot and colour are drawn anew.

    Returns:
        primitives (4 segments per car) and their materials (global ids local to the returned set).
    """
    slots = town.parking
    taken = rng.random(slots.centre.shape[0]) < occupancy
    n = slots.centre.shape[0]
    length = rng.uniform(3.9, 4.9, n)
    width = rng.uniform(1.7, 1.95, n)
    height = rng.uniform(1.35, 1.7, n)
    shift = rng.uniform(-0.5, 0.5, n)
    colours = _CAR_PALETTE[rng.integers(len(_CAR_PALETTE), size=n)]
    jitter = rng.normal(0.0, 0.03, (n, 3))
    bld = _Builder()
    for q in np.nonzero(taken)[0]:
        t = slots.direction[q]
        nl = np.array([-t[1], t[0]])
        c = slots.centre[q] + t * shift[q]
        hl, hw = length[q] / 2, width[q] / 2
        corners = np.array([c - t * hl - nl * hw, c + t * hl - nl * hw, c + t * hl + nl * hw, c - t * hl + nl * hw])
        col = np.clip(colours[q] + jitter[q], 0, 1)
        bld.rectangle(corners, 0.0, height[q], kind=CAR, colour=col, group=bld.new_group(), accent=(0.1, 0.12, 0.15))
    return bld.build()


def _jitter(rng: np.random.Generator, colour: np.ndarray, sigma: float) -> np.ndarray:
    return np.clip(colour + rng.normal(0.0, sigma, 3), 0.0, 1.0)
