"""Sparse convolutions as custom autograd functions (gather -> matmul -> in-place scatter).

Weights are ``(K, C_in, C_out)`` with the offset order of ``minklocpp.sparse.kernel_map``. The
functions save only their input features and weight; backward recomputes the per-offset gathers
instead of keeping one gathered tensor per offset alive, and skips gradients nobody asked for.

Mixed precision: under ``torch.autocast`` the public functions cast features and weight to the autocast
dtype (bf16 / fp16) for the matrix products and accumulate every output row in float32 (the output is
float32, as a cuDNN convolution accumulates in fp32), so a sum over up to k^3 neighbours never rounds
to 8 mantissa bits; backward does the same. Index arithmetic (keys, maps) is int64 throughout.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import torch

from minklocpp.sparse.kernel_map import StridedMap, SubmanifoldMap


def _check(feats: torch.Tensor, weight: torch.Tensor, volume: int) -> None:
    if weight.dim() != 3 or weight.shape[0] != volume or weight.shape[1] != feats.shape[1]:
        raise ValueError(
            f"weight must be ({volume}, {feats.shape[1]}, C_out) for these features, got {tuple(weight.shape)}"
        )
    if weight.dtype != feats.dtype:
        raise TypeError(f"features are {feats.dtype} but the weight is {weight.dtype}")


def _acc(t: torch.Tensor) -> torch.Tensor:
    """Accumulation dtype: float32 for half / bfloat16 products, the products' own dtype otherwise."""
    return t.float() if t.dtype in (torch.float16, torch.bfloat16) else t


# Rows per gather -> product -> scatter step. Every group of pairs is cut into pieces of at most this many
# rows, gathered into and multiplied into two work buffers allocated once per call, instead of fresh
# tensors of a whole group's rows (megabytes at batch 32: cache misses and page faults). Measured on
# MinkFPN's k3 convolutions, fwd+bwd at batch 32 x 4096 points, 1 thread: 0.84-0.97x the time of whole
# groups, pieces of 1024 to 8192 rows alike; no difference at batch 8, where groups are short.
CHUNK_ROWS = 2048


def _chunks(groups: tuple[tuple[int, ...], ...]) -> Iterator[tuple[tuple[int, ...], int, int]]:
    """``(group, a, b)``: the rows ``[start, end)`` of every group (its last two fields) in pieces of at
    most ``CHUNK_ROWS``, in order."""
    for group in groups:
        start, end = group[-2], group[-1]
        for a in range(start, end, CHUNK_ROWS):
            yield group, a, min(a + CHUNK_ROWS, end)


def _scratch(like: torch.Tensor, groups: tuple[tuple[int, ...], ...], cols: int) -> torch.Tensor:
    """One work buffer of ``like``'s dtype for the pieces of ``groups`` (``[:n]`` of it is contiguous)."""
    rows = min(max((g[-1] - g[-2] for g in groups), default=0), CHUNK_ROWS)
    return like.new_empty(rows, cols)


def _weight_grad(like: torch.Tensor) -> torch.Tensor:
    """A zero weight gradient in the accumulation dtype (the pieces of a group are summed there)."""
    return torch.zeros(like.shape, dtype=_acc(like[:0]).dtype, device=like.device)


def _add_product(acc: torch.Tensor, a: torch.Tensor, b: torch.Tensor) -> None:
    """``acc += a @ b``; with reduced-precision ``a``, ``b`` the product is in their dtype, the sum in ``acc``'s."""
    if acc.dtype == a.dtype:
        acc.addmm_(a, b)
    else:
        acc.add_(torch.mm(a, b))


def _submanifold_forward(x: torch.Tensor, w: torch.Tensor, kmap: SubmanifoldMap) -> torch.Tensor:
    """y_i = sum_d x_{i+d} W_d over existing neighbours; (N, C_in) -> (N, C_out)."""
    y = _acc(torch.mm(x, w[kmap.kernel_volume // 2]))
    gathered, product = _scratch(x, kmap.groups, x.shape[1]), _scratch(x, kmap.groups, w.shape[2])
    for (o, o_neg, _, _), a, b in _chunks(kmap.groups):
        n = b - a
        out_i = kmap.out_index[a:b]
        in_i = kmap.in_index[a:b]
        rows = torch.mm(torch.index_select(x, 0, in_i, out=gathered[:n]), w[o], out=product[:n])
        y.index_add_(0, out_i, _acc(rows))
        rows = torch.mm(torch.index_select(x, 0, out_i, out=gathered[:n]), w[o_neg], out=product[:n])
        y.index_add_(0, in_i, _acc(rows))
    return y


class SubmanifoldConvFunction(torch.autograd.Function):
    """Submanifold convolution: output voxels = input voxels; (N, C_in), (K, C_in, C_out) -> (N, C_out)."""

    @staticmethod
    def forward(ctx: Any, feats: torch.Tensor, weight: torch.Tensor, kmap: SubmanifoldMap) -> torch.Tensor:
        _check(feats, weight, kmap.kernel_volume)
        feats = feats.contiguous()
        ctx.save_for_backward(feats, weight)
        ctx.kmap = kmap
        return _submanifold_forward(feats, weight, kmap)

    @staticmethod
    def backward(ctx: Any, grad: torch.Tensor) -> tuple[torch.Tensor | None, torch.Tensor | None, None]:
        x, w = ctx.saved_tensors
        kmap: SubmanifoldMap = ctx.kmap
        need_x, need_w = ctx.needs_input_grad[:2]
        grad = grad.contiguous().to(x.dtype)
        c = kmap.kernel_volume // 2
        gx = _acc(torch.mm(grad, w[c].t())) if need_x else None
        gw = None
        if need_w:
            gw = _weight_grad(w)
            _add_product(gw[c], x.t(), grad)
        groups = kmap.groups
        g_out_buf, g_in_buf = _scratch(grad, groups, grad.shape[1]), _scratch(grad, groups, grad.shape[1])
        x_buf = _scratch(x, groups, x.shape[1]) if need_w else None
        product = _scratch(x, groups, x.shape[1]) if need_x else None
        for (o, o_neg, _, _), a, b in _chunks(groups):
            n = b - a
            out_i = kmap.out_index[a:b]
            in_i = kmap.in_index[a:b]
            g_out = torch.index_select(grad, 0, out_i, out=g_out_buf[:n])
            g_in = torch.index_select(grad, 0, in_i, out=g_in_buf[:n])
            if gx is not None:
                gx.index_add_(0, in_i, _acc(torch.mm(g_out, w[o].t(), out=product[:n])))
                gx.index_add_(0, out_i, _acc(torch.mm(g_in, w[o_neg].t(), out=product[:n])))
            if gw is not None:
                _add_product(gw[o], torch.index_select(x, 0, in_i, out=x_buf[:n]).t(), g_out)
                _add_product(gw[o_neg], torch.index_select(x, 0, out_i, out=x_buf[:n]).t(), g_in)
        return gx, None if gw is None else gw.to(w.dtype), None


def _pool(x: torch.Tensor, w: torch.Tensor, smap: StridedMap) -> torch.Tensor:
    """Fine -> coarse: y_o = sum_q x_{o + q s} W_q; (N_f, C_in) -> (N_c, C_out)."""
    y = _acc(x.new_zeros(smap.num_coarse, w.shape[2]))
    gathered, product = _scratch(x, smap.groups, x.shape[1]), _scratch(x, smap.groups, w.shape[2])
    for (q, _, _), a, b in _chunks(smap.groups):
        n = b - a
        rows = torch.mm(torch.index_select(x, 0, smap.fine_index[a:b], out=gathered[:n]), w[q], out=product[:n])
        y.index_add_(0, smap.coarse_index[a:b], _acc(rows))
    return y


def _unpool(x: torch.Tensor, w: torch.Tensor, smap: StridedMap) -> torch.Tensor:
    """Coarse -> fine: y_f = x_{parent(f)} W_{q(f)}; (N_c, C_in) -> (N_f, C_out)."""
    y = _acc(x.new_empty(smap.num_fine, w.shape[2]))
    gathered, product = _scratch(x, smap.groups, x.shape[1]), _scratch(x, smap.groups, w.shape[2])
    for (q, _, _), a, b in _chunks(smap.groups):
        n = b - a
        rows = torch.mm(torch.index_select(x, 0, smap.coarse_index[a:b], out=gathered[:n]), w[q], out=product[:n])
        y.index_copy_(0, smap.fine_index[a:b], _acc(rows))
    return y


def _strided_weight_grad(
    fine: torch.Tensor, coarse: torch.Tensor, like: torch.Tensor, smap: StridedMap, fine_first: bool
) -> torch.Tensor:
    """Per offset q: fine[f]^T coarse[parent(f)] (or its transpose order), stacked like ``like``."""
    gw = _weight_grad(like)
    fine_buf, coarse_buf = _scratch(fine, smap.groups, fine.shape[1]), _scratch(coarse, smap.groups, coarse.shape[1])
    for (q, _, _), a, b in _chunks(smap.groups):
        n = b - a
        f = torch.index_select(fine, 0, smap.fine_index[a:b], out=fine_buf[:n])
        c = torch.index_select(coarse, 0, smap.coarse_index[a:b], out=coarse_buf[:n])
        if fine_first:
            _add_product(gw[q], f.t(), c)
        else:
            _add_product(gw[q], c.t(), f)
    return gw.to(like.dtype)


class StridedConvFunction(torch.autograd.Function):
    """Kernel-2 stride-2 convolution; (N_f, C_in), (8, C_in, C_out) -> (N_c, C_out)."""

    @staticmethod
    def forward(ctx: Any, feats: torch.Tensor, weight: torch.Tensor, smap: StridedMap) -> torch.Tensor:
        _check(feats, weight, 8)
        feats = feats.contiguous()
        ctx.save_for_backward(feats, weight)
        ctx.smap = smap
        return _pool(feats, weight, smap)

    @staticmethod
    def backward(ctx: Any, grad: torch.Tensor) -> tuple[torch.Tensor | None, torch.Tensor | None, None]:
        x, w = ctx.saved_tensors
        grad = grad.contiguous().to(x.dtype)
        gx = _unpool(grad, w.transpose(1, 2), ctx.smap) if ctx.needs_input_grad[0] else None
        gw = _strided_weight_grad(x, grad, w, ctx.smap, fine_first=True) if ctx.needs_input_grad[1] else None
        return gx, gw, None


class TransposedConvFunction(torch.autograd.Function):
    """Kernel-2 stride-2 transposed convolution onto the fine set; (N_c, C_in) -> (N_f, C_out)."""

    @staticmethod
    def forward(ctx: Any, feats: torch.Tensor, weight: torch.Tensor, smap: StridedMap) -> torch.Tensor:
        _check(feats, weight, 8)
        feats = feats.contiguous()
        ctx.save_for_backward(feats, weight)
        ctx.smap = smap
        return _unpool(feats, weight, smap)

    @staticmethod
    def backward(ctx: Any, grad: torch.Tensor) -> tuple[torch.Tensor | None, torch.Tensor | None, None]:
        x, w = ctx.saved_tensors
        grad = grad.contiguous().to(x.dtype)
        gx = _pool(grad, w.transpose(1, 2), ctx.smap) if ctx.needs_input_grad[0] else None
        gw = _strided_weight_grad(grad, x, w, ctx.smap, fine_first=False) if ctx.needs_input_grad[1] else None
        return gx, gw, None


def _autocast(feats: torch.Tensor, weight: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Both cast to the autocast dtype of their device when autocast is on there (see the module docstring)."""
    device = feats.device.type
    if torch.is_autocast_enabled(device) and feats.dtype.is_floating_point:
        dtype = torch.get_autocast_dtype(device)
        return feats.to(dtype), weight.to(dtype)
    return feats, weight


def submanifold_conv(feats: torch.Tensor, weight: torch.Tensor, kmap: SubmanifoldMap) -> torch.Tensor:
    """(N, C_in) features, (k^3, C_in, C_out) weight -> (N, C_out) on the same voxels."""
    feats, weight = _autocast(feats, weight)
    if kmap.kernel_size == 1:
        _check(feats, weight, 1)
        return _acc(torch.mm(feats, weight[0]))
    return SubmanifoldConvFunction.apply(feats, weight, kmap)


def strided_conv(feats: torch.Tensor, weight: torch.Tensor, smap: StridedMap) -> torch.Tensor:
    """(N_f, C_in) fine features, (8, C_in, C_out) weight -> (N_c, C_out) coarse features."""
    return StridedConvFunction.apply(*_autocast(feats, weight), smap)


def transposed_conv(feats: torch.Tensor, weight: torch.Tensor, smap: StridedMap) -> torch.Tensor:
    """(N_c, C_in) coarse features, (8, C_in, C_out) weight -> (N_f, C_out) fine features."""
    return TransposedConvFunction.apply(*_autocast(feats, weight), smap)
