"""Sparse-convolution backends: objects that compute the three convolutions of the network.

A backend holds no parameters; the modules in ``minklocpp.sparse.nn`` own the weights in the layout
``(K, C_in, C_out)`` and pass them in. Pick one in a Hydra config with its ``_target_``:

    backend:
      _target_: minklocpp.sparse.AutoBackend      # or TorchBackend, SpconvBackend, FusedCpuBackend (fused CPU kernels)
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import torch

from minklocpp.sparse import functional
from minklocpp.sparse.kernel_map import strided_map, submanifold_map, transposed_map
from minklocpp.sparse.tensor import SparseTensor


class SparseBackend(ABC):
    """Computes submanifold, kernel-2 stride-2 and kernel-2 stride-2 transposed convolutions."""

    @abstractmethod
    def submanifold_conv(self, x: SparseTensor, weight: torch.Tensor, kernel_size: int) -> SparseTensor:
        """Odd ``kernel_size`` conv with output voxels = input voxels; weight (k^3, C_in, C_out)."""

    @abstractmethod
    def strided_conv(self, x: SparseTensor, weight: torch.Tensor) -> SparseTensor:
        """Kernel-2 stride-2 conv onto ``floor(c / 2s) * 2s``; weight (8, C_in, C_out)."""

    @abstractmethod
    def transposed_conv(self, x: SparseTensor, weight: torch.Tensor) -> SparseTensor:
        """Kernel-2 stride-2 transposed conv onto the finer set ``x`` was pooled from; weight (8, C_in, C_out)."""

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"

    def __eq__(self, other: object) -> bool:
        return type(other) is type(self)

    def __hash__(self) -> int:
        return hash(type(self))


class TorchBackend(SparseBackend):
    """Pure-PyTorch sparse convolutions (CPU and CUDA, nothing to compile), exact to rounding.

    Kernel maps come from sorted int64 hash keys and ``searchsorted``, are cached on the coordinate
    set and shared by all layers at a stride; the transposed conv reuses the strided conv's map.
    """

    def submanifold_conv(self, x: SparseTensor, weight: torch.Tensor, kernel_size: int) -> SparseTensor:
        kmap = submanifold_map(x.coordinates, kernel_size)
        return x.replace_feats(functional.submanifold_conv(x.F, weight, kmap))

    def strided_conv(self, x: SparseTensor, weight: torch.Tensor) -> SparseTensor:
        coarse, smap = strided_map(x.coordinates)
        return SparseTensor(functional.strided_conv(x.F, weight, smap), coarse)

    def transposed_conv(self, x: SparseTensor, weight: torch.Tensor) -> SparseTensor:
        fine, smap = transposed_map(x.coordinates)
        return SparseTensor(functional.transposed_conv(x.F, weight, smap), fine)
