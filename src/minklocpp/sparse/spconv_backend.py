"""spconv 2.x as an optional backend, made correct on CPU.

On CPU, spconv 2.3.8 needs three workarounds, all applied here:

1. it gives wrong, run-to-run varying results with more than one intra-op thread, so every spconv
   call, forward and backward, runs with ``torch.set_num_threads(1)`` (the previous count is
   restored afterwards);
2. its backward calls ``torch.cuda.current_stream()`` even for CPU tensors, which fails without a
   CUDA driver, so ``spconv.pytorch.ops.get_current_stream`` is replaced by ``lambda: 0`` when CUDA
   is unavailable (a process-wide patch of spconv, applied once);
3. it reads indices as row-major int32 without checking, so indices are passed as
   ``.int().contiguous()``.

On CUDA tensors spconv runs unmodified (its default algorithm, the caller's thread settings).
Weights stay in this package's ``(K, C_in, C_out)`` layout and are converted per call to spconv's
``(C_out, kx, ky, kz, C_in)``; its 1x1 submanifold fast path reads the weight buffer as a
``(C_in, C_out)`` matrix, so 1x1 weights are passed as that buffer.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from typing import Any

import torch

from minklocpp.sparse.backends import SparseBackend
from minklocpp.sparse.coordinates import CoordinateSet
from minklocpp.sparse.kernel_map import strided_map, transposed_map
from minklocpp.sparse.tensor import SparseTensor

_INSTALL_HINT = (
    "SpconvBackend needs spconv 2.x: `pip install spconv` (CPU) or a CUDA build such as "
    "`pip install spconv-cu120`, or install this package with its extra: `pip install -e .[spconv]`. "
    "The default minklocpp.sparse.TorchBackend needs nothing extra."
)


def _import_spconv() -> tuple[Any, Any, Any, Any]:
    try:
        from spconv.pytorch import ops
        from spconv.pytorch.conv import SparseConvolutionBase
        from spconv.pytorch.core import SparseConvTensor
        from spconv.pytorch.ops import ConvAlgo
    except ImportError as error:
        raise ImportError(f"{_INSTALL_HINT} ({error})") from error
    return ops, SparseConvolutionBase, SparseConvTensor, ConvAlgo


@contextlib.contextmanager
def single_thread() -> Iterator[None]:
    """Run the block with one intra-op thread, then restore the previous thread count."""
    previous = torch.get_num_threads()
    if previous != 1:
        torch.set_num_threads(1)
    try:
        yield
    finally:
        if previous != 1:
            torch.set_num_threads(previous)


class _SingleThreaded(torch.autograd.Function):
    """Runs ``fn(feats, weight)`` and its backward with one thread (spconv's correct CPU setting)."""

    @staticmethod
    def forward(ctx: Any, feats: torch.Tensor, weight: torch.Tensor, fn: Callable) -> torch.Tensor:
        need = ctx.needs_input_grad[:2]
        with single_thread(), torch.enable_grad():
            f = feats.detach().requires_grad_(need[0])
            w = weight.detach().requires_grad_(need[1])
            out = fn(f, w)
        ctx.graph = (f, w, out)
        return out.detach()

    @staticmethod
    def backward(ctx: Any, grad: torch.Tensor) -> tuple[torch.Tensor | None, torch.Tensor | None, None]:
        f, w, out = ctx.graph
        wanted = [t for t in (f, w) if t.requires_grad]
        with single_thread():
            # retain_graph: the inner graph lives exactly as long as this node (outer retain_graph works).
            found = torch.autograd.grad(out, wanted, grad.contiguous(), retain_graph=True, allow_unused=True)
        grads = iter(torch.zeros_like(t) if g is None else g for t, g in zip(wanted, found))
        return (next(grads) if f.requires_grad else None, next(grads) if w.requires_grad else None, None)


def _to_spconv_weight(weight: torch.Tensor, kernel_size: int) -> torch.Tensor:
    """(k^3, C_in, C_out) -> spconv's (C_out, k, k, k, C_in); 1x1: the (C_in, C_out) buffer."""
    _, c_in, c_out = weight.shape
    if kernel_size == 1:
        return weight[0].contiguous().view(c_out, 1, 1, 1, c_in)
    k = kernel_size
    return weight.reshape(k, k, k, c_in, c_out).permute(4, 0, 1, 2, 3).contiguous()


def _indices(coordinates: CoordinateSet, align: int, even: bool) -> tuple[torch.Tensor, list[int], list[int]]:
    """spconv int32 indices ``[b, (c - origin) / s]``, the spatial shape and ``origin``.

    ``origin`` is a multiple of ``align`` (so pooling by 2 commutes with the shift) and, with
    ``even``, every extent is even (so a kernel-2 stride-2 conv loses no voxel at the border).
    """
    s = coordinates.stride
    coords = coordinates.coords
    if len(coordinates):
        lo = coords[:, 1:].amin(0).tolist()
        hi = coords[:, 1:].amax(0).tolist()
    else:
        lo, hi = [0, 0, 0], [0, 0, 0]
    origin = [(v // align) * align for v in lo]
    shape = [(h - o) // s + 1 for h, o in zip(hi, origin)]
    if even:
        shape = [n + n % 2 for n in shape]
    shift = torch.tensor([0, *origin], dtype=coords.dtype, device=coords.device)
    scale = torch.tensor([1, s, s, s], dtype=coords.dtype, device=coords.device)
    return ((coords - shift) // scale).int().contiguous(), shape, origin


def _match(pooled: torch.Tensor, origin: list[int], coarse: CoordinateSet) -> tuple[torch.Tensor, torch.Tensor]:
    """Row maps between spconv's pooled indices (N_c, 4) int32 and our sorted coarse set.

    Returns ``order`` (ours[j] = theirs[order[j]]) and ``position`` (theirs[i] = ours[position[i]]).
    """
    out = pooled.long()
    shift = torch.tensor([0, *origin], dtype=out.dtype, device=out.device)
    scale = torch.tensor([1, *[coarse.stride] * 3], dtype=out.dtype, device=out.device)
    keys, codec = coarse.keys(0)
    theirs = codec.encode(out * scale + shift)
    position = torch.searchsorted(keys, theirs).clamp(max=max(len(keys) - 1, 0))
    if theirs.shape[0] != keys.shape[0] or not bool((keys[position] == theirs).all()):
        raise RuntimeError("spconv pooled a different voxel set than floor(c / 2s) * 2s")
    order = torch.empty_like(position)
    order[position] = torch.arange(position.shape[0], device=position.device)
    return order, position


class SpconvBackend(SparseBackend):
    """spconv 2.x convolutions behind the same interface as ``TorchBackend``.

    Kernel-map data (spconv's ``indice_dict``) is cached on the coordinate sets like the torch
    backend's maps, so layers that share coordinates share spconv's indice pairs. Output
    coordinates are this package's sorted sets (spconv's pooled voxels are reordered once).
    Raises ImportError, saying how to install it, when spconv is missing.
    """

    def __init__(self) -> None:
        self._ops, self._conv_base, self._tensor_cls, self._algo = _import_spconv()
        if not torch.cuda.is_available() and not getattr(self._ops, "_minklocpp_cpu_patch", False):
            self._ops.get_current_stream = lambda: 0
            self._ops._minklocpp_cpu_patch = True

    def __getstate__(self) -> dict:
        return {}

    def __setstate__(self, state: dict) -> None:
        self.__init__()

    def _layer(self, c_in: int, c_out: int, kernel_size: int, device: torch.device, **kwargs: Any) -> Any:
        algo = None if device.type == "cuda" else self._algo.Native
        stride = kwargs.pop("stride", 1)
        return self._conv_base(3, c_in, c_out, kernel_size, stride=stride, bias=False, algo=algo, **kwargs)

    def _run(self, x: torch.Tensor, weight: torch.Tensor, fn: Callable) -> torch.Tensor:
        if x.device.type == "cuda":
            return fn(x, weight)
        return _SingleThreaded.apply(x, weight, fn)

    @staticmethod
    def _dict(coordinates: CoordinateSet) -> dict:
        return coordinates.cache.setdefault("spconv.indice_dict", {})

    def submanifold_conv(self, x: SparseTensor, weight: torch.Tensor, kernel_size: int) -> SparseTensor:
        cs = x.coordinates
        if "spconv.subm_indices" not in cs.cache:
            cs.cache["spconv.subm_indices"] = _indices(cs, align=1, even=False)
        indices, shape, _ = cs.cache["spconv.subm_indices"]
        layer = self._layer(
            weight.shape[1], weight.shape[2], kernel_size, x.device, subm=True, indice_key=f"subm{kernel_size}"
        )
        indice_dict = self._dict(cs)

        def call(f: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
            inp = self._tensor_cls(f, indices, shape, max(cs.batch_size, 1), indice_dict=indice_dict)
            out = layer._conv_forward(True, inp, _to_spconv_weight(w, kernel_size), None)
            indice_dict.update(out.indice_dict)
            return out.features

        return x.replace_feats(self._run(x.F, weight, call))

    def strided_conv(self, x: SparseTensor, weight: torch.Tensor) -> SparseTensor:
        cs = x.coordinates
        coarse, _ = strided_map(cs)
        s = cs.stride
        if "spconv.down_indices" not in cs.cache:
            cs.cache["spconv.down_indices"] = _indices(cs, align=2 * s, even=True)
        indices, shape, origin = cs.cache["spconv.down_indices"]
        indice_dict = self._dict(cs)
        # spconv only reuses submanifold pairs; a second pooling of the same set recomputes its own.
        first = "down" not in indice_dict
        layer = self._layer(
            weight.shape[1], weight.shape[2], 2, x.device, stride=2, indice_key="down" if first else None
        )
        pooled: dict[str, torch.Tensor] = {}

        def call(f: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
            inp = self._tensor_cls(f, indices, shape, max(cs.batch_size, 1), indice_dict=indice_dict)
            out = layer._conv_forward(True, inp, _to_spconv_weight(w, 2), None)
            indice_dict.update(out.indice_dict)
            pooled["indices"] = out.indices
            return out.features

        feats = self._run(x.F, weight, call)
        order, position = _match(pooled["indices"], origin, coarse)
        if first:
            coarse.cache["spconv.position"] = position
        return SparseTensor(feats.index_select(0, order), coarse)

    def transposed_conv(self, x: SparseTensor, weight: torch.Tensor) -> SparseTensor:
        fine, _ = transposed_map(x.coordinates)
        if "spconv.position" not in x.coordinates.cache:
            raise ValueError("SpconvBackend.transposed_conv needs a tensor pooled by SpconvBackend.strided_conv")
        data = self._dict(fine)["down"]
        position = x.coordinates.cache["spconv.position"]
        layer = self._layer(weight.shape[1], weight.shape[2], 2, x.device, indice_key="down", inverse=True)
        indice_dict = self._dict(fine)

        def call(f: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
            inp = self._tensor_cls(
                f, data.out_indices, data.out_spatial_shape, max(fine.batch_size, 1), indice_dict=indice_dict
            )
            return layer._conv_forward(True, inp, _to_spconv_weight(w, 2), None).features

        feats = self._run(x.F.index_select(0, position), weight, call)
        return SparseTensor(feats, fine)
