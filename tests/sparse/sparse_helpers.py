"""Random voxel grids and dense-grid references shared by the sparse tests."""

from __future__ import annotations

import torch

from minklocpp.sparse import SparseTensor


def random_voxels(
    batch: int,
    size: int,
    occupancy: float,
    seed: int,
    low: int = -5,
    channels: int = 3,
    dtype: torch.dtype = torch.float64,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Shuffled unique (M, 4) coords in ``[low, low + size)^3`` and (M, C) random features."""
    gen = torch.Generator().manual_seed(seed)
    occupied = torch.rand(batch, size, size, size, generator=gen) < occupancy
    coords = occupied.nonzero()
    coords[:, 1:] += low
    coords = coords[torch.randperm(coords.shape[0], generator=gen)]
    feats = torch.randn(coords.shape[0], channels, generator=gen, dtype=dtype)
    return coords, feats


def to_dense(x: SparseTensor, origin: int, size: int) -> torch.Tensor:
    """(B, C, size, size, size) grid of the lattice at ``x.stride``; cell g holds voxel origin + g*s."""
    grid = x.F.new_zeros(x.batch_size, x.F.shape[1], size, size, size)
    g = (x.C[:, 1:] - origin) // x.stride
    assert bool((g >= 0).all()) and bool((g < size).all()), "grid too small for these voxels"
    grid[x.C[:, 0], :, g[:, 0], g[:, 1], g[:, 2]] = x.F
    return grid


def at_voxels(grid: torch.Tensor, x: SparseTensor, origin: int) -> torch.Tensor:
    """(N, C) values of a dense grid (at ``x.stride``) at the voxels of ``x``."""
    g = (x.C[:, 1:] - origin) // x.stride
    return grid[x.C[:, 0], :, g[:, 0], g[:, 1], g[:, 2]]


def dense_conv_weight(weight: torch.Tensor, kernel_size: int) -> torch.Tensor:
    """(k^3, C_in, C_out) -> conv3d's (C_out, C_in, k, k, k)."""
    k = kernel_size
    return weight.reshape(k, k, k, weight.shape[1], weight.shape[2]).permute(4, 3, 0, 1, 2)


def dense_transposed_weight(weight: torch.Tensor) -> torch.Tensor:
    """(8, C_in, C_out) -> conv_transpose3d's (C_in, C_out, 2, 2, 2)."""
    return weight.reshape(2, 2, 2, weight.shape[1], weight.shape[2]).permute(3, 4, 0, 1, 2)
