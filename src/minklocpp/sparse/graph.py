"""Exportable sparse convolution: kernel maps and convolutions written with graph ops only.

The eager backend (``TorchBackend``) builds its kernel maps with ``searchsorted`` and Python loops
whose trip counts depend on the data (``.tolist()``, ``while idx.numel()``); neither survives
``torch.jit.trace`` or ``torch.onnx.export`` (ONNX has no ``searchsorted``). ``GraphBackend`` computes
the same convolutions from maps built with ops that every exporter and ONNX Runtime support:

* look-up of neighbour keys in the sorted keys of a coordinate set by one sort-merge
  (``sort`` + ``cumsum`` + ``scatter`` on int64 keys) for all columns of the half-kernel at once,
  written by one scatter into a dense neighbour table per coordinate set and kernel size
  (:func:`graph_neighbour_table`, (N, k^3) rows, pad N), built once per stride and cached;
* unique voxels and pooled coordinates by one sort (:func:`unique_rows`); the kernel-2 stride-2 map
  as a (M, 8) table of the fine rows of every coarse voxel (:func:`graph_child_table`, pad N);
* every convolution as one gather and one matrix product (:func:`_gather_mm`): the features with
  an appended zero row (the pad) gathered by the table, (M, K * C_in) @ (K * C_in, C_out); the
  transposed convolution as (M, C_in) @ (C_in, 8 * C_out), reshaped to one row per (coarse voxel,
  offset) and gathered by every fine voxel's ``8 * parent + q``. No scatter-add in any convolution.

The dense form multiplies the pad rows too: on the synthetic submaps 10% of a k5 table at stride 1
and 23-35% of the k3 tables and of the child tables are neighbours. Measured in ONNX Runtime (1
thread, paper size), that still beat gather -> mm -> scatter-add per offset (2-4 nodes per offset,
about 2500 nodes per cloud): per offset at stride 1 (the k5 conv) measured slower, at any of strides
2, 4, 8 within noise (+-5%) of the dense form, so every layer is dense.

Every loop runs over the kernel's offsets or columns (known when the graph is built), never over the
data, so a traced graph accepts any number of points. The tables hold the same pairs as the eager
backend's maps (tests in ``tests/sparse/test_sparse_graph.py``, also against brute force); the sums
over a row's neighbours run in another order than the eager backend's (one matrix product over all
offsets), so results equal it to float rounding, not bitwise. Built for inference on one element
(``batch_size`` is a build-time constant); gradients flow through it like through any autograd op,
but training should use ``TorchBackend``.
"""

from __future__ import annotations

import torch

from minklocpp.sparse.backends import SparseBackend

# Added to coordinates before truncating division so that it acts as floor division: a multiple of
# every tensor stride (powers of two up to 2**29), larger than any voxel coordinate in practice.
_SHIFT = 2**30


class GraphCoordinates:
    """Sorted unique voxel coordinates of one stride inside a graph, with cached maps.

    Attributes:
        coords: (N, 4) int64 ``[batch, x, y, z]``, sorted lexicographically, unique.
        stride: tensor stride. batch_size: B (a build-time constant).
        parent: the finer set this one was pooled from (None at stride 1); child: the coarser one.
    """

    def __init__(
        self, coords: torch.Tensor, stride: int, batch_size: int, parent: GraphCoordinates | None = None
    ) -> None:
        self.coords = coords
        self.stride = int(stride)
        self.batch_size = int(batch_size)
        self.parent = parent
        self.child: GraphCoordinates | None = None
        self.cache: dict = {}

    @property
    def batch_index(self) -> torch.Tensor:
        return self.coords[:, 0]

    def keys(self, margin: int) -> tuple[torch.Tensor, torch.Tensor]:
        """(N,) sorted int64 keys (mixed radix over ``[b, x, y, z]`` with ``margin`` free voxels on every
        side) and the (4,) int64 radix sizes; ``key(c + d) = key(c) + delta(d)`` for |d| <= margin."""
        if ("keys", margin) not in self.cache:
            self.cache[("keys", margin)] = encode(self.coords, margin)
        return self.cache[("keys", margin)]


def encode(coords: torch.Tensor, margin: int) -> tuple[torch.Tensor, torch.Tensor]:
    """(N, 4) int64 -> (N,) int64 keys preserving lexicographic order, and the (4,) radix sizes."""
    lo = coords.amin(0) - margin
    size = coords.amax(0) - lo + (margin + 1)
    c = coords - lo
    key = c[:, 0] * size[1] + c[:, 1]
    key = key * size[2] + c[:, 2]
    return key * size[3] + c[:, 3], size


def count_below(keys: torch.Tensor, queries: torch.Tensor) -> torch.Tensor:
    """For every query, the number of the sorted unique ``keys`` strictly below it (``searchsorted``'s
    left position), shaped like ``queries``.

    A sort-merge: keys become ``2k + 1``, queries ``2q``, so after one sort the keys before a query are
    exactly those < q; a cumulative count of keys in sorted order, scattered back, gives the answer.
    """
    n = keys.shape[0]
    flat = queries.reshape(-1)
    order = torch.sort(torch.cat([keys * 2 + 1, flat * 2])).indices
    before = torch.cumsum((order < n).to(torch.int64), 0)  # keys at or before each sorted position
    return torch.zeros_like(before).scatter(0, order, before)[n:].reshape(queries.shape)


def take(values: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
    """``values[index]`` for a 1-D ``values``, shaped like ``index``; written as ``gather`` (ONNX
    GatherElements, which ONNX Runtime runs about 4x faster than Gather for single-element rows)."""
    return torch.gather(values, 0, index.reshape(-1)).reshape(index.shape)


def unique_rows(keys: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(N,) int64 keys -> (U,) one row of every distinct key, in increasing key order, and (N,) the
    position of every row's key among them; ``unique(..., return_inverse=True)`` by one sort (ONNX
    Runtime's Unique measured 2-3x slower than these sort + cumsum + scatter ops)."""
    ordered, order = torch.sort(keys)
    new = torch.cat([torch.ones_like(ordered[:1], dtype=torch.bool), ordered[1:] != ordered[:-1]])
    rank = torch.cumsum(new.to(torch.int64), 0) - 1
    return take(order, torch.nonzero(new).squeeze(1)), torch.zeros_like(rank).scatter(0, order, rank)


def _columns(r: int) -> list[tuple[int, int]]:
    """The ``(dx, dy)`` columns of the half-kernel: ``(0, 0)`` and those after it."""
    return [(dx, dy) for dx in range(0, r + 1) for dy in range(-r, r + 1) if dx > 0 or dy >= 0]


def graph_neighbour_table(coordinates: GraphCoordinates, kernel_size: int) -> torch.Tensor:
    """(N, k^3) int64 neighbour table of an odd ``kernel_size`` (cached on ``coordinates``): entry
    ``[i, o]`` is the row ``j`` with ``coord[j] = coord[i] + d_o * stride``, or ``N`` (the pad) if there
    is none; ``o`` in offset-index order (so column ``k^3 // 2`` is ``i`` itself).

    One look-up per voxel and column ``(dx, dy)`` of the half-kernel (not per offset): the keys of a
    column are contiguous and sorted by z, so the first key at or above ``z - r s`` and the ``2r`` keys
    after it hold every neighbour of that column. A found key gives its ``dz`` by its key difference,
    and ``j = T[i, o]`` also gives ``T[j, -o] = i``; one scatter writes both for every found key into a
    table of pads (the centre column's ``dz < 0`` entries are written twice, with the same row, so the
    scatter's order is irrelevant).
    """
    key = ("graph.neighbours", kernel_size)
    if key in coordinates.cache:
        return coordinates.cache[key]
    r, s = kernel_size // 2, coordinates.stride
    volume = kernel_size**3
    keys, size = coordinates.keys(margin=r * s)
    n = keys.shape[0]
    columns = _columns(r)
    table = torch.tensor(columns, dtype=torch.int64, device=keys.device) * s
    base = keys.unsqueeze(0) + ((table[:, 0] * size[2] + table[:, 1]) * size[3]).unsqueeze(1)  # (C, N)
    first = count_below(keys, base - r * s)  # (C, N), in 0..N
    window = torch.arange(kernel_size, dtype=torch.int64, device=keys.device).reshape(-1, 1, 1)
    idx = first.unsqueeze(0) + window  # (T, C, N): the t-th key of each column window, T = k
    # k sentinels after the keys, above every base + r s (bases are keys of the radix with margin r s)
    padded = torch.cat([keys, (size.prod() + r * s).expand(kernel_size)])
    diff = take(padded, idx) - base.unsqueeze(0)  # >= -r s (keys[first] >= base - r s)
    hit = torch.nonzero((diff <= r * s).reshape(-1)).squeeze(1)  # (P,): the found neighbours, flat (T, C, N)
    row, j = hit % n, take(idx.reshape(-1), hit)  # coord[j] = coord[row] + (dx, dy, dz) * s
    start = torch.tensor(
        [((dx + r) * kernel_size + dy + r) * kernel_size for dx, dy in columns], dtype=torch.int64, device=keys.device
    )
    offset = take(start, torch.div(hit, n, rounding_mode="trunc") % len(columns)) + torch.div(
        take(diff.reshape(-1), hit) + r * s, s, rounding_mode="trunc"
    )  # (P,) offset index of (dx, dy, dz)
    place = torch.cat([row * volume + offset, j * volume + (volume - 1 - offset)])
    flat = torch.full_like(keys, n).repeat(volume).scatter(0, place, torch.cat([j, row]))
    coordinates.cache[key] = flat.reshape(n, volume)
    return coordinates.cache[key]


def _pool(coordinates: GraphCoordinates) -> tuple[GraphCoordinates, torch.Tensor]:
    """The coarse set of a kernel-2 stride-2 conv (cached as ``coordinates.child``) and, per fine row,
    ``8 * parent + q`` (N,) int64: its coarse row and offset ``q`` in 0..7 (unique per fine row)."""
    if coordinates.child is not None:
        return coordinates.child, coordinates.child.cache["graph.slot_from_parent"]
    s = coordinates.stride
    fine = coordinates.coords
    # floor(c / 2s) * 2s with truncating division on shifted, non-negative coordinates
    spatial = torch.div(fine[:, 1:] + _SHIFT, 2 * s, rounding_mode="trunc") * (2 * s) - _SHIFT
    q = torch.div(fine[:, 1:] - spatial, s, rounding_mode="trunc")
    offset = q[:, 0] * 4 + q[:, 1] * 2 + q[:, 2]
    pooled = torch.cat([fine[:, :1], spatial], dim=1)
    keys, _ = encode(pooled, 0)
    rows, parent = unique_rows(keys)
    coarse_coords = pooled.index_select(0, rows)
    coarse = GraphCoordinates(coarse_coords, 2 * s, coordinates.batch_size, parent=coordinates)
    coarse.cache["graph.slot_from_parent"] = parent * 8 + offset
    coordinates.child = coarse
    return coarse, coarse.cache["graph.slot_from_parent"]


def graph_child_table(coordinates: GraphCoordinates) -> tuple[GraphCoordinates, torch.Tensor]:
    """The coarse set of a kernel-2 stride-2 conv and its (M, 8) int64 table: entry ``[c, q]`` is the
    fine row at ``coord[c] + q * stride`` (``q`` = 4 qx + 2 qy + qz), or ``N`` (the pad) if none."""
    coarse, slot = _pool(coordinates)
    if "graph.children" not in coarse.cache:
        n, m = slot.shape[0], coarse.coords.shape[0]
        rows = torch.arange(n, dtype=torch.int64, device=slot.device)
        table = torch.full_like(rows[:1], n).expand(8 * m).contiguous().scatter(0, slot, rows)
        coarse.cache["graph.children"] = table.reshape(m, 8)
    return coarse, coarse.cache["graph.children"]


class GraphTensor:
    """Features (N, C) on a :class:`GraphCoordinates`; the graph counterpart of ``SparseTensor``."""

    __slots__ = ("F", "coordinates")

    def __init__(self, feats: torch.Tensor, coordinates: GraphCoordinates) -> None:
        self.F = feats
        self.coordinates = coordinates

    @classmethod
    def from_voxels(cls, voxels: torch.Tensor, feats: torch.Tensor | None = None) -> GraphTensor:
        """One element's (M, 3) integer voxels (duplicates allowed) -> a stride-1 tensor, rows sorted.

        ``feats`` (M, C) go with ``voxels`` (first row of a duplicated voxel wins); None gives ones
        (MinkLoc++'s constant feature).
        """
        v = voxels.to(torch.int64)
        coords = torch.cat([torch.zeros_like(v[:, :1]), v], dim=1)
        keys, _ = encode(coords, 0)
        some, inverse = unique_rows(keys)
        unique_coords = coords.index_select(0, some)
        if feats is None:
            f = torch.ones_like(unique_coords[:, :1], dtype=torch.float32)
        else:
            rows = torch.arange(v.shape[0], device=v.device)
            first = torch.full_like(some, v.shape[0]).scatter_reduce(0, inverse, rows, "amin")
            f = feats.index_select(0, first)
        return cls(f, GraphCoordinates(unique_coords, 1, 1))

    @property
    def batch_index(self) -> torch.Tensor:
        return self.coordinates.batch_index

    @property
    def batch_size(self) -> int:
        return self.coordinates.batch_size

    @property
    def stride(self) -> int:
        return self.coordinates.stride

    def replace_feats(self, feats: torch.Tensor) -> GraphTensor:
        return GraphTensor(feats, self.coordinates)

    def __add__(self, other: GraphTensor) -> GraphTensor:
        if not isinstance(other, GraphTensor):
            return NotImplemented
        if other.coordinates is not self.coordinates:
            raise ValueError("can only add graph tensors that share one coordinate set")
        return GraphTensor(self.F + other.F, self.coordinates)


def _gather_mm(feats: torch.Tensor, table: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
    """``y[i] = sum_k feats[table[i, k]] @ weight[k]`` with ``feats`` padded by one zero row (index N):
    (N, C_in), (M, K) int64, (K, C_in, C_out) -> (M, C_out); one gather and one matrix product."""
    padded = torch.cat([feats, torch.zeros_like(feats[:1])], 0)
    m, k = table.shape
    if feats.shape[1] == 1:  # rows of one element: a gather of the flat features
        gathered = take(padded.reshape(-1), table)
    else:
        gathered = padded.index_select(0, table.reshape(-1)).reshape(m, k * feats.shape[1])
    return torch.mm(gathered, weight.reshape(k * feats.shape[1], weight.shape[2]))


class GraphBackend(SparseBackend):
    """The three convolutions on :class:`GraphTensor` inputs, with :mod:`minklocpp.sparse.graph`'s maps.

    Same weights and results (to rounding) as ``TorchBackend``; use it through
    ``minklocpp.models.export``, which swaps it into a copy of a trained network for tracing.
    """

    def submanifold_conv(  # type: ignore[override]
        self, x: GraphTensor, weight: torch.Tensor, kernel_size: int
    ) -> GraphTensor:
        if kernel_size == 1:
            return x.replace_feats(torch.mm(x.F, weight[0]))
        return x.replace_feats(_gather_mm(x.F, graph_neighbour_table(x.coordinates, kernel_size), weight))

    def strided_conv(self, x: GraphTensor, weight: torch.Tensor) -> GraphTensor:  # type: ignore[override]
        coarse, table = graph_child_table(x.coordinates)
        return GraphTensor(_gather_mm(x.F, table, weight), coarse)

    def transposed_conv(self, x: GraphTensor, weight: torch.Tensor) -> GraphTensor:  # type: ignore[override]
        fine = x.coordinates.parent
        if fine is None:
            raise ValueError("a transposed convolution needs a tensor made by a strided convolution")
        _, slot = _pool(fine)  # y[f] = x[parent(f)] @ weight[q(f)]: all 8 products of every coarse row, one read
        m, c_in, c_out = x.F.shape[0], weight.shape[1], weight.shape[2]
        y = torch.mm(x.F, weight.permute(1, 0, 2).reshape(c_in, 8 * c_out)).reshape(m * 8, c_out)
        return GraphTensor(y.index_select(0, slot), fine)
