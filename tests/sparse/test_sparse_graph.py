"""The exportable kernel maps and convolutions (minklocpp.sparse.graph) against the eager backend."""

from __future__ import annotations

import pytest
import torch

from minklocpp.sparse import SparseTensor, StridedConv3d, SubmanifoldConv3d, TorchBackend, TransposedConv3d
from minklocpp.sparse.graph import GraphBackend, GraphTensor, count_below, graph_child_table, graph_neighbour_table
from minklocpp.sparse.kernel_map import offset_index, strided_map, submanifold_map
from sparse_helpers import random_voxels


def _one_sample(size: int, occupancy: float, seed: int, low: int) -> tuple[torch.Tensor, torch.Tensor]:
    coords, feats = random_voxels(1, size, occupancy, seed, low=low, dtype=torch.float64)
    return coords[:, 1:], feats


def _pairs_eager(kmap) -> set[tuple[int, int, int]]:
    out = set()
    for o, _, a, b in kmap.groups:
        out |= {(o, i, j) for i, j in zip(kmap.out_index[a:b].tolist(), kmap.in_index[a:b].tolist())}
    return out


def _pairs_graph(table: torch.Tensor) -> set[tuple[int, int, int]]:
    """The (offset, out, in) pairs of a neighbour table's offsets after the centre (the eager map's half)."""
    n, volume = table.shape
    return {(o, i, j) for i, row in enumerate(table.tolist()) for o, j in enumerate(row) if o > volume // 2 and j < n}


def test_count_below_matches_searchsorted() -> None:
    gen = torch.Generator().manual_seed(0)
    keys = torch.unique(torch.randint(-50, 50, (60,), generator=gen))
    queries = torch.randint(-60, 60, (5, 40), generator=gen)
    assert torch.equal(count_below(keys, queries), torch.searchsorted(keys, queries))


@pytest.mark.parametrize("low", [-7, 3])
@pytest.mark.parametrize("kernel_size", [3, 5])
def test_maps_equal_the_eager_maps_at_every_stride(kernel_size: int, low: int) -> None:
    voxels, feats = _one_sample(14, 0.3, seed=kernel_size + low, low=low)
    eager = SparseTensor.from_batch(torch.cat([torch.zeros_like(voxels[:, :1]), voxels], 1), feats[:, :1], 1)
    graph = GraphTensor.from_voxels(voxels[torch.randperm(voxels.shape[0])])
    e_set, g_set = eager.coordinates, graph.coordinates
    for _ in range(3):  # strides 1, 2, 4
        assert torch.equal(e_set.coords, g_set.coords)
        assert _pairs_graph(graph_neighbour_table(g_set, kernel_size)) == _pairs_eager(
            submanifold_map(e_set, kernel_size)
        )
        e_coarse, smap = strided_map(e_set)
        g_coarse, children = graph_child_table(g_set)
        eager_pairs = {
            (q, int(f), int(c)) for q, a, b in smap.groups for f, c in zip(smap.fine_index[a:b], smap.coarse_index[a:b])
        }
        n = g_set.coords.shape[0]
        assert {(q, f, c) for c, row in enumerate(children.tolist()) for q, f in enumerate(row) if f < n} == eager_pairs
        e_set, g_set = e_coarse, g_coarse


def _oracle_neighbours(coords: torch.Tensor, kernel_size: int, stride: int) -> torch.Tensor:
    """Brute force: for every voxel and offset, the row at coord + offset * stride, or N."""
    r, rows = kernel_size // 2, {tuple(c): i for i, c in enumerate(coords.tolist())}
    n = coords.shape[0]
    table = torch.full((n, kernel_size**3), n, dtype=torch.int64)
    for i, (b, x, y, z) in enumerate(coords.tolist()):
        for dx in range(-r, r + 1):
            for dy in range(-r, r + 1):
                for dz in range(-r, r + 1):
                    j = rows.get((b, x + dx * stride, y + dy * stride, z + dz * stride), n)
                    table[i, offset_index(dx, dy, dz, kernel_size)] = j
    return table


def test_neighbour_table_of_a_hand_made_set() -> None:
    # a z column, x / y / diagonal neighbours, voxels just outside the k3 and k5 windows, a lone voxel that
    # sorts last (its column windows run past the last key, onto the sentinels)
    voxels = torch.tensor(
        [
            [0, 0, 0],
            [0, 0, 1],
            [0, 0, 2],
            [0, 0, -1],
            [1, 0, 0],
            [0, -1, 1],
            [1, 1, 1],
            [-1, -1, -1],
            [5, 5, 5],
            [0, 0, 3],
            [2, 0, 0],
            [0, 2, 0],
        ]
    )
    t = GraphTensor.from_voxels(voxels)
    for k in (3, 5):
        assert torch.equal(graph_neighbour_table(t.coordinates, k), _oracle_neighbours(t.coordinates.coords, k, 1))


@pytest.mark.parametrize("low", [-7, 3])
@pytest.mark.parametrize("kernel_size", [3, 5])
def test_tables_equal_brute_force_at_every_stride(kernel_size: int, low: int) -> None:
    voxels, _ = _one_sample(14, 0.3, seed=kernel_size + low + 1, low=low)
    g_set = GraphTensor.from_voxels(voxels).coordinates
    for stride in (1, 2, 4):
        assert g_set.stride == stride
        coords = g_set.coords
        assert torch.equal(graph_neighbour_table(g_set, kernel_size), _oracle_neighbours(coords, kernel_size, stride))
        coarse, children = graph_child_table(g_set)
        rows = {tuple(c): i for i, c in enumerate(coords.tolist())}
        expect = [
            [
                rows.get((b, x + qx * stride, y + qy * stride, z + qz * stride), coords.shape[0])
                for qx in (0, 1)
                for qy in (0, 1)
                for qz in (0, 1)
            ]
            for b, x, y, z in coarse.coords.tolist()
        ]
        assert children.tolist() == expect
        g_set = coarse


def test_graph_convolutions_equal_the_eager_backend() -> None:
    torch.manual_seed(0)
    voxels, feats = _one_sample(12, 0.35, seed=3, low=-6)
    layers = [
        SubmanifoldConv3d(3, 4, 5),
        SubmanifoldConv3d(4, 4, 3),
        StridedConv3d(4, 5),
        SubmanifoldConv3d(5, 5, 3),
        SubmanifoldConv3d(5, 6, 1),
        TransposedConv3d(6, 2),
    ]
    for m in layers:
        m.double()
    eager = SparseTensor.from_batch(torch.cat([torch.zeros_like(voxels[:, :1]), voxels], 1), feats, 1)
    graph = GraphTensor.from_voxels(voxels, feats)
    assert torch.equal(graph.F, eager.F)
    for m in layers:
        eager = m(eager)
        m.backend = GraphBackend()
        graph = m(graph)
        m.backend = TorchBackend()
        assert torch.equal(graph.coordinates.coords, eager.C)
        torch.testing.assert_close(graph.F, eager.F, rtol=0, atol=1e-12)  # same pairs, another summation order


def test_duplicate_voxels_keep_the_first_row() -> None:
    voxels = torch.tensor([[1, 2, 3], [0, 0, 0], [1, 2, 3], [-1, 0, 0]])
    feats = torch.tensor([[1.0], [2.0], [3.0], [4.0]])
    t = GraphTensor.from_voxels(voxels, feats)
    assert t.coordinates.coords.tolist() == [[0, -1, 0, 0], [0, 0, 0, 0], [0, 1, 2, 3]]
    assert t.F.flatten().tolist() == [4.0, 2.0, 1.0]
