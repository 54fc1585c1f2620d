"""Sparse 3-D tensors and convolutions in pure PyTorch, with spconv and fused CPU kernels as optional backends.

Public API:
    SparseTensor, CoordinateSet                      -- tensor.py, coordinates.py
    AutoBackend (the default: the fastest that works here), TorchBackend, SpconvBackend, FusedCpuBackend,
    SparseBackend -- auto_backend.py, backends.py, spconv_backend.py, fused_backend.py (+ cpu_kernels*.{cpp,h})
    SubmanifoldConv3d, StridedConv3d, TransposedConv3d, SparseBatchNorm, SparseReLU, ECALayer -- nn.py
    segment_sum, segment_mean, segment_max, segment_pad, segment_count -- segment.py
"""

from minklocpp.sparse.auto_backend import AutoBackend
from minklocpp.sparse.backends import SparseBackend, TorchBackend
from minklocpp.sparse.coordinates import CoordinateSet, KeyCodec
from minklocpp.sparse.fused_backend import FusedCpuBackend
from minklocpp.sparse.nn import (
    ECALayer,
    SparseBatchNorm,
    SparseReLU,
    StridedConv3d,
    SubmanifoldConv3d,
    TransposedConv3d,
    eca_kernel_size,
    me_kaiming_normal_,
)
from minklocpp.sparse.segment import segment_count, segment_max, segment_mean, segment_pad, segment_sum
from minklocpp.sparse.spconv_backend import SpconvBackend
from minklocpp.sparse.tensor import SparseTensor

__all__ = [
    "AutoBackend",
    "CoordinateSet",
    "ECALayer",
    "FusedCpuBackend",
    "KeyCodec",
    "SparseBackend",
    "SparseBatchNorm",
    "SparseReLU",
    "SparseTensor",
    "SpconvBackend",
    "StridedConv3d",
    "SubmanifoldConv3d",
    "TorchBackend",
    "TransposedConv3d",
    "eca_kernel_size",
    "me_kaiming_normal_",
    "segment_count",
    "segment_max",
    "segment_mean",
    "segment_pad",
    "segment_sum",
]
