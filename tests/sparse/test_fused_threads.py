"""The fused kernels' variants (AVX-512, AVX2 + FMA) and threads: every variant against index-add references and
the torch backend, forward and backward, at 1 and 2 threads, with repeated output rows and every block tail; the
same bits at any thread count (forward, input gradient) or at a fixed one (weight gradient); a forced variant the
CPU lacks; a CPU without the instructions or a compiler (simulated).

Variants this CPU lacks are skipped with the reason, and everything is where the kernels cannot be built."""

from __future__ import annotations

import pytest
import torch
from sparse_helpers import random_voxels

from minklocpp.sparse import (
    SparseTensor,
    StridedConv3d,
    SubmanifoldConv3d,
    TorchBackend,
    TransposedConv3d,
    fused_backend,
)
from minklocpp.sparse.fused_backend import FusedCpuBackend


@pytest.fixture(scope="module")
def ops():
    try:
        return fused_backend.kernels()
    except RuntimeError as error:
        pytest.skip(str(error))


@pytest.fixture(params=["avx512", "avx2"])
def isa(request: pytest.FixtureRequest, ops) -> str:
    if request.param not in fused_backend.cpu_isas():
        pytest.skip(f"this CPU lacks {request.param}")
    return request.param


def _code(ops, isa: str) -> int:
    return ops.ISAS.index(isa)


# pair counts around the register blocks (3, 4, 6, 8, 12 pairs at a time) and their tails; the last ones are
# split over 2 threads (more than MIN_WORK_PER_THREAD multiply-adds per thread), so each piece has its own tail
PAIRS = [0, 1, 5, 13, 97, 1001, 4099]
WIDTHS = [(1, 32), (7, 16), (32, 48), (64, 64), (40, 80), (24, 96), (16, 112), (128, 144)]
CASES = [(1, p) for p in PAIRS] + [(2, p) for p in PAIRS if p > 1000]


@pytest.mark.parametrize("threads,pairs", CASES)
@pytest.mark.parametrize("c_in,c_out", WIDTHS)
def test_each_variant_equals_the_index_add_references(
    ops, isa: str, threads: int, pairs: int, c_in: int, c_out: int
) -> None:
    torch.set_num_threads(threads)
    gen = torch.Generator().manual_seed(pairs * 1000 + c_out)
    x, w = torch.randn(300, c_in, generator=gen), torch.randn(c_in, c_out, generator=gen)
    rows_in = torch.randint(0, 300, (pairs,), generator=gen)
    rows_out = torch.randint(0, 40, (pairs,), generator=gen)  # 40 output rows: many repeats within one block
    for out in (rows_out, rows_out.sort().values):  # bucketed by thread range, and split by binary search
        y0 = torch.randn(40, c_out, generator=gen)
        y = y0.clone()
        ops.gather_gemm_scatter(x, w, rows_in, out, y, _code(ops, isa))
        torch.testing.assert_close(y, y0.index_add(0, out, x[rows_in] @ w), rtol=1e-5, atol=1e-4)

    b = torch.randn(40, c_out, generator=gen)
    acc0 = torch.randn(c_in, c_out, generator=gen)
    acc = acc0.clone()
    ops.gather_outer_add(x, b, rows_in, rows_out, acc, _code(ops, isa))
    expected = acc0 + x[rows_in].double().t() @ b[rows_out].double()
    torch.testing.assert_close(acc.double(), expected, rtol=1e-5, atol=1e-5 * max(pairs, 1) ** 0.5 * 10)


def _segments(gen: torch.Generator, pairs: int, k: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Index arrays (into 200 rows each side) and a table of segments, some swapped, some sharing an offset."""
    ia = torch.randint(0, 200, (pairs,), generator=gen)
    ib = torch.randint(0, 200, (pairs,), generator=gen)
    cuts = sorted(torch.randint(0, pairs + 1, (5,), generator=gen).tolist())
    bounds = [0] + cuts + [pairs]
    offsets = torch.randint(0, k, (len(bounds) - 1,), generator=gen).tolist()
    rows = [[o, a, b, i % 2] for i, (o, a, b) in enumerate(zip(offsets, bounds, bounds[1:]))]
    rows.append([0, 0, pairs, 0])  # offset 0 again, over every pair: several threads write acc[0]
    return ia, ib, torch.tensor(rows, dtype=torch.int64)


def _reference(x: torch.Tensor, w: torch.Tensor, ia, ib, segs, y0: torch.Tensor, flip: bool) -> torch.Tensor:
    y = y0.double().clone()
    for k, a, b, swap in segs.tolist():
        rows_in, rows_out = (ib[a:b], ia[a:b]) if bool(swap) != flip else (ia[a:b], ib[a:b])
        y.index_add_(0, rows_out, x[rows_in].double() @ w[k].double())
    return y


@pytest.mark.parametrize("threads", [1, 2])
@pytest.mark.parametrize("flip", [False, True])
def test_segment_tables_equal_the_references(ops, isa: str, threads: int, flip: bool) -> None:
    torch.set_num_threads(threads)
    gen = torch.Generator().manual_seed(7)
    ia, ib, segs = _segments(gen, 3000, 4)
    x, w = torch.randn(200, 48, generator=gen), torch.randn(4, 48, 64, generator=gen)
    y0 = torch.randn(200, 64, generator=gen)
    y = y0.clone()
    ops.conv_gemm(x, w, ia, ib, segs, y, flip, _code(ops, isa))
    torch.testing.assert_close(y.double(), _reference(x, w, ia, ib, segs, y0, flip), rtol=1e-5, atol=1e-4)

    b = torch.randn(200, 64, generator=gen)
    acc0 = torch.randn(4, 48, 64, generator=gen)
    acc = acc0.clone()
    ops.conv_outer(x, b, ia, ib, segs, acc, flip, _code(ops, isa))
    expected = acc0.double().clone()
    for k, a, e, swap in segs.tolist():
        rows_a, rows_b = (ib[a:e], ia[a:e]) if bool(swap) != flip else (ia[a:e], ib[a:e])
        expected[k] += x[rows_a].double().t() @ b[rows_b].double()
    torch.testing.assert_close(acc.double(), expected, rtol=1e-5, atol=2e-3)


def test_segment_tables_are_checked(ops) -> None:
    x, w, i = torch.randn(4, 8), torch.randn(2, 8, 16), torch.zeros(3, dtype=torch.int64)
    with pytest.raises(RuntimeError, match=r"segment 0: offset 2 outside \[0, 2\)"):
        ops.conv_gemm(x, w, i, i, torch.tensor([[2, 0, 3, 0]]), torch.zeros(4, 16))
    with pytest.raises(RuntimeError, match=r"segment 0: pairs \[1, 4\) outside \[0, 3\)"):
        ops.conv_outer(x, torch.randn(4, 16), i, i, torch.tensor([[0, 1, 4, 0]]), torch.zeros(2, 8, 16))
    with pytest.raises(RuntimeError, match=r"\(S, 4\) int64"):
        ops.conv_gemm(x, w, i, i, torch.tensor([[0, 0, 3]]), torch.zeros(4, 16))
    with pytest.raises(RuntimeError, match="isa must be -1"):
        ops.conv_gemm(x, w, i, i, torch.tensor([[0, 0, 3, 0]]), torch.zeros(4, 16), False, 5)


def test_the_kernels_run_on_torchs_thread_count(ops) -> None:
    for threads in (1, 2):
        torch.set_num_threads(threads)
        assert ops.parallel_threads() == threads


def test_outputs_have_the_same_bits_at_any_thread_count_and_weight_gradients_at_a_fixed_one(ops, isa: str) -> None:
    gen = torch.Generator().manual_seed(3)
    ia, ib, segs = _segments(gen, 20000, 4)
    x, b = torch.randn(200, 64, generator=gen), torch.randn(200, 64, generator=gen)
    w = torch.randn(4, 64, 64, generator=gen)
    ys, accs = {}, {}
    for threads in (1, 2, 2):
        torch.set_num_threads(threads)
        y, acc = torch.zeros(200, 64), torch.zeros(4, 64, 64)
        ops.conv_gemm(x, w, ia, ib, segs, y, False, _code(ops, isa))
        ops.conv_outer(x, b, ia, ib, segs, acc, False, _code(ops, isa))
        if threads in accs:
            assert torch.equal(acc, accs[threads]), "the weight gradient changed between two runs at 2 threads"
        ys.setdefault(threads, y)
        accs[threads] = acc
    assert torch.equal(ys[1], ys[2])
    scale = float(accs[1].abs().max())  # float32 summation order only
    torch.testing.assert_close(accs[2], accs[1], rtol=1e-5, atol=1e-5 * scale)
    assert not torch.equal(accs[2], accs[1]), "2 threads split the weight gradient's sums (else this tests nothing)"


def _run(backend, widths: tuple[int, int, int], seed: int = 0):
    """Forward and backward of every convolution kind; (output, input gradient, weight gradients)."""
    coords, _ = random_voxels(2, 14, 0.35, seed)
    gen = torch.Generator().manual_seed(seed)
    feats = torch.randn(coords.shape[0], widths[0], generator=gen)
    a, b, c = widths
    torch.manual_seed(seed)
    layers = [
        SubmanifoldConv3d(a, b, 3, backend),
        StridedConv3d(b, c, backend),
        SubmanifoldConv3d(c, c, 3, backend),
        TransposedConv3d(c, b, backend),
        SubmanifoldConv3d(b, a, 5, backend),
    ]
    leaf = feats.clone().requires_grad_(True)
    y = SparseTensor.from_batch(coords, leaf)
    for layer in layers:
        y = layer(y)
    (y.F * torch.linspace(-1, 1, y.F.numel()).view_as(y.F)).sum().backward()
    return y.F.detach(), leaf.grad, [layer.weight.grad for layer in layers]


@pytest.mark.parametrize("threads", [1, 2])
def test_convolutions_of_each_variant_equal_the_torch_backend(
    ops, isa: str, threads: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    torch.set_num_threads(threads)
    calls = []
    apply = fused_backend.FusedPairConvFunction.apply
    monkeypatch.setattr(fused_backend.FusedPairConvFunction, "apply", lambda *a: calls.append(a[-1]) or apply(*a))
    y0, gx0, gw0 = _run(TorchBackend(), (16, 32, 48))
    backend = FusedCpuBackend(isa=isa)
    y1, gx1, gw1 = _run(backend, (16, 32, 48))
    assert backend.isa == isa and calls == [_code(ops, isa)] * 5
    torch.testing.assert_close(y1, y0, rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(gx1, gx0, rtol=1e-5, atol=1e-5)
    for got, want in zip(gw1, gw0):
        torch.testing.assert_close(got, want, rtol=1e-5, atol=1e-5 * float(want.abs().max()))


def test_the_environment_forces_a_variant_and_the_argument_wins(ops, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(fused_backend.ISA_ENV, "avx2")
    assert FusedCpuBackend().requested == "avx2"
    assert FusedCpuBackend(isa="avx512").requested == "avx512"
    assert FusedCpuBackend(isa="auto").requested == "avx2"
    monkeypatch.setenv(fused_backend.ISA_ENV, "sse")
    with pytest.raises(ValueError, match=r"MINKLOCPP_FUSED_ISA='sse': the fused kernels' variants are avx512 \| avx2"):
        FusedCpuBackend()
    with pytest.raises(ValueError, match=r"sparse_backend.isa='neon'"):
        FusedCpuBackend(isa="neon")


def test_a_variant_the_cpu_lacks_warns_and_runs_the_best_it_has(ops, monkeypatch: pytest.MonkeyPatch) -> None:
    if "avx2" not in fused_backend.cpu_isas():
        pytest.skip("this CPU lacks avx2")
    monkeypatch.setattr(fused_backend, "_supported", lambda module: ("avx2",))  # an AVX2-only desktop CPU
    backend = FusedCpuBackend(isa="avx512")
    with pytest.warns(RuntimeWarning, match=r"this CPU lacks avx512 \(it has avx2\); the avx2 kernels run"):
        assert backend.isa == "avx2"
    assert FusedCpuBackend().isa == "avx2"


def test_without_the_instructions_a_warning_says_why_and_the_torch_backends_code_runs(
    ops, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(fused_backend, "_kernels", None)
    monkeypatch.setattr(fused_backend, "_unavailable", None)
    monkeypatch.setattr(fused_backend, "_supported", lambda module: ())
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    with pytest.raises(RuntimeError, match=r"AVX-512 or AVX2 \+ FMA; this one has neither.*sparse_backend=torch"):
        fused_backend.kernels()
    with pytest.warns(RuntimeWarning, match=r"has neither.*the torch backend's code runs"):
        backend = FusedCpuBackend()
    assert backend.isa is None
    coords, feats = random_voxels(1, 8, 0.3, seed=1, channels=16, dtype=torch.float32)
    x = SparseTensor.from_batch(coords, feats)
    weight = torch.randn(27, 16, 32)
    assert torch.equal(backend.submanifold_conv(x, weight, 3).F, TorchBackend().submanifold_conv(x, weight, 3).F)


def test_without_a_compiler_the_error_says_what_is_needed(monkeypatch: pytest.MonkeyPatch) -> None:
    import torch.utils.cpp_extension

    def no_compiler(**kwargs):
        raise RuntimeError("Error building extension: c++: command not found")

    monkeypatch.setattr(fused_backend, "_kernels", None)
    monkeypatch.setattr(torch.utils.cpp_extension, "load", no_compiler)
    with pytest.raises(RuntimeError, match=r"could not compile .*cpu_kernels.cpp .*not found.*needs a C\+\+ compiler"):
        fused_backend.kernels()
