"""Kernel maps against brute force, and their caching on shared coordinate sets."""

from __future__ import annotations

import itertools

import pytest
import torch
from sparse_helpers import random_voxels

from minklocpp.sparse import SparseTensor, StridedConv3d, SubmanifoldConv3d, TransposedConv3d
from minklocpp.sparse.kernel_map import offset_index, strided_map, submanifold_map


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


@pytest.mark.parametrize("kernel_size", [3, 5, 7])
@pytest.mark.parametrize("pooled", [False, True])
def test_submanifold_map_matches_brute_force(kernel_size: int, pooled: bool) -> None:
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
