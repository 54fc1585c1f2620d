"""Kernel maps: which input voxel feeds which output voxel through which kernel offset.

Offsets are indexed lexicographically with z fastest. For an odd kernel ``k`` (``r = k // 2``) the
offset ``(dx, dy, dz)`` in ``[-r, r]^3`` has index ``((dx + r) * k + dy + r) * k + dz + r``; the centre
is ``k**3 // 2`` and ``-d`` has index ``k**3 - 1 - index(d)``. For the kernel-2 stride-2 map the offset
``q`` in ``{0, 1}^3`` has index ``4 qx + 2 qy + qz``. At tensor stride ``s`` offsets are scaled by ``s``.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from minklocpp.sparse.coordinates import CoordinateSet, KeyCodec


@dataclass(frozen=True)
class SubmanifoldMap:
    """Neighbour pairs of a submanifold convolution (odd kernel) on one coordinate set.

    Only offsets ``d`` after the centre are stored: group ``g`` holds the pairs ``(out, in)`` with
    ``coord[in] = coord[out] + d_g * stride``. The pairs of ``-d_g`` are the same pairs swapped, so one
    look-up serves both offsets. Within a group both index arrays increase.

    Attributes:
        kernel_size: odd k.
        num_points: N, the size of the coordinate set.
        out_index: (P,) int64, concatenated over groups.
        in_index: (P,) int64.
        groups: ``(offset, opposite_offset, start, end)`` per non-empty group, slicing the arrays.
    """

    kernel_size: int
    num_points: int
    out_index: torch.Tensor
    in_index: torch.Tensor
    groups: tuple[tuple[int, int, int, int], ...]

    @property
    def kernel_volume(self) -> int:
        return self.kernel_size**3

    @property
    def num_pairs(self) -> int:
        """Number of (output, input) pairs over all offsets, centre included."""
        return self.num_points + 2 * int(self.out_index.shape[0])


@dataclass(frozen=True)
class StridedMap:
    """The kernel-2 stride-2 map from a fine set (stride s) to its coarse set (stride 2s).

    Every fine voxel ``f`` has exactly one coarse parent ``o = floor(f / 2s) * 2s`` and offset
    ``q = (f - o) / s`` in ``{0, 1}^3``. The transposed convolution uses the same map backwards.

    Attributes:
        num_fine, num_coarse: N_f and N_c.
        fine_index: (N_f,) int64, a permutation of the fine voxels grouped by offset (increasing
            within a group).
        coarse_index: (N_f,) int64 parent of each entry of ``fine_index``.
        groups: ``(offset, start, end)`` per non-empty offset group.
    """

    num_fine: int
    num_coarse: int
    fine_index: torch.Tensor
    coarse_index: torch.Tensor
    groups: tuple[tuple[int, int, int], ...]


def offset_index(dx: int, dy: int, dz: int, kernel_size: int) -> int:
    """Index of the offset ``(dx, dy, dz)`` (in units of the tensor stride) in an odd kernel."""
    r = kernel_size // 2
    return ((dx + r) * kernel_size + dy + r) * kernel_size + dz + r


def _positive_columns(r: int) -> list[tuple[int, int]]:
    """The ``(dx, dy)`` columns after ``(0, 0)`` in lexicographic order."""
    return [(dx, dy) for dx in range(0, r + 1) for dy in range(-r, r + 1) if dx > 0 or dy > 0]


def build_submanifold_map(coordinates: CoordinateSet, kernel_size: int) -> SubmanifoldMap:
    """All neighbour pairs within an odd ``kernel_size`` window (offsets scaled by the stride).

    The look-up walks columns ``(dx, dy)``: one ``searchsorted`` per column finds the first voxel at
    or above ``z - r*s`` in the neighbouring column, then consecutive entries give every ``dz`` at
    once (keys are sorted, so a column's voxels are contiguous and ordered by z). Only the half of
    the columns after ``(0, 0)`` is searched; the other half is the same pairs reversed. On a coarse
    grid (``DENSE_TABLE_CELLS_PER_VOXEL``) one look-up per offset in a dense table of the grid gives the
    same map, pair for pair.
    """
    if kernel_size % 2 != 1 or kernel_size < 1:
        raise ValueError(f"submanifold kernels must be odd, got {kernel_size}")
    n = len(coordinates)
    r = kernel_size // 2
    s = coordinates.stride
    device = coordinates.device
    empty = torch.empty(0, dtype=torch.int64, device=device)
    if r == 0 or n < 2:
        return SubmanifoldMap(kernel_size, n, empty, empty, ())
    table = _dense_table(coordinates, r)
    if table is not None:
        return _table_submanifold_map(coordinates, kernel_size, *table)
    keys, codec = coordinates.keys(margin=r * s)
    reach = r * s
    outs: list[torch.Tensor] = []
    ins: list[torch.Tensor] = []
    offs: list[torch.Tensor] = []

    # Column (0, 0): neighbours above in z are the next entries of the sorted array.
    centre = offset_index(0, 0, 0, kernel_size)
    for t in range(1, r + 1):
        diff = keys[t:] - keys[:-t]
        hit = torch.nonzero(diff <= reach).squeeze(1)
        outs.append(hit)
        ins.append(hit + t)
        offs.append(centre + diff.index_select(0, hit) // s)

    last = n - 1
    for dx, dy in _positive_columns(r):
        col = offset_index(dx, dy, 0, kernel_size)
        base = keys + codec.delta(dx * s, dy * s, 0)
        pos = torch.searchsorted(keys, base - reach).clamp_(max=last)
        # A clamped pos == n lands on a key below the window, so |diff| > reach rejects it.
        diff = keys.index_select(0, pos) - base
        hit = diff.abs() <= reach
        idx, pos, diff = torch.nonzero(hit).squeeze(1), pos[hit], diff[hit]
        while idx.numel():  # the window is contiguous: walk it while entries stay inside
            outs.append(idx)
            ins.append(pos)
            offs.append(col + diff // s)
            pos = pos + 1
            inside = pos <= last
            idx, pos = idx[inside], pos[inside]
            diff = keys.index_select(0, pos) - base.index_select(0, idx)
            inside = diff <= reach
            idx, pos, diff = idx[inside], pos[inside], diff[inside]

    out_index = torch.cat(outs)
    in_index = torch.cat(ins)
    offset = torch.cat(offs)
    order = torch.sort(offset * n + out_index).indices
    out_index = out_index.index_select(0, order)
    in_index = in_index.index_select(0, order)
    volume = kernel_size**3
    counts = torch.bincount(offset - (centre + 1), minlength=volume // 2).tolist()
    groups = []
    start = 0
    for g, count in enumerate(counts):
        if count:
            o = centre + 1 + g
            groups.append((o, volume - 1 - o, start, start + count))
            start += count
    return SubmanifoldMap(kernel_size, n, out_index, in_index, tuple(groups))


# Submanifold maps use a dense look-up table of the voxel grid (int32, so at most 256 bytes per voxel)
# while the grid has at most this many cells per voxel: the coarse strides of MinkFPN (13-50 cells per
# voxel at strides 4 and 8 on 0.01-quantised clouds) build 2-4x faster that way than by searching
# sorted keys, while the search is faster on the fine grids (stride 2: ~270 cells per voxel).
DENSE_TABLE_CELLS_PER_VOXEL = 64


def _dense_table(coordinates: CoordinateSet, r: int) -> tuple[torch.Tensor, torch.Tensor, KeyCodec] | None:
    """``(table, cells, codec)``: the row of every cell of the voxel grid (in units of the stride, ``r``
    cells of margin on every side; -1 where there is no voxel) and every voxel's cell, when that grid
    has at most ``DENSE_TABLE_CELLS_PER_VOXEL`` cells per voxel (coarse strides); else None."""
    n, s = len(coordinates), coordinates.stride
    grid = torch.cat([coordinates.coords[:, :1], torch.div(coordinates.coords[:, 1:], s, rounding_mode="floor")], dim=1)
    lo = grid[:, 1:].amin(0).tolist()
    hi = grid[:, 1:].amax(0).tolist()
    volume = max(coordinates.batch_size, 1)
    for low, high in zip(lo, hi):
        volume *= high - low + 1 + 2 * r
    if volume > DENSE_TABLE_CELLS_PER_VOXEL * n:
        return None
    codec = KeyCodec.covering(grid, coordinates.batch_size, margin=r)
    cells = codec.encode(grid)
    dtype = torch.int32 if n < 2**31 else torch.int64
    table = torch.full((volume,), -1, dtype=dtype, device=grid.device)
    table[cells] = torch.arange(n, dtype=dtype, device=grid.device)
    return table, cells, codec


def _table_submanifold_map(
    coordinates: CoordinateSet, kernel_size: int, table: torch.Tensor, cells: torch.Tensor, codec: KeyCodec
) -> SubmanifoldMap:
    """``build_submanifold_map`` by one table look-up per offset after the centre (same pairs, same order)."""
    r = kernel_size // 2
    volume = kernel_size**3
    outs, ins, groups = [], [], []
    start = 0
    for o in range(volume // 2 + 1, volume):
        dx, dy, dz = o // kernel_size**2 - r, o // kernel_size % kernel_size - r, o % kernel_size - r
        neighbour = table.index_select(0, cells + codec.delta(dx, dy, dz))
        out_i = torch.nonzero(neighbour >= 0).squeeze(1)
        if out_i.numel():
            outs.append(out_i)
            ins.append(neighbour.index_select(0, out_i).long())
            groups.append((o, volume - 1 - o, start, start + out_i.numel()))
            start += out_i.numel()
    empty = torch.empty(0, dtype=torch.int64, device=cells.device)
    out_index = torch.cat(outs) if outs else empty
    in_index = torch.cat(ins) if ins else empty
    return SubmanifoldMap(kernel_size, len(coordinates), out_index, in_index, tuple(groups))


def submanifold_map(coordinates: CoordinateSet, kernel_size: int) -> SubmanifoldMap:
    """The cached submanifold map of ``coordinates`` for ``kernel_size`` (built on first use)."""
    key = ("torch.submanifold", kernel_size)
    kmap = coordinates.cache.get(key)
    if kmap is None:
        kmap = build_submanifold_map(coordinates, kernel_size)
        coordinates.cache[key] = kmap
    return kmap


def pool_coordinates(coordinates: CoordinateSet) -> tuple[CoordinateSet, torch.Tensor, torch.Tensor]:
    """Coarse coordinates of a kernel-2 stride-2 convolution.

    Returns:
        coarse: the stride-2s set ``unique(floor(c / 2s) * 2s)``, sorted, with ``parent`` = input.
        parent: (N_f,) int64 coarse row of every fine voxel.
        offset: (N_f,) int64 offset index ``4 qx + 2 qy + qz`` of every fine voxel.
    """
    s = coordinates.stride
    fine = coordinates.coords
    spatial = torch.div(fine[:, 1:], 2 * s, rounding_mode="floor") * (2 * s)
    q = (fine[:, 1:] - spatial) // s
    offset = q[:, 0] * 4 + q[:, 1] * 2 + q[:, 2]
    pooled = torch.cat([fine[:, :1], spatial], dim=1)
    codec = KeyCodec.covering(pooled, coordinates.batch_size)
    keys, parent = torch.unique(codec.encode(pooled), sorted=True, return_inverse=True)
    coarse = CoordinateSet(codec.decode(keys), 2 * s, coordinates.batch_size, parent=coordinates, keys=(keys, codec))
    return coarse, parent, offset


def strided_map(coordinates: CoordinateSet) -> tuple[CoordinateSet, StridedMap]:
    """The coarse set of a kernel-2 stride-2 convolution on ``coordinates`` and its map (cached).

    The map is stored on the coarse set (which keeps its parent alive) and the fine set remembers
    its coarse child weakly, so repeated strided convolutions of one set share one coarse set.
    """
    coarse = coordinates.child
    if coarse is None:
        coarse, parent, offset = pool_coordinates(coordinates)
        n = len(coordinates)
        order = torch.sort(offset * n + torch.arange(n, device=offset.device)).indices
        counts = torch.bincount(offset, minlength=8).tolist()
        groups = []
        start = 0
        for q, count in enumerate(counts):
            if count:
                groups.append((q, start, start + count))
                start += count
        coarse.cache["torch.strided_from_parent"] = StridedMap(
            num_fine=n,
            num_coarse=len(coarse),
            fine_index=order,
            coarse_index=parent.index_select(0, order),
            groups=tuple(groups),
        )
        coordinates.child = coarse
    return coarse, coarse.cache["torch.strided_from_parent"]


def transposed_map(coordinates: CoordinateSet) -> tuple[CoordinateSet, StridedMap]:
    """The finer set a coarse set was pooled from and the strided map between them."""
    if coordinates.parent is None or "torch.strided_from_parent" not in coordinates.cache:
        raise ValueError(
            "a kernel-2 stride-2 transposed convolution writes onto the finer coordinates that a "
            f"strided convolution pooled this tensor from, but this {coordinates} has no parent; "
            "apply it to the output of a strided convolution (or a tensor on the same coordinates)"
        )
    return coordinates.parent, coordinates.cache["torch.strided_from_parent"]
