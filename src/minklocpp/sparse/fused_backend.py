"""``FusedCpuBackend``: the torch backend's kernel maps with fused gather-multiply-scatter kernels on CPU.

The pure-PyTorch convolutions gather the rows of each kernel offset into a buffer, multiply it with ``torch.mm``
and scatter-add the product, so every row crosses memory three times. On the cloud branch at batch 32 that
traffic is most of the time the convolutions take (``benchmarks/investigations/sparse_conv_floor.py``). The kernels of
``cpu_kernels.cpp`` keep a few pairs' rows in vector registers from the gather to the scatter-add, one call per
convolution, on torch's intra-op threads (``torch.get_num_threads()``, which the suite's ``threads`` sets).

Instruction sets: the module holds an AVX-512 and an AVX2 + FMA variant of every kernel and runs the best one the
CPU has (cpuid), or the one ``isa`` (the constructor argument, ``sparse_backend.isa``) or the environment
variable ``MINKLOCPP_FUSED_ISA`` names (``avx512`` | ``avx2``; the argument wins). Results: the same bits at
any thread count in the forward pass and the input gradient, the weight gradient up to float32 summation order;
the same bits at a fixed thread count (tests/sparse/test_fused_threads.py).

The kernels are compiled by ``torch.utils.cpp_extension`` when the backend is built on a machine without CUDA
(on one with CUDA, at the first CPU convolution). That needs a C++ compiler (g++: the variants are compiled with
``#pragma GCC target``), Python's headers and an x86-64 CPU with AVX2 + FMA; without them a RuntimeWarning names
what is missing, and the torch backend's code runs every convolution. The build is cached in
``TORCH_EXTENSIONS_DIR`` (by default ``~/.cache/torch_extensions``) under a name with the sources' hash. The
centre offset's product is a ``torch.mm``. Whatever the kernels do not cover runs the torch backend's code, with
the same maps and the same results up to float32 rounding: CUDA tensors, other dtypes (autocast), and channel
counts that are not multiples of 16.
"""

from __future__ import annotations

import hashlib
import os
import platform
import sys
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
SOURCES = (SOURCE, Path(__file__).with_name("cpu_kernels_simd.h"))
ISA_ENV = "MINKLOCPP_FUSED_ISA"
ISAS = ("avx512", "avx2")  # the variants, best first
# at::parallel_for is inline OpenMP: without -fopenmp it runs serially. libgomp.so.1 is the one torch loaded.
CFLAGS = ("-O3", "-fopenmp")
LDFLAGS = ("-fopenmp",)
_kernels: ModuleType | None = None
_unavailable: str | None = None  # why the kernels cannot be built here, once that is known


def source_hash() -> str:
    """The first 12 hex digits of the SHA-256 of the kernels' sources, flags and the Python environment (names
    their build and the auto cache). The environment (``sys.prefix``) is in it because the build command holds
    that environment's torch include path: two virtualenvs sharing one build folder rebuilt it on every switch."""
    digest = hashlib.sha256(" ".join((*CFLAGS, *LDFLAGS, sys.prefix)).encode())
    for path in SOURCES:
        digest.update(path.read_bytes())
    return digest.hexdigest()[:12]


def kernels() -> ModuleType:
    """The compiled kernels (built on first call, then loaded from the cache); RuntimeError when they cannot be."""
    global _kernels
    if _kernels is None:
        if platform.machine().lower() not in ("x86_64", "amd64"):
            raise RuntimeError(
                f"FusedCpuBackend needs an x86-64 CPU; this one is {platform.machine()}. "
                "Use minklocpp.sparse.TorchBackend (sparse_backend=torch)."
            )
        from torch.utils.cpp_extension import load

        try:
            module = load(
                name=f"minklocpp_cpu_kernels_{source_hash()}",
                sources=[str(SOURCE)],
                extra_cflags=list(CFLAGS),
                extra_ldflags=list(LDFLAGS),
                verbose=False,
            )
        except (OSError, RuntimeError, ImportError) as error:
            raise RuntimeError(
                f"FusedCpuBackend could not compile {SOURCE} ({type(error).__name__}: {error}). It needs a C++ "
                "compiler (g++) and Python's headers. Use minklocpp.sparse.TorchBackend (sparse_backend=torch)."
            ) from error
        if not _supported(module):
            raise RuntimeError(
                "FusedCpuBackend needs a CPU with AVX-512 or AVX2 + FMA; this one has neither. "
                "Use minklocpp.sparse.TorchBackend (sparse_backend=torch)."
            )
        _kernels = module
    return _kernels


def _supported(module: ModuleType) -> tuple[str, ...]:
    """The variants ``module`` finds the CPU has, best first (cpuid)."""
    return tuple(module.supported_isas())


def cpu_isas() -> tuple[str, ...]:
    """The kernel variants this CPU runs, best first (cpuid); RuntimeError where the kernels cannot be built."""
    return _supported(kernels())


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
            warnings.warn(
                f"{error} Meanwhile the torch backend's code runs every convolution (the same results "
                "up to float32 rounding, at its speed).",
                RuntimeWarning,
                stacklevel=2,
            )
    return False


def requested_isa(isa: str | None) -> str | None:
    """``isa`` or, when it is None / ``auto``, the environment's ``MINKLOCPP_FUSED_ISA`` (None: the best).
    ValueError for a name that is no variant."""
    for source, value in (("sparse_backend.isa", isa), (ISA_ENV, os.environ.get(ISA_ENV))):
        if value is None or str(value).strip().lower() in ("", "auto"):
            continue
        name = str(value).strip().lower()
        if name not in ISAS:
            raise ValueError(f"{source}={value!r}: the fused kernels' variants are {' | '.join(ISAS)} (or auto)")
        return name
    return None


def _width_ok(channels: int) -> bool:
    """The kernels' output rows are whole 16-float blocks (one AVX-512 register, two AVX2 ones)."""
    return channels > 0 and channels % 16 == 0


@dataclass(frozen=True)
class PairPlan:
    """One convolution as segments of pairs: ``y[out] += x[in] @ W[k]`` for every segment ``(k, start, end, swap)``
    of ``segs`` and pair ``p`` in ``[start, end)``, where ``(in, out) = (ia[p], ib[p])``, swapped when ``swap``
    differs from ``flip``.

    Attributes:
        rows_out: the number of output rows.
        centre: the offset whose product every row gets (``y = x @ W[centre]`` first; the submanifold centre),
            or None (``y`` starts at zero).
        ia, ib: (P,) int64 contiguous index arrays.
        segs: (S, 4) int64 table of ``(k, start, end, swap)``.
        flip: read every segment the other way round (the transposed convolution reads the strided one's).
    """

    rows_out: int
    centre: int | None
    ia: torch.Tensor
    ib: torch.Tensor
    segs: torch.Tensor
    flip: bool


class FusedPairConvFunction(torch.autograd.Function):
    """A ``PairPlan`` convolution; (N_in, C_in), (K, C_in, C_out) -> (rows_out, C_out), float32 CPU.

    Backward: ``gx[in] += g[out] @ W[k]^T`` (the plan read flipped) and ``gW[k] += x[in]^T g[out]``, each one
    kernel call. Only the input features and the weight are saved.
    """

    @staticmethod
    def forward(ctx: Any, feats: torch.Tensor, weight: torch.Tensor, plan: PairPlan, isa: int) -> torch.Tensor:
        ops = kernels()
        x, w = feats.contiguous(), weight.contiguous()
        ctx.save_for_backward(x, w)
        ctx.plan, ctx.isa = plan, isa
        y = torch.mm(x, w[plan.centre]) if plan.centre is not None else x.new_zeros(plan.rows_out, w.shape[2])
        ops.conv_gemm(x, w, plan.ia, plan.ib, plan.segs, y, plan.flip, isa)
        return y

    @staticmethod
    @once_differentiable  # the kernels write in place, outside autograd: no gradient of the gradient
    def backward(ctx: Any, grad: torch.Tensor) -> tuple[torch.Tensor | None, torch.Tensor | None, None, None]:
        ops = kernels()
        x, w = ctx.saved_tensors
        plan: PairPlan = ctx.plan
        need_x, need_w = ctx.needs_input_grad[:2]
        g = grad.contiguous()
        gx = gw = None
        if need_x:
            wt = w.transpose(1, 2).contiguous()
            gx = torch.mm(g, wt[plan.centre]) if plan.centre is not None else x.new_zeros(x.shape)
            ops.conv_gemm(g, wt, plan.ia, plan.ib, plan.segs, gx, not plan.flip, ctx.isa)
        if need_w:
            gw = torch.zeros_like(w)
            if plan.centre is not None:
                torch.mm(x.t(), g, out=gw[plan.centre])
            ops.conv_outer(x, g, plan.ia, plan.ib, plan.segs, gw, plan.flip, ctx.isa)
        return gx, gw, None, None


def _segments(rows: list[list[int]]) -> torch.Tensor:
    return torch.tensor(rows, dtype=torch.int64).reshape(-1, 4)


def submanifold_segments(
    coordinates: CoordinateSet, kernel_size: int
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """``(ia, ib, segs)`` of the submanifold map of ``coordinates`` (cached on it): every group gives its offset
    (in -> out) and the opposite one (the same pairs swapped)."""
    key = ("fused.submanifold", kernel_size)
    plan = coordinates.cache.get(key)
    if plan is None:
        kmap = submanifold_map(coordinates, kernel_size)
        rows = []
        for o, o_neg, a, b in kmap.groups:  # one look-up serves the offset and its opposite
            rows += [[o, a, b, 0], [o_neg, a, b, 1]]
        plan = (kmap.in_index, kmap.out_index, _segments(rows))
        coordinates.cache[key] = plan
    return plan


def strided_segments(smap: StridedMap) -> torch.Tensor:
    """``segs`` of a strided map, fine -> coarse (``ia`` the fine rows, ``ib`` their parents)."""
    return _segments([[q, a, b, 0] for q, a, b in smap.groups])


class FusedCpuBackend(TorchBackend):
    """``TorchBackend`` whose k > 1 convolutions on float32 CPU tensors run the fused kernels (see the module).

    Args:
        isa: the kernel variant, ``avx512`` | ``avx2``; None or ``auto``: ``MINKLOCPP_FUSED_ISA`` where it is set,
            else the best the CPU has. A variant the CPU lacks gets a RuntimeWarning and the best it has (a
            checkpoint that names one still loads anywhere).
    """

    def __init__(self, isa: str | None = None) -> None:
        self.requested = requested_isa(isa)
        self._isa: str | None = None
        if not torch.cuda.is_available():
            available()  # a CPU-only machine will run them: build (or load) them now, so a warning comes at start

    @property
    def isa(self) -> str | None:
        """The variant the kernels run (None where they cannot run here)."""
        if self._isa is None and available():
            have = cpu_isas()
            self._isa = self.requested if self.requested in have else have[0]
            if self.requested is not None and self.requested not in have:
                warnings.warn(
                    f"FusedCpuBackend: this CPU lacks {self.requested} (it has {', '.join(have)}); the "
                    f"{have[0]} kernels run",
                    RuntimeWarning,
                    stacklevel=2,
                )
        return self._isa

    def __repr__(self) -> str:
        return f"{type(self).__name__}(isa={self.requested!r})" if self.requested else f"{type(self).__name__}()"

    def __eq__(self, other: object) -> bool:
        return type(other) is type(self) and other.requested == self.requested

    def __hash__(self) -> int:
        return hash((type(self), self.requested))

    def _fused(self, x: SparseTensor, weight: torch.Tensor, volume: int) -> bool:
        """Whether the kernels cover this call; the torch backend's code runs it otherwise. A weight of the
        wrong shape for the features is refused as the torch backend refuses it."""
        feats = x.F
        functional._check(feats, weight, volume)
        input_grad = feats.requires_grad and torch.is_grad_enabled()
        return (
            feats.device.type == "cpu"
            and x.coordinates.device.type == "cpu"
            and feats.dtype == torch.float32
            and not torch.is_autocast_enabled("cpu")
            and _width_ok(weight.shape[2])
            and (_width_ok(weight.shape[1]) or not input_grad)
            and self.isa is not None
        )

    def _apply(self, x: torch.Tensor, weight: torch.Tensor, plan: PairPlan) -> torch.Tensor:
        return FusedPairConvFunction.apply(x, weight, plan, kernels().ISAS.index(self.isa))

    def submanifold_conv(self, x: SparseTensor, weight: torch.Tensor, kernel_size: int) -> SparseTensor:
        if kernel_size == 1 or not self._fused(x, weight, kernel_size**3):
            return super().submanifold_conv(x, weight, kernel_size)
        ia, ib, segs = submanifold_segments(x.coordinates, kernel_size)
        plan = PairPlan(len(x.coordinates), kernel_size**3 // 2, ia, ib, segs, False)
        return x.replace_feats(self._apply(x.F, weight, plan))

    def _kernel2(
        self, x: SparseTensor, weight: torch.Tensor, target: CoordinateSet, smap: StridedMap, pool: bool
    ) -> SparseTensor:
        """The kernel-2 stride-2 convolution over ``smap`` onto ``target``: fine -> coarse when ``pool``, else back."""
        plan = PairPlan(
            smap.num_coarse if pool else smap.num_fine,
            None,
            smap.fine_index,
            smap.coarse_index,
            strided_segments(smap),
            not pool,
        )
        return SparseTensor(self._apply(x.F, weight, plan), target)

    def strided_conv(self, x: SparseTensor, weight: torch.Tensor) -> SparseTensor:
        if not self._fused(x, weight, 8):
            return super().strided_conv(x, weight)
        return self._kernel2(x, weight, *strided_map(x.coordinates), pool=True)

    def transposed_conv(self, x: SparseTensor, weight: torch.Tensor) -> SparseTensor:
        if not self._fused(x, weight, 8):
            return super().transposed_conv(x, weight)
        return self._kernel2(x, weight, *transposed_map(x.coordinates), pool=False)


def prebuild() -> bool:
    """Build the kernels now (make's venv step) and say so; False, with the reason printed, where they cannot be."""
    try:
        kernels()
    except RuntimeError as error:
        print(f"fused CPU kernels: not built ({error}); sparse_backend=auto runs the torch backend's code")
        return False
    print("fused CPU kernels: built (or found in the cache)")
    return True
