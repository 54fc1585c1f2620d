"""Sparse layers: convolutions (through a backend), batch norm, ReLU and ECA channel attention.

Convolution weights are ``(K, C_in, C_out)`` (MinkowskiEngine's layout) with the offset order of
``minklocpp.sparse.kernel_map``; no convolution has a bias (MinkowskiEngine's default). A dense
``torch.nn.functional.conv3d`` weight ``(C_out, C_in, k, k, k)`` equals
``weight.reshape(k, k, k, C_in, C_out).permute(4, 3, 0, 1, 2)``; a ``conv_transpose3d`` weight
``(C_in, C_out, 2, 2, 2)`` equals ``weight.reshape(2, 2, 2, C_in, C_out).permute(3, 4, 0, 1, 2)``.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from minklocpp.sparse.backends import SparseBackend, TorchBackend
from minklocpp.sparse.segment import segment_mean
from minklocpp.sparse.tensor import SparseTensor


def me_kaiming_normal_(weight: torch.Tensor) -> torch.Tensor:
    """MinkowskiEngine's ``kaiming_normal_(kernel, mode='fan_out', nonlinearity='relu')``.

    ME keeps a (K, C_in, C_out) kernel, so fan_out = K * C_out. A 1x1 stride-1 kernel is stored as
    a 2-D (C_in, C_out) matrix there and ME's fan rule treats 2-D tensors like ``nn.Linear``
    weights, making its "fan_out" C_in; that is reproduced for K = 1.
    """
    volume, c_in, c_out = weight.shape
    fan = c_in if volume == 1 else volume * c_out
    with torch.no_grad():
        return weight.normal_(0.0, math.sqrt(2.0 / fan))


class _SparseConv(nn.Module):
    """Shared parts of the sparse convolutions: the weight and the backend."""

    def __init__(self, in_channels: int, out_channels: int, volume: int, backend: SparseBackend | None) -> None:
        super().__init__()
        self.in_channels = in_channels
        self.out_channels = out_channels
        self.backend = backend if backend is not None else TorchBackend()
        self.weight = nn.Parameter(torch.empty(volume, in_channels, out_channels))
        self.reset_parameters()

    def reset_parameters(self) -> None:
        """MinkowskiEngine's default: uniform(+-1/sqrt(C_in * K))."""
        bound = 1.0 / math.sqrt(self.in_channels * self.weight.shape[0])
        nn.init.uniform_(self.weight, -bound, bound)

    def extra_repr(self) -> str:
        return f"{self.in_channels}, {self.out_channels}, backend={self.backend!r}"


class SubmanifoldConv3d(_SparseConv):
    """Odd-kernel conv whose output voxels are the input voxels (ME stride-1 semantics).

    ``y_u = sum_d W_d x_{u + d s}`` over offsets ``d`` in ``[-k//2, k//2]^3`` scaled by the tensor
    stride ``s``, for existing neighbours only. Weight (k^3, C_in, C_out).
    """

    def __init__(
        self, in_channels: int, out_channels: int, kernel_size: int = 3, backend: SparseBackend | None = None
    ) -> None:
        if kernel_size % 2 != 1:
            raise ValueError(f"submanifold kernels must be odd, got {kernel_size}")
        super().__init__(in_channels, out_channels, kernel_size**3, backend)
        self.kernel_size = kernel_size

    def forward(self, x: SparseTensor) -> SparseTensor:
        """(N, C_in) at stride s -> (N, C_out) at stride s."""
        return self.backend.submanifold_conv(x, self.weight, self.kernel_size)

    def extra_repr(self) -> str:
        return f"{super().extra_repr()}, kernel_size={self.kernel_size}"


class StridedConv3d(_SparseConv):
    """Kernel-2 stride-2 conv: output ``o = floor(c / 2s) * 2s``, ``y_o = sum_q W_q x_{o + q s}``.

    ``q`` in ``{0, 1}^3`` (ME's even-kernel offsets). Weight (8, C_in, C_out).
    """

    def __init__(self, in_channels: int, out_channels: int, backend: SparseBackend | None = None) -> None:
        super().__init__(in_channels, out_channels, 8, backend)

    def forward(self, x: SparseTensor) -> SparseTensor:
        """(N_f, C_in) at stride s -> (N_c, C_out) at stride 2s."""
        return self.backend.strided_conv(x, self.weight)


class TransposedConv3d(_SparseConv):
    """Kernel-2 stride-2 transposed conv onto the finer voxels the input was pooled from.

    ``y_f = W_q x_o`` for the parent ``o`` of ``f`` and ``q = (f - o) / s``: exactly the transpose of
    ``StridedConv3d``'s map. Weight (8, C_in, C_out). Default init is ME's for transposed convs,
    uniform(+-1/sqrt(C_out * 8)).
    """

    def __init__(self, in_channels: int, out_channels: int, backend: SparseBackend | None = None) -> None:
        super().__init__(in_channels, out_channels, 8, backend)

    def reset_parameters(self) -> None:
        bound = 1.0 / math.sqrt(self.out_channels * self.weight.shape[0])
        nn.init.uniform_(self.weight, -bound, bound)

    def forward(self, x: SparseTensor) -> SparseTensor:
        """(N_c, C_in) at stride 2s -> (N_f, C_out) at stride s."""
        return self.backend.transposed_conv(x, self.weight)


class SparseBatchNorm(nn.BatchNorm1d):
    """``nn.BatchNorm1d`` over the (N, C) features of all voxels of the batch."""

    def forward(self, x: SparseTensor) -> SparseTensor:  # type: ignore[override]
        return x.replace_feats(super().forward(x.F))


class SparseReLU(nn.Module):
    """ReLU on the features; ``inplace=True`` overwrites ``x.F`` (safe after batch norm)."""

    def __init__(self, inplace: bool = False) -> None:
        super().__init__()
        self.inplace = inplace

    def forward(self, x: SparseTensor) -> SparseTensor:
        return x.replace_feats(torch.relu_(x.F) if self.inplace else torch.relu(x.F))

    def extra_repr(self) -> str:
        return "inplace=True" if self.inplace else ""


def eca_kernel_size(channels: int, gamma: int = 2, b: int = 1) -> int:
    """ECA's adaptive kernel: t = int(|(log2 C + b) / gamma|), k = t if t is odd else t + 1."""
    t = int(abs((math.log2(channels) + b) / gamma))
    return t if t % 2 else t + 1


class ECALayer(nn.Module):
    """Efficient channel attention on a sparse tensor.

    Per sample: global average over its voxels (B, C) -> Conv1d(1, 1, k, pad (k-1)//2, no bias)
    along channels -> sigmoid -> multiply every voxel's features channel-wise.
    """

    def __init__(self, channels: int, gamma: int = 2, b: int = 1) -> None:
        super().__init__()
        k = eca_kernel_size(channels, gamma, b)
        self.conv = nn.Conv1d(1, 1, kernel_size=k, padding=(k - 1) // 2, bias=False)

    def forward(self, x: SparseTensor) -> SparseTensor:
        """(N, C) -> (N, C)."""
        pooled = segment_mean(x.F, x.batch_index, x.batch_size)
        attention = torch.sigmoid(self.conv(pooled.unsqueeze(1)).squeeze(1))
        return x.replace_feats(x.F * attention.index_select(0, x.batch_index))
