"""Kernel maps against brute force, and their caching on shared coordinate sets."""

from __future__ import annotations

import itertools

import pytest
import torch
from sparse_helpers import random_voxels

from minklocpp.sparse import SparseTensor, StridedConv3d, SubmanifoldConv3d, TransposedConv3d
from minklocpp.sparse import kernel_map
from minklocpp.sparse.kernel_map import build_submanifold_map, offset_index, strided_map, submanifold_map


def _brute_force_pairs(coords: torch.Tensor, kernel_size: int, stride: int) -> set[tuple[int, int, int]]:
    """All (offset index, out row, in row) with coord[in] = coord[out] + d * stride, d != 0."""
    rows = {tuple(c): i for i, c in enumerate(coords.tolist())}
    r = kernel_size // 2
    pairs = set()
    for (b, x, y, z), i in rows.items():
        for d in itertools.product(range(-r, r + 1), repeat=3):
            j = rows.get((b, x + d[0] * stride, y + d[1] * stride, z + d[2] * stride))
            if j is not None and d != (0, 0, 0):
                pairs.add((offset_index(*d, kernel_size), i, j))
    return pairs


@pytest.fixture(params=["search", "dense_table"])
def map_builder(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> str:
    """Both ways of building submanifold maps: sorted-key search (any grid) and the dense table (coarse grids)."""
    monkeypatch.setattr(kernel_map, "DENSE_TABLE_CELLS_PER_VOXEL", 10**9 if request.param == "dense_table" else 0)
    return request.param


@pytest.mark.parametrize("kernel_size", [3, 5, 7])
@pytest.mark.parametrize("pooled", [False, True])
def test_submanifold_map_matches_brute_force(kernel_size: int, pooled: bool, map_builder: str) -> None:
    coords, feats = random_voxels(2, 9, 0.3, seed=kernel_size, low=-4)
    cs = SparseTensor.from_batch(coords, feats).coordinates
    if pooled:
        cs, _ = strided_map(cs)
    kmap = submanifold_map(cs, kernel_size)
    volume = kernel_size**3
    found = set()
    for o, o_neg, a, b in kmap.groups:
        assert o > volume // 2 and o_neg == volume - 1 - o
        out_i, in_i = kmap.out_index[a:b], kmap.in_index[a:b]
        assert bool((out_i[1:] > out_i[:-1]).all()) and bool((in_i[1:] > in_i[:-1]).all())
        for i, j in zip(out_i.tolist(), in_i.tolist()):
            found.add((o, i, j))
            found.add((o_neg, j, i))
    assert found == _brute_force_pairs(cs.coords, kernel_size, cs.stride)
    assert kmap.num_pairs == len(cs) + len(found)


def _hand_made_sets() -> list:
    """Coordinate sets where the two builders could differ: voxels on the edges of the bounding box
    of one sample next to another sample's (batch boundaries in key space), a sample without voxels,
    lines with most offsets empty, isolated voxels, negative coordinates, and a pooled (stride-2) set."""
    line = [[0, 0, 0, z] for z in range(-3, 4)]  # only the +-z offsets have pairs
    edges = [[0, -4, -4, -4], [0, 4, 4, 4], [0, 4, 4, 3], [2, -4, -4, -4], [2, -4, -4, -3], [2, 4, -4, 4]]
    isolated = [[1, -4, 0, 4], [1, 4, 0, -4]]
    block = [[3, x, y, 0] for x in range(2) for y in range(3)]  # a plate: no offset with dz != 0
    coords = torch.tensor(line + edges + isolated + block)
    sets = [SparseTensor.from_batch(coords, torch.ones(len(coords), 1), batch_size=5).coordinates]
    dense, feats = random_voxels(2, 12, 0.2, seed=3, low=-6)
    fine = SparseTensor.from_batch(dense, feats).coordinates
    sets += [fine, strided_map(fine)[0]]
    return sets


@pytest.mark.parametrize("kernel_size", [3, 5])
def test_dense_table_map_equals_search_map(kernel_size: int, monkeypatch: pytest.MonkeyPatch) -> None:
    """The dense-table builder gives the same pairs in the same order and groups (so the same sums)."""
    for i, cs in enumerate(_hand_made_sets()):
        monkeypatch.setattr(kernel_map, "DENSE_TABLE_CELLS_PER_VOXEL", 0)
        search = build_submanifold_map(cs, kernel_size)
        monkeypatch.setattr(kernel_map, "DENSE_TABLE_CELLS_PER_VOXEL", 10**9)
        table = build_submanifold_map(cs, kernel_size)
        assert table.groups == search.groups
        assert torch.equal(table.out_index, search.out_index) and torch.equal(table.in_index, search.in_index)
        if i == 0:
            assert 0 < len(search.groups) < kernel_size**3 // 2, "some offsets should be empty"
        assert found_pairs(table) == _brute_force_pairs(cs.coords, kernel_size, cs.stride)


def test_dense_table_only_for_coarse_grids() -> None:
    """The table is built only while the grid has few cells per voxel (it would cost memory otherwise)."""
    sparse = torch.tensor([[0, 0, 0, 0], [0, 100, 100, 100]])
    cs = SparseTensor.from_batch(sparse, torch.ones(2, 1)).coordinates
    assert kernel_map._dense_table(cs, 1) is None
    full = torch.tensor([[0, x, y, z] for x in range(4) for y in range(4) for z in range(4)])
    cs = SparseTensor.from_batch(full, torch.ones(64, 1)).coordinates
    table, cells, codec = kernel_map._dense_table(cs, 1)
    assert table.numel() == 6**3 and torch.equal(table[cells].long(), torch.arange(64))


def found_pairs(kmap: kernel_map.SubmanifoldMap) -> set[tuple[int, int, int]]:
    found = set()
    for o, o_neg, a, b in kmap.groups:
        for i, j in zip(kmap.out_index[a:b].tolist(), kmap.in_index[a:b].tolist()):
            found |= {(o, i, j), (o_neg, j, i)}
    return found


def test_strided_map_parents_and_offsets() -> None:
    coords, feats = random_voxels(2, 8, 0.3, seed=0, low=-4)
    cs = SparseTensor.from_batch(coords, feats).coordinates
    coarse, smap = strided_map(cs)
    assert coarse.stride == 2 and coarse.parent is cs
    fine = cs.coords.index_select(0, smap.fine_index)
    parent = coarse.coords.index_select(0, smap.coarse_index)
    assert torch.equal(fine[:, 0], parent[:, 0])
    assert torch.equal(parent[:, 1:], torch.div(fine[:, 1:], 2, rounding_mode="floor") * 2)
    assert sorted(smap.fine_index.tolist()) == list(range(len(cs)))
    for q, a, b in smap.groups:
        qx, qy, qz = q // 4, q // 2 % 2, q % 2
        assert torch.equal(fine[a:b, 1:] - parent[a:b, 1:], torch.tensor([qx, qy, qz]).expand(b - a, 3))


def test_maps_are_built_once_and_shared() -> None:
    coords, feats = random_voxels(1, 8, 0.3, seed=1)
    x = SparseTensor.from_batch(coords, feats.float())
    a, b = SubmanifoldConv3d(3, 4), SubmanifoldConv3d(4, 4)
    y = b(a(x))
    assert y.coordinates is x.coordinates
    subm = [v for k, v in x.coordinates.cache.items() if k[0] == "torch.submanifold"]
    assert len(subm) == 1
    kmap = subm[0]
    b(y)
    assert x.coordinates.cache[("torch.submanifold", 3)] is kmap
    down1, down2 = StridedConv3d(3, 4), StridedConv3d(3, 4)
    c1, c2 = down1(x), down2(x)
    assert c1.coordinates is c2.coordinates
    smap = c1.coordinates.cache["torch.strided_from_parent"]
    up = TransposedConv3d(4, 2)(c1)
    assert up.coordinates is x.coordinates
    assert c1.coordinates.cache["torch.strided_from_parent"] is smap


def test_transposed_conv_needs_a_pooled_tensor() -> None:
    coords, feats = random_voxels(1, 6, 0.3, seed=2)
    x = SparseTensor.from_batch(coords, feats.float())
    with pytest.raises(ValueError, match="finer coordinates"):
        TransposedConv3d(3, 3)(x)


def test_coordinate_sets_are_freed_without_garbage_collection() -> None:
    """No reference cycles: a batch's maps go away with its tensors (refcounting alone)."""
    import gc
    import weakref

    coords, feats = random_voxels(1, 8, 0.3, seed=3)
    x = SparseTensor.from_batch(coords, feats.float())
    coarse = SubmanifoldConv3d(4, 4)(StridedConv3d(3, 4)(SubmanifoldConv3d(3, 3)(x)))
    y = TransposedConv3d(4, 3)(coarse)
    assert x.coordinates.child is coarse.coordinates
    refs = [weakref.ref(x.coordinates), weakref.ref(coarse.coordinates)]
    gc.disable()
    try:
        del x, y, coarse
        assert all(r() is None for r in refs)
    finally:
        gc.enable()
