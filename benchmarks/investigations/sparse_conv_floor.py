"""How fast could the pure-PyTorch cloud branch be? Its time split into what any implementation pays and what is left.

The workload is that of ``benchmarks/sparse_conv.py``: MinkFPN (F = 128, ECA) forward + backward on a batch of
synthetic surface clouds, with the kernel maps built inside every iteration. Everything runs in one process at
one intra-op thread, which is spconv's only correct CPU setting. Timed rounds are interleaved round-robin:

- ``torch``: the pure-PyTorch backend as it is.
- ``spconv``: spconv 2.x at one thread, the reference of the issue's target.
- ``fused``: ``FusedCpuBackend``, the torch backend's maps with fused gather-multiply-scatter kernels (left out,
  with the reason, where they cannot be built).
- ``convs_free``: every k > 1 convolution replaced by a stand-in. Its forward hands back a precomputed tensor of
  the right shape, and its backward a zero gradient, one memset. The time left is that of everything else: batch
  norms, ReLUs, ECA, 1x1 convolutions, the residual adds, autograd and the descriptor. Any backend pays it.
- ``gemms``: the matrix products the torch backend issues for those convolutions, forward and backward, on the
  same piece sizes (``functional.CHUNK_ROWS`` rows). Their operands are the leading rows and columns of buffers
  allocated once, so there are no gathers, no scatters and no kernel maps. These are the FLOPs the convolutions
  need, at the rate MKL reaches on these shapes.

``floor_ms = convs_free + gemms``: what a backend pays that runs these products as fast as MKL does on these
pieces, even with gathers, scatter-adds and kernel maps for free. The fused kernels multiply with their own
register-blocked code, not MKL, and so are not bound by it. What the target leaves for gathers,
scatter-adds and kernel maps is ``0.6 x spconv - floor`` (``above_floor_ms``, beside each backend's time less
the floor).
``piece_bandwidth`` is how fast one piece's gather and scatter-add run alone, in GB/s read + written. Prints one
JSON object.

    OMP_NUM_THREADS=1 python benchmarks/investigations/sparse_conv_floor.py            # batch 32 x 4096, ~2 min
    OMP_NUM_THREADS=1 python benchmarks/investigations/sparse_conv_floor.py --quick    # batch 4 x 2048, seconds
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: the shared harness
from sparse_conv import make_batch  # noqa: E402

from minklocpp.models.cloud import MinkFPN
from minklocpp.sparse import FusedCpuBackend, SparseTensor, SpconvBackend, TorchBackend, fused_backend, segment_mean
from minklocpp.sparse.functional import CHUNK_ROWS
from minklocpp.sparse.coordinates import CoordinateSet
from minklocpp.sparse.kernel_map import strided_map, submanifold_map, transposed_map
from minklocpp.training.threads import apply_threads


class _Recorder(TorchBackend):
    """The torch backend, noting the GEMM shapes of every k > 1 convolution it runs.

    A record is ``(centre_rows, piece_rows, products_per_piece, c_in, c_out, input_needs_grad)``, where
    ``centre_rows`` is 0 for the strided convolutions, which have no centre product.
    """

    def __init__(self) -> None:
        self.records: list[tuple[int, list[int], int, int, int, bool]] = []

    def _note(self, centre: int, groups: list[int], per_piece: int, weight: torch.Tensor, x: SparseTensor) -> None:
        pieces = [min(CHUNK_ROWS, n - a) for n in groups for a in range(0, n, CHUNK_ROWS)]
        self.records.append((centre, pieces, per_piece, weight.shape[1], weight.shape[2], x.F.requires_grad))

    def submanifold_conv(self, x: SparseTensor, weight: torch.Tensor, kernel_size: int) -> SparseTensor:
        if kernel_size > 1:
            kmap = submanifold_map(x.coordinates, kernel_size)
            # every group serves the offset and its opposite: two products per piece
            self._note(kmap.num_points, [g[3] - g[2] for g in kmap.groups], 2, weight, x)
        return super().submanifold_conv(x, weight, kernel_size)

    def strided_conv(self, x: SparseTensor, weight: torch.Tensor) -> SparseTensor:
        out = super().strided_conv(x, weight)
        smap = out.coordinates.cache["torch.strided_from_parent"]
        self._note(0, [g[2] - g[1] for g in smap.groups], 1, weight, x)
        return out

    def transposed_conv(self, x: SparseTensor, weight: torch.Tensor) -> SparseTensor:
        _, smap = transposed_map(x.coordinates)
        self._note(0, [g[2] - g[1] for g in smap.groups], 1, weight, x)
        return super().transposed_conv(x, weight)


class _StandIn(torch.autograd.Function):
    """Forward: a precomputed (N_out, C_out) tensor; backward: zero gradients (one memset each)."""

    @staticmethod
    def forward(ctx: Any, feats: torch.Tensor, weight: torch.Tensor, out: torch.Tensor) -> torch.Tensor:
        ctx.shapes = (feats.shape, weight.shape)
        return out.clone()

    @staticmethod
    def backward(ctx: Any, grad: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, None]:
        feats_shape, weight_shape = ctx.shapes
        return grad.new_zeros(feats_shape), grad.new_zeros(weight_shape), None


class _ConvsFree(TorchBackend):
    """Every k > 1 convolution costs a copy of its output; the coarse coordinate sets stay the real ones."""

    def __init__(self) -> None:
        self.outputs: dict[tuple, torch.Tensor] = {}
        self.coarse: dict[int, CoordinateSet] = {}  # strong references: a fine set holds its child weakly

    def _out(self, key: tuple, rows: int, weight: torch.Tensor) -> torch.Tensor:
        if key not in self.outputs:
            self.outputs[key] = torch.randn(rows, weight.shape[2])
        return self.outputs[key]

    def submanifold_conv(self, x: SparseTensor, weight: torch.Tensor, kernel_size: int) -> SparseTensor:
        if kernel_size == 1:
            return super().submanifold_conv(x, weight, kernel_size)
        out = self._out(("s", len(x.coordinates), x.coordinates.stride, weight.shape), len(x.coordinates), weight)
        return x.replace_feats(_StandIn.apply(x.F, weight, out))

    def strided_conv(self, x: SparseTensor, weight: torch.Tensor) -> SparseTensor:
        # the input SparseTensor is reused between iterations (see _step), so its coarse sets are built once,
        # in the warm-up
        coarse = self.coarse.get(id(x.coordinates))
        if coarse is None:
            coarse = self.coarse[id(x.coordinates)] = strided_map(x.coordinates)[0]
        out = self._out(("d", len(coarse), weight.shape), len(coarse), weight)
        return SparseTensor(_StandIn.apply(x.F, weight, out), coarse)

    def transposed_conv(self, x: SparseTensor, weight: torch.Tensor) -> SparseTensor:
        fine, _ = transposed_map(x.coordinates)
        out = self._out(("t", len(fine), weight.shape), len(fine), weight)
        return SparseTensor(_StandIn.apply(x.F, weight, out), fine)


def _step(model: MinkFPN, coords: torch.Tensor, feats: torch.Tensor, batch: int, reuse: SparseTensor | None) -> None:
    """One forward + backward; ``reuse`` keeps one SparseTensor (and its cached coarse sets) across iterations."""
    model.zero_grad(set_to_none=True)
    x = reuse if reuse is not None else SparseTensor.from_batch(coords, feats, batch)
    y = model(x)
    segment_mean(y.F, y.batch_index, y.batch_size).pow(2).sum().backward()


def _gemm_replay(records: list[tuple[int, list[int], int, int, int, bool]]) -> Callable[[], None]:
    """The recorded convolutions' matrix products, forward and backward, on contiguous preallocated operands."""
    rows = max([CHUNK_ROWS] + [r[0] for r in records])
    width = max(max(r[3], r[4]) for r in records)
    a, b = torch.randn(rows, width), torch.randn(rows, width)
    w = torch.randn(width, width)
    out = torch.empty(rows, width)
    acc = torch.zeros(width, width)

    def run() -> None:
        for centre, pieces, per_piece, c_in, c_out, need_x in records:
            x, g = a[:, :c_in], b[:, :c_out]
            wf, wb = w[:c_in, :c_out], w[:c_out, :c_in]
            for n in ([centre] if centre else []) + pieces * per_piece:
                torch.mm(x[:n], wf, out=out[:n, :c_out])  # forward: rows @ W
                if need_x:
                    torch.mm(g[:n], wb, out=out[:n, :c_in])  # input gradient: grad rows @ W^T
                acc[:c_in, :c_out].addmm_(x[:n].t(), g[:n])  # weight gradient: rows^T @ grad rows

    return run


def _piece_bandwidth(rows: int, table_rows: int, channels: int, repeats: int = 200) -> dict[str, float]:
    """GB/s (bytes read + written) of one piece's gather (``index_select``) and scatter-add (``index_add_``):
    ``rows`` random, sorted rows of a ``(table_rows, channels)`` float32 table, as in a kernel-map group."""
    table, out = torch.randn(table_rows, channels), torch.zeros(table_rows, channels)
    index = torch.randperm(table_rows)[:rows].sort().values
    piece = torch.empty(rows, channels)
    moved = {"gather": 2 * rows * channels * 4, "scatter_add": 3 * rows * channels * 4}  # scatter-add reads its target
    ops = {
        "gather": lambda: torch.index_select(table, 0, index, out=piece),
        "scatter_add": lambda: out.index_add_(0, index, piece),
    }
    result = {}
    for name, op in ops.items():
        op()
        start = time.perf_counter()
        for _ in range(repeats):
            op()
        result[f"{name}_gb_per_s"] = round(moved[name] * repeats / (time.perf_counter() - start) / 1e9, 1)
    return result


def gemm_flops(records: list[tuple[int, list[int], int, int, int, bool]]) -> int:
    """FLOPs of the recorded products: per row the forward's, the weight gradient's and, when the input needs
    one, the input gradient's, each ``2 C_in C_out``."""
    return sum(
        2 * c_in * c_out * (2 + need_x) * (centre + sum(pieces) * per_piece)
        for centre, pieces, per_piece, c_in, c_out, need_x in records
    )


def _median_ms(times: list[float]) -> float:
    return round(1e3 * statistics.median(times), 1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--batch", type=int, default=32)
    parser.add_argument("--points", type=int, default=4096)
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--target", type=float, default=0.6, help="the issue's target, as a fraction of spconv's time")
    parser.add_argument("--quick", action="store_true", help="batch 4 x 2048 points, 3 repeats")
    args = parser.parse_args()
    if args.quick:
        args.batch, args.points, args.repeats = 4, 2048, 3
    threads = apply_threads(1)
    coords, feats = make_batch(args.batch, args.points, args.seed)

    recorder = _Recorder()
    torch.manual_seed(0)
    _step(MinkFPN(out_channels=128, backend=recorder), coords, feats, args.batch, None)
    free_backend = _ConvsFree()
    free_input = SparseTensor.from_batch(coords, feats, args.batch)
    models = {}
    try:
        spconv = SpconvBackend()
    except ImportError as error:
        raise SystemExit(f"sparse_conv_floor.py measures against spconv, the target's reference: {error}") from error
    backends: dict[str, object] = {"torch": TorchBackend(), "spconv": spconv, "convs_free": free_backend}
    skipped = {}
    try:
        fused_backend.kernels()  # raises where they cannot be built (the backend would run the torch code)
        backends["fused"] = FusedCpuBackend()
    except RuntimeError as error:
        skipped["fused"] = str(error)
    for name, backend in backends.items():
        torch.manual_seed(0)
        models[name] = MinkFPN(out_channels=128, backend=backend)
    runs: dict[str, Callable[[], None]] = {
        name: (lambda m=models[name]: _step(m, coords, feats, args.batch, None))
        for name in backends
        if name != "convs_free"
    }
    runs["convs_free"] = lambda: _step(models["convs_free"], coords, feats, args.batch, free_input)
    runs["gemms"] = _gemm_replay(recorder.records)
    for run in runs.values():  # warm-up: allocator, MKL, the stand-ins' outputs and coarse sets
        run()
        run()
    times: dict[str, list[float]] = {name: [] for name in runs}
    cpu: dict[str, list[float]] = {name: [] for name in runs}
    load_before = os.getloadavg()[0]
    names = list(runs)
    for r in range(args.repeats):
        for name in names[r % len(names) :] + names[: r % len(names)]:
            start, start_cpu = time.perf_counter(), time.process_time()
            runs[name]()
            times[name].append(time.perf_counter() - start)
            cpu[name].append(time.process_time() - start_cpu)
    ms = {name: _median_ms(t) for name, t in times.items()}
    floor = ms["convs_free"] + ms["gemms"]
    target = args.target * ms["spconv"]
    flops = gemm_flops(recorder.records)
    result = {
        "workload": f"MinkFPN(F=128, ECA) forward+backward, batch {args.batch} x {args.points} surface points, "
        "quantised at 0.01, float32, CPU, one process, rounds interleaved",
        "threads": threads,
        "torch": torch.__version__,
        "median_ms": ms,
        "times_ms": {name: [round(1e3 * v, 1) for v in t] for name, t in times.items()},
        "cpu_per_wall": {name: round(sum(cpu[name]) / sum(times[name]), 2) for name in names},
        "gemm_gflop": round(flops / 1e9, 2),
        "gemm_gflop_per_s": round(flops / 1e9 / (ms["gemms"] / 1e3), 1),
        "floor_ms": round(floor, 1),
        "piece_bandwidth": {
            "what": f"one {CHUNK_ROWS}-row piece, 64 channels, of a 50768-row table "
            "(the stride-8 set of the default batch)",
            **_piece_bandwidth(CHUNK_ROWS, 50768, 64),
        },
        "ratio_vs_spconv": {
            **{name: round(ms[name] / ms["spconv"], 3) for name in ("torch", "fused", "convs_free") if name in ms},
            "floor": round(floor / ms["spconv"], 3),
        },
        "skipped": skipped,
        "target_ms": round(target, 1),
        # torch: its gathers, scatter-adds and kernel maps; fused: its kernel maps and what its own products cost
        # beyond MKL's; the target: what it leaves above the floor
        "above_floor_ms": {
            **{name: round(ms[name] - floor, 1) for name in ("torch", "fused") if name in ms},
            "left by the target": round(target - floor, 1),
        },
        "load_average_before_after": [round(load_before, 2), round(os.getloadavg()[0], 2)],
    }
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
