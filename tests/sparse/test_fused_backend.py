"""FusedCpuBackend: its kernels against index-add references (repeated output rows, tails of every block size),
and its convolutions, forward and backward, equal to the torch backend's; the calls it does not cover run the
torch backend's code. The variants, threads and the fallbacks: test_fused_threads.py.

Skipped with the reason when the kernels cannot be built here (no AVX2 / AVX-512 CPU or no C++ compiler)."""

from __future__ import annotations

import pytest
import torch
from sparse_helpers import random_voxels

from minklocpp.models.cloud import MinkFPN
from minklocpp.sparse import (
    SparseTensor,
    StridedConv3d,
    SubmanifoldConv3d,
    TorchBackend,
    TransposedConv3d,
    fused_backend,
    segment_mean,
)
from minklocpp.sparse.fused_backend import FusedCpuBackend


@pytest.fixture(scope="module")
def ops():
    try:
        return fused_backend.kernels()
    except RuntimeError as error:
        pytest.skip(str(error))


# pair counts around every block size the kernels use (6, 8, 12 pairs at a time) and their tails
@pytest.mark.parametrize("pairs", [0, 1, 5, 13, 97])
# widths above 64 run in column blocks of 64 and a narrower last block (80, 96, 112, 144)
@pytest.mark.parametrize(
    "c_in,c_out", [(1, 32), (7, 16), (32, 48), (64, 64), (40, 80), (24, 96), (16, 112), (128, 144)]
)
def test_kernels_equal_index_add_references(ops, pairs: int, c_in: int, c_out: int) -> None:
    gen = torch.Generator().manual_seed(pairs * 1000 + c_out)
    x, w = torch.randn(50, c_in, generator=gen), torch.randn(c_in, c_out, generator=gen)
    rows_in = torch.randint(0, 50, (pairs,), generator=gen)
    rows_out = torch.randint(0, 9, (pairs,), generator=gen)  # 9 output rows: many repeats within one block
    y0 = torch.randn(9, c_out, generator=gen)
    y = y0.clone()
    ops.gather_gemm_scatter(x, w, rows_in, rows_out, y)
    expected = y0.index_add(0, rows_out, x[rows_in] @ w)
    torch.testing.assert_close(y, expected, rtol=1e-5, atol=1e-4)

    b = torch.randn(9, c_out, generator=gen)
    acc0 = torch.randn(c_in, c_out, generator=gen)
    acc = acc0.clone()
    ops.gather_outer_add(x, b, rows_in, rows_out, acc)
    torch.testing.assert_close(acc, acc0 + x[rows_in].t() @ b[rows_out], rtol=1e-5, atol=1e-4)


def test_kernels_refuse_rows_that_are_not_whole_registers(ops) -> None:
    x, w, i = torch.randn(4, 8), torch.randn(8, 24), torch.zeros(2, dtype=torch.int64)
    with pytest.raises(RuntimeError, match="multiple of 16, got 24"):
        ops.gather_gemm_scatter(x, w, i, i, torch.zeros(4, 24))
    with pytest.raises(RuntimeError, match="float32"):
        ops.gather_gemm_scatter(x.double(), w.double(), i, i, torch.zeros(4, 24, dtype=torch.float64))
    with pytest.raises(RuntimeError, match="multiple of 16, got 24"):
        ops.gather_outer_add(x, torch.randn(4, 24), i, i, torch.zeros(8, 24))
    with pytest.raises(RuntimeError, match="shapes"):
        ops.gather_outer_add(x, torch.randn(4, 32), i, i, torch.zeros(7, 32))
    with pytest.raises(RuntimeError, match="one length"):
        ops.gather_gemm_scatter(x, torch.randn(8, 32), i, i[:1], torch.zeros(4, 32))


def test_a_weight_of_the_wrong_shape_is_refused_as_the_torch_backend_refuses_it(ops) -> None:
    coords, feats = random_voxels(1, 8, 0.3, seed=1, channels=16, dtype=torch.float32)
    x = SparseTensor.from_batch(coords, feats)
    for backend in (TorchBackend(), FusedCpuBackend()):
        with pytest.raises(ValueError, match=r"weight must be \(27, 16, C_out\)"):
            backend.submanifold_conv(x, torch.randn(125, 16, 16), 3)


def _layers(backend, widths: tuple[int, ...]) -> list[torch.nn.Module]:
    a, b, c = widths
    return [
        SubmanifoldConv3d(1, a, 5, backend),
        SubmanifoldConv3d(a, b, 3, backend),
        StridedConv3d(b, b, backend),
        SubmanifoldConv3d(b, c, 3, backend),
        StridedConv3d(c, c, backend),
        SubmanifoldConv3d(c, c, 3, backend),
        TransposedConv3d(c, b, backend),
        SubmanifoldConv3d(b, b, 1, backend),
        TransposedConv3d(b, a, backend),
    ]


def _run(backend, widths: tuple[int, ...], input_grad: bool, seed: int = 0):
    coords, _ = random_voxels(2, 12, 0.3, seed)
    feats = torch.randn(coords.shape[0], 1, generator=torch.Generator().manual_seed(seed))
    torch.manual_seed(seed)
    layers = _layers(backend, widths)
    leaf = feats.clone().requires_grad_(input_grad)
    y = SparseTensor.from_batch(coords, leaf)
    for layer in layers:
        y = layer(y)
    (y.F * torch.linspace(-1, 1, y.F.numel()).view_as(y.F)).sum().backward()
    return y.F.detach(), leaf.grad, [layer.weight.grad for layer in layers]


@pytest.mark.parametrize(
    "widths,input_grad,fused", [((32, 64, 128), False, 8), ((16, 48, 80), True, 7), ((16, 24, 32), False, 3)]
)
def test_convolutions_equal_the_torch_backend(
    ops, monkeypatch: pytest.MonkeyPatch, widths: tuple[int, ...], input_grad: bool, fused: int
) -> None:
    """``fused`` of the 8 k > 1 layers run the kernels. With an input gradient, conv0 (1 input channel) runs the
    torch backend's code; with widths (16, 24, 32) so do the layers that write or receive 24-wide rows."""
    calls = []
    apply = fused_backend.FusedPairConvFunction.apply
    monkeypatch.setattr(fused_backend.FusedPairConvFunction, "apply", lambda *a: calls.append(1) or apply(*a))
    y0, gx0, gw0 = _run(TorchBackend(), widths, input_grad)
    y1, gx1, gw1 = _run(FusedCpuBackend(), widths, input_grad)
    assert len(calls) == fused
    torch.testing.assert_close(y1, y0, rtol=1e-5, atol=1e-5)
    if input_grad:
        torch.testing.assert_close(gx1, gx0, rtol=1e-5, atol=1e-5)
    for a, b in zip(gw1, gw0):
        torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-5 * float(b.abs().max()))


def test_minkfpn_descriptor_and_gradients_equal_the_torch_backend(ops, monkeypatch: pytest.MonkeyPatch) -> None:
    calls = []
    apply = fused_backend.FusedPairConvFunction.apply
    monkeypatch.setattr(fused_backend.FusedPairConvFunction, "apply", lambda *a: calls.append(1) or apply(*a))
    coords, _ = random_voxels(3, 24, 0.08, seed=5)
    feats = torch.ones(coords.shape[0], 1)
    grads, descriptors = [], []
    for backend in (TorchBackend(), FusedCpuBackend()):
        torch.manual_seed(0)
        model = MinkFPN(out_channels=64, backend=backend)
        y = model(SparseTensor.from_batch(coords, feats))
        d = segment_mean(y.F, y.batch_index, y.batch_size)
        d.pow(2).sum().backward()
        descriptors.append(d.detach())
        grads.append({n: p.grad for n, p in model.named_parameters() if n.endswith("weight") and p.dim() == 3})
    assert len(calls) == 11  # conv0, 3 strided, 2 per block at 3 strides, 1 transposed: every k > 1 convolution
    torch.testing.assert_close(descriptors[1], descriptors[0], rtol=1e-5, atol=1e-6)
    for name, g in grads[0].items():  # batch norm makes float32 weight gradients ill-conditioned: 1e-3 relative
        assert float((grads[1][name] - g).abs().max()) <= 1e-3 * float(g.abs().max()), name


def test_autocast_runs_the_torch_backends_code(ops) -> None:
    coords, feats = random_voxels(1, 10, 0.3, seed=2, channels=16, dtype=torch.float32)
    torch.manual_seed(0)
    conv = SubmanifoldConv3d(16, 32, 3, FusedCpuBackend())
    x = SparseTensor.from_batch(coords, feats)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        fused = conv(x).F
        conv.backend = TorchBackend()
        plain = conv(x).F
    assert torch.equal(fused, plain)
