"""gradcheck (float64) of the custom autograd functions w.r.t. features and weights."""

from __future__ import annotations

import pytest
import torch
from sparse_helpers import random_voxels

from minklocpp.sparse import SparseTensor
from minklocpp.sparse.functional import (
    StridedConvFunction,
    SubmanifoldConvFunction,
    TransposedConvFunction,
)
from minklocpp.sparse.kernel_map import strided_map, submanifold_map


def _coordinates(seed: int = 0):
    coords, feats = random_voxels(2, 4, 0.5, seed, low=-2, channels=2)
    return SparseTensor.from_batch(coords, feats).coordinates


@pytest.mark.parametrize("kernel_size", [3, 5])
@pytest.mark.parametrize("stride", [1, 2])
def test_submanifold_gradcheck(kernel_size: int, stride: int) -> None:
    cs = _coordinates()
    if stride == 2:
        cs, _ = strided_map(cs)
    kmap = submanifold_map(cs, kernel_size)
    assert kmap.groups, "the test grid should have neighbours"
    gen = torch.Generator().manual_seed(1)
    x = torch.randn(len(cs), 2, dtype=torch.float64, generator=gen, requires_grad=True)
    w = torch.randn(kernel_size**3, 2, 3, dtype=torch.float64, generator=gen, requires_grad=True)
    # Full Jacobians for k=3; random-projection (fast mode) checks for the 125-offset k=5 kernel.
    fn = lambda a, b: SubmanifoldConvFunction.apply(a, b, kmap)  # noqa: E731
    assert torch.autograd.gradcheck(fn, (x, w), fast_mode=kernel_size == 5)


def test_strided_gradcheck() -> None:
    cs = _coordinates()
    _, smap = strided_map(cs)
    gen = torch.Generator().manual_seed(2)
    x = torch.randn(len(cs), 2, dtype=torch.float64, generator=gen, requires_grad=True)
    w = torch.randn(8, 2, 3, dtype=torch.float64, generator=gen, requires_grad=True)
    assert torch.autograd.gradcheck(lambda a, b: StridedConvFunction.apply(a, b, smap), (x, w))


def test_transposed_gradcheck() -> None:
    cs = _coordinates()
    coarse, smap = strided_map(cs)
    gen = torch.Generator().manual_seed(3)
    x = torch.randn(len(coarse), 3, dtype=torch.float64, generator=gen, requires_grad=True)
    w = torch.randn(8, 3, 2, dtype=torch.float64, generator=gen, requires_grad=True)
    assert torch.autograd.gradcheck(lambda a, b: TransposedConvFunction.apply(a, b, smap), (x, w))


def test_only_requested_gradients_are_computed() -> None:
    cs = _coordinates()
    kmap = submanifold_map(cs, 3)
    x = torch.randn(len(cs), 2, dtype=torch.float64)
    w = torch.randn(27, 2, 3, dtype=torch.float64, requires_grad=True)
    SubmanifoldConvFunction.apply(x, w, kmap).sum().backward()
    assert x.grad is None and w.grad is not None
