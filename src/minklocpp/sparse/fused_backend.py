"""``FusedCpuBackend``: the torch backend's kernel maps with fused gather-multiply-scatter kernels on CPU.

The pure-PyTorch convolutions gather the rows of each kernel offset into a buffer, multiply it with ``torch.mm``
and scatter-add the product, so every row crosses memory three times. On the cloud branch at batch 32 that
traffic is most of the time the convolutions take (``benchmarks/sparse_conv_floor.py``). The kernels of
``cpu_kernels.cpp`` keep a few pairs' rows in AVX-512 registers from the gather to the scatter-add.

Opt-in, like spconv (``sparse_backend=fused_cpu``). The kernels are compiled by ``torch.utils.cpp_extension``
when the backend is built on a machine without CUDA (on one with CUDA, at the first CPU convolution). That needs
a C++ compiler, Python's headers and an AVX-512 CPU; without them a RuntimeWarning names what is missing, and the
torch backend's code runs every convolution. The build is cached in ``TORCH_EXTENSIONS_DIR`` (by default ``~/.cache/torch_extensions``). The kernels run float32
on one thread; the centre offset's product is a ``torch.mm`` and uses the intra-op threads. Whatever the
kernels do not cover runs the torch backend's code, with the same maps and the same results up to float32
rounding: CUDA tensors, other dtypes (autocast), and channel counts that are not multiples of 16.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

import torch
from torch.autograd.function import once_differentiable

from minklocpp.sparse import functional
from minklocpp.sparse.backends import TorchBackend
from minklocpp.sparse.coordinates import CoordinateSet
from minklocpp.sparse.kernel_map import StridedMap, strided_map, submanifold_map, transposed_map
from minklocpp.sparse.tensor import SparseTensor

SOURCE = Path(__file__).with_name("cpu_kernels.cpp")
_kernels: ModuleType | None = None
_unavailable: str | None = None  # why the kernels cannot be built here, once that is known


def kernels() -> ModuleType:
    """The compiled kernels (built on first call, then loaded from the cache); RuntimeError when they cannot be."""
    global _kernels
    if _kernels is None:
        capability = torch.backends.cpu.get_cpu_capability()
        if capability != "AVX512":
            raise RuntimeError(
                f"FusedCpuBackend needs an AVX-512 CPU; this one offers {capability}. "
                "Use minklocpp.sparse.TorchBackend (sparse_backend=torch)."
            )
        from torch.utils.cpp_extension import load

        try:
            _kernels = load(name="minklocpp_cpu_kernels", sources=[str(SOURCE)],
                            extra_cflags=["-O3", "-mavx512f", "-mfma"], verbose=False)
        except (OSError, RuntimeError, ImportError) as error:
            raise RuntimeError(
                f"FusedCpuBackend could not compile {SOURCE} ({type(error).__name__}: {error}). It needs a C++ "
                "compiler (g++) and Python's headers. Use minklocpp.sparse.TorchBackend (sparse_backend=torch)."
            ) from error
    return _kernels


def available() -> bool:
    """Whether the kernels run here. The first time they cannot be built, a RuntimeWarning gives the reason and
    says that the torch backend's code runs instead; later calls answer at once."""
    global _unavailable
    if _kernels is not None:
        return True
    if _unavailable is None:
        try:
            kernels()
            return True
        except RuntimeError as error:
            _unavailable = str(error)
            warnings.warn(f"{error} Meanwhile the torch backend's code runs every convolution (the same results "
                          "up to float32 rounding, at its speed).", RuntimeWarning, stacklevel=2)
    return False


def _width_ok(channels: int) -> bool:
    """The kernels' output rows are whole AVX-512 registers."""
    return channels > 0 and channels % 16 == 0


@dataclass(frozen=True)
class PairPlan:
    """One convolution as lists of pairs: ``y[out] += x[in] @ W[offset]`` for every ``(offset, in, out)``.

    Attributes:
        rows_out: the number of output rows.
        centre: the offset whose product every row gets (``y = x @ W[centre]`` first; the submanifold centre),
            or None (``y`` starts at zero).
        pairs: ``(offset, in_rows, out_rows)``, two contiguous (P,) int64 tensors each.
    """

    rows_out: int
    centre: int | None
    pairs: tuple[tuple[int, torch.Tensor, torch.Tensor], ...]


class FusedPairConvFunction(torch.autograd.Function):
    """A ``PairPlan`` convolution; (N_in, C_in), (K, C_in, C_out) -> (rows_out, C_out), float32 CPU.

    Backward: ``gx[in] += g[out] @ W[offset]^T`` and ``gW[offset] += x[in]^T g[out]``, each pair list in one
    kernel call. Only the input features and the weight are saved.
    """

    @staticmethod
    def forward(ctx: Any, feats: torch.Tensor, weight: torch.Tensor, plan: PairPlan) -> torch.Tensor:
        ops = kernels()
        x, w = feats.contiguous(), weight.contiguous()
        ctx.save_for_backward(x, w)
        ctx.plan = plan
        y = torch.mm(x, w[plan.centre]) if plan.centre is not None else x.new_zeros(plan.rows_out, w.shape[2])
        for offset, rows_in, rows_out in plan.pairs:
            ops.gather_gemm_scatter(x, w[offset], rows_in, rows_out, y)
        return y

    @staticmethod
    @once_differentiable  # the kernels write in place, outside autograd: no gradient of the gradient
    def backward(ctx: Any, grad: torch.Tensor) -> tuple[torch.Tensor | None, torch.Tensor | None, None]:
        ops = kernels()
        x, w = ctx.saved_tensors
        plan: PairPlan = ctx.plan
        need_x, need_w = ctx.needs_input_grad[:2]
        g = grad.contiguous()
        gx = gw = None
        if need_x:
            wt = w.transpose(1, 2).contiguous()
            gx = torch.mm(g, wt[plan.centre]) if plan.centre is not None else x.new_zeros(x.shape)
            for offset, rows_in, rows_out in plan.pairs:
                ops.gather_gemm_scatter(g, wt[offset], rows_out, rows_in, gx)
        if need_w:
            gw = torch.zeros_like(w)
            if plan.centre is not None:
                torch.mm(x.t(), g, out=gw[plan.centre])
            for offset, rows_in, rows_out in plan.pairs:
                ops.gather_outer_add(x, g, rows_in, rows_out, gw[offset])
        return gx, gw, None


class FusedCpuBackend(TorchBackend):
    """``TorchBackend`` whose k > 1 convolutions on float32 CPU tensors run the fused kernels (see the module)."""

    def __init__(self) -> None:
        if not torch.cuda.is_available():
            available()  # a CPU-only machine will run them: build (or load) them now, so a warning comes at start

    @staticmethod
    def _fused(x: SparseTensor, weight: torch.Tensor, volume: int) -> bool:
        """Whether the kernels cover this call; the torch backend's code runs it otherwise. A weight of the
        wrong shape for the features is refused as the torch backend refuses it."""
        feats = x.F
        functional._check(feats, weight, volume)
        input_grad = feats.requires_grad and torch.is_grad_enabled()
        return (feats.device.type == "cpu" and x.coordinates.device.type == "cpu" and feats.dtype == torch.float32
                and not torch.is_autocast_enabled("cpu") and _width_ok(weight.shape[2])
                and (_width_ok(weight.shape[1]) or not input_grad) and available())

    def submanifold_conv(self, x: SparseTensor, weight: torch.Tensor, kernel_size: int) -> SparseTensor:
        if kernel_size == 1 or not self._fused(x, weight, kernel_size**3):
            return super().submanifold_conv(x, weight, kernel_size)
        kmap = submanifold_map(x.coordinates, kernel_size)
        pairs = []
        for o, o_neg, a, b in kmap.groups:  # one look-up serves the offset and its opposite
            pairs += [(o, kmap.in_index[a:b], kmap.out_index[a:b]), (o_neg, kmap.out_index[a:b], kmap.in_index[a:b])]
        plan = PairPlan(kmap.num_points, kmap.kernel_volume // 2, tuple(pairs))
        return x.replace_feats(FusedPairConvFunction.apply(x.F, weight, plan))

    @staticmethod
    def _kernel2(x: SparseTensor, weight: torch.Tensor, target: CoordinateSet, smap: StridedMap, pool: bool) -> SparseTensor:
        """The kernel-2 stride-2 convolution over ``smap`` onto ``target``: fine -> coarse when ``pool``, else back."""
        rows_in, rows_out = (smap.fine_index, smap.coarse_index) if pool else (smap.coarse_index, smap.fine_index)
        pairs = tuple((q, rows_in[a:b], rows_out[a:b]) for q, a, b in smap.groups)
        plan = PairPlan(smap.num_coarse if pool else smap.num_fine, None, pairs)
        return SparseTensor(FusedPairConvFunction.apply(x.F, weight, plan), target)

    def strided_conv(self, x: SparseTensor, weight: torch.Tensor) -> SparseTensor:
        if not self._fused(x, weight, 8):
            return super().strided_conv(x, weight)
        return self._kernel2(x, weight, *strided_map(x.coordinates), pool=True)

    def transposed_conv(self, x: SparseTensor, weight: torch.Tensor) -> SparseTensor:
        if not self._fused(x, weight, 8):
            return super().transposed_conv(x, weight)
        return self._kernel2(x, weight, *transposed_map(x.coordinates), pool=False)
