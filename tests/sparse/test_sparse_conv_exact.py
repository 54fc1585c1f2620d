"""Every sparse convolution equals the dense torch convolution restricted to the active voxels."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F
from sparse_helpers import (
    at_voxels,
    dense_conv_weight,
    dense_transposed_weight,
    random_voxels,
    to_dense,
)

from minklocpp.sparse import SparseTensor, StridedConv3d, SubmanifoldConv3d, TransposedConv3d

TOL = {torch.float64: 1e-10, torch.float32: 1e-5}
ORIGIN = -8  # multiple of 8: the dense lattices of strides 1, 2, 4 all start here
SIZE = 12


def _input(dtype: torch.dtype, seed: int = 0, occupancy: float = 0.25) -> SparseTensor:
    coords, feats = random_voxels(2, SIZE, occupancy, seed, low=-5, channels=3, dtype=dtype)
    return SparseTensor.from_batch(coords, feats)


def _at_stride(x: SparseTensor, stride: int) -> SparseTensor:
    """Pool ``x`` to ``stride`` with random strided convs (the only way to reach stride > 1)."""
    while x.stride < stride:
        x = StridedConv3d(x.F.shape[1], 4).to(x.dtype)(x)
    return x


def _grid(stride: int) -> int:
    return (SIZE + 8) // stride


@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
@pytest.mark.parametrize("stride", [1, 2, 4])
@pytest.mark.parametrize("kernel_size", [1, 3, 5])
def test_submanifold_equals_dense(dtype: torch.dtype, stride: int, kernel_size: int) -> None:
    torch.manual_seed(1)
    x = _at_stride(_input(dtype), stride)
    conv = SubmanifoldConv3d(x.F.shape[1], 5, kernel_size).to(dtype)
    y = conv(x)
    assert y.coordinates is x.coordinates
    dense = F.conv3d(
        to_dense(x, ORIGIN, _grid(stride)), dense_conv_weight(conv.weight, kernel_size), padding=kernel_size // 2
    )
    err = (at_voxels(dense, y, ORIGIN) - y.F).abs().max().item()
    assert err <= TOL[dtype]


@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
@pytest.mark.parametrize("stride", [1, 2])
def test_strided_equals_dense(dtype: torch.dtype, stride: int) -> None:
    torch.manual_seed(2)
    x = _at_stride(_input(dtype), stride)
    conv = StridedConv3d(x.F.shape[1], 6).to(dtype)
    y = conv(x)
    assert y.stride == 2 * stride
    dense = F.conv3d(to_dense(x, ORIGIN, _grid(stride)), dense_conv_weight(conv.weight, 2), stride=2)
    assert (at_voxels(dense, y, ORIGIN) - y.F).abs().max().item() <= TOL[dtype]
    # Output voxels are exactly the cells holding at least one input voxel, at multiples of 2s.
    occupied = F.max_pool3d(to_dense(x.replace_feats(torch.ones_like(x.F[:, :1])), ORIGIN, _grid(stride)), 2)
    assert int(occupied.sum()) == len(y)
    assert bool((at_voxels(occupied, y, ORIGIN) == 1).all())
    assert bool((y.C[:, 1:] % (2 * stride) == 0).all())


@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
@pytest.mark.parametrize("fine_stride", [1, 2])
def test_transposed_equals_dense(dtype: torch.dtype, fine_stride: int) -> None:
    torch.manual_seed(3)
    fine = _at_stride(_input(dtype), fine_stride)
    coarse = StridedConv3d(fine.F.shape[1], 4).to(dtype)(fine)
    coarse = coarse.replace_feats(torch.randn(len(coarse), 4, dtype=dtype))
    conv = TransposedConv3d(4, 3).to(dtype)
    y = conv(coarse)
    assert y.coordinates is fine.coordinates
    dense = F.conv_transpose3d(
        to_dense(coarse, ORIGIN, _grid(2 * fine_stride)), dense_transposed_weight(conv.weight), stride=2
    )
    assert (at_voxels(dense, y, ORIGIN) - y.F).abs().max().item() <= TOL[dtype]


def test_transposed_is_adjoint_of_strided() -> None:
    """<down(x), z> == <x, up(z)> with the transposed weight: the maps are exact transposes."""
    torch.manual_seed(4)
    x = _input(torch.float64)
    down = StridedConv3d(3, 4).to(torch.float64)
    y = down(x)
    z = y.replace_feats(torch.randn(len(y), 4, dtype=torch.float64))
    up = TransposedConv3d(4, 3).to(torch.float64)
    with torch.no_grad():
        up.weight.copy_(down.weight.transpose(1, 2))
    lhs = (y.F * z.F).sum()
    rhs = (x.F * up(z).F).sum()
    assert abs(lhs - rhs).item() < 1e-10


def test_subm_without_neighbours_is_centre_matmul() -> None:
    coords = torch.tensor([[0, 0, 0, 0], [0, 10, 10, 10], [1, 0, 0, 0]])
    x = SparseTensor.from_batch(coords, torch.randn(3, 2, dtype=torch.float64))
    conv = SubmanifoldConv3d(2, 3, 3).to(torch.float64)
    assert torch.allclose(conv(x).F, x.F @ conv.weight[13])


def test_samples_do_not_mix() -> None:
    """Identical positions in two samples are not neighbours of each other."""
    coords = torch.tensor([[0, 0, 0, 0], [1, 0, 0, 1]])
    x = SparseTensor.from_batch(coords, torch.ones(2, 1, dtype=torch.float64))
    conv = SubmanifoldConv3d(1, 1, 3).to(torch.float64)
    assert torch.allclose(conv(x).F[:, 0], conv.weight[13, 0, 0].expand(2))


@pytest.mark.gpu
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_torch_backend_on_cuda_matches_cpu() -> None:
    torch.manual_seed(5)
    coords, feats = random_voxels(2, SIZE, 0.25, seed=5, low=-5, channels=3, dtype=torch.float64)
    layers = [SubmanifoldConv3d(3, 4, 5), StridedConv3d(4, 4), SubmanifoldConv3d(4, 4, 3), TransposedConv3d(4, 2)]
    results = []
    for device in ("cpu", "cuda"):
        f = feats.to(device).requires_grad_()
        y = SparseTensor.from_batch(coords.to(device), f)
        for layer in layers:
            y = layer.to(device=device, dtype=torch.float64)(y)
        y.F.square().sum().backward()
        results.append((y.C.cpu(), y.F.detach().cpu(), f.grad.cpu(), [m.weight.grad.cpu() for m in layers]))
        for layer in layers:
            layer.weight.grad = None
    (c0, y0, g0, w0), (c1, y1, g1, w1) = results
    assert torch.equal(c0, c1)
    assert torch.allclose(y0, y1, atol=1e-10) and torch.allclose(g0, g1, atol=1e-10)
    assert all(torch.allclose(a, b, atol=1e-10) for a, b in zip(w0, w1))
