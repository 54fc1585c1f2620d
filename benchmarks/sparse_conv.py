"""Benchmark of the MinkFPN cloud branch: pure-PyTorch sparse convs and the fused kernels vs spconv, on CPU.

Workload: a batch of synthetic clouds whose points lie on surfaces (ground, building facades,
boxes, cylinders), coordinates in [-1, 1], quantised at 0.01 as in MinkLoc++ (about one point per
voxel). One iteration = build a fresh SparseTensor (so kernel maps are built inside the timing, as
in training) + MinkFPN forward + backward of a loss on the per-sample mean descriptor.

Each implementation runs in its own subprocess (honest peak RSS, clean thread settings):
spconv at 1 thread (its only correct CPU setting), the torch backend at 1 and 2 threads, and the fused CPU
kernels (FusedCpuBackend, on torch's intra-op threads) with their AVX-512 variant at 1 and 2 threads and their
AVX2 + FMA variant at 1 thread (forced with MINKLOCPP_FUSED_ISA; a worker whose CPU lacks the variant fails
with the reason). Same inputs and weights everywhere. Timed iterations are interleaved round-robin across the
subprocesses, so load from other users of a shared machine hits all implementations alike; ``cpu_per_wall``
(process CPU time / wall time per iteration, about 1.6 for an unhindered 2-thread run; ``median_cpu_per_wall``
sums it up) and the load averages before and after show when a run was starved. Prints one JSON object.

    python benchmarks/sparse_conv.py            # batch 32 x 4096 points, a few minutes on 2 cores
    python benchmarks/sparse_conv.py --quick    # small, < 30 s
    python benchmarks/sparse_conv.py --batch 8 --hog --only torch_auto --only torch_2threads --only torch_1thread
        # rounds alternate between an idle machine and one whose core a busy-looping process holds; auto
        # re-chooses its thread count before every iteration, as training re-checks it every 20 batches
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from minklocpp.models.cloud import MinkFPN
from minklocpp.sparse import (
    AutoBackend,
    FusedCpuBackend,
    SparseTensor,
    SpconvBackend,
    SubmanifoldConv3d,
    TorchBackend,
    fused_backend,
    segment_mean,
)
from minklocpp.sparse.kernel_map import strided_map, submanifold_map
from minklocpp.training.threads import apply_threads

# name -> (backend, intra-op threads, extra environment of its subprocess)
IMPLEMENTATIONS: dict[str, tuple[str, int | str, dict[str, str]]] = {
    "torch_1thread": ("torch", 1, {}),
    "torch_2threads": ("torch", 2, {}),
    "spconv_1thread": ("spconv", 1, {}),
    # the torch backend's maps with the fused kernels (FusedCpuBackend, compiled on first use), each variant forced
    "fused_avx512_1thread": ("fused", 1, {"MINKLOCPP_FUSED_ISA": "avx512"}),
    "fused_avx512_2threads": ("fused", 2, {"MINKLOCPP_FUSED_ISA": "avx512"}),
    "fused_avx2_1thread": ("fused", 1, {"MINKLOCPP_FUSED_ISA": "avx2"}),
    "fused_avx2_2threads": ("fused", 2, {"MINKLOCPP_FUSED_ISA": "avx2"}),
    # sparse_backend=auto, the default: what it chose is in the worker's stats ("auto_choice")
    "auto_2threads": ("auto", 2, {}),
    # libgomp's default active waiting spins when another process holds a core; passive waiting
    # does not (slower on an idle machine, far faster on a contended one). Opt-in via --only.
    "torch_2threads_passive_wait": ("torch", 2, {"OMP_WAIT_POLICY": "PASSIVE"}),
    # the suite's default (threads=auto): the cores other processes leave free, chosen when the worker
    # starts (minklocpp.training.threads); OMP_NUM_THREADS is left unset for it
    "torch_auto": ("torch", "auto", {}),
}
DEFAULT_IMPLEMENTATIONS = [
    "spconv_1thread",
    "torch_1thread",
    "torch_2threads",
    "fused_avx512_1thread",
    "fused_avx512_2threads",
    "fused_avx2_1thread",
]


def _plane(origin: list[float], u: list[float], v: list[float]) -> tuple[str, tuple]:
    """A parallelogram patch ``origin + a u + b v`` for a, b in [0, 1]."""
    return "plane", (np.array(origin, float), np.array(u, float), np.array(v, float))


def _sample_surfaces(rng: np.random.Generator, n: int) -> np.ndarray:
    """(n, 3) points on a random scene of ground, facades, box faces and cylinder walls in [-1, 1]^3."""
    patches = [_plane([-1, -1, -1], [2, 0, 0], [0, 2, 0])]  # ground
    for _ in range(rng.integers(1, 3)):  # building facades: vertical planes across the scene
        x0, height = rng.uniform(-0.9, 0.9), rng.uniform(1, 2)
        if rng.random() < 0.5:
            patches.append(_plane([x0, -1, -1], [0, 2, 0], [0, 0, height]))
        else:
            patches.append(_plane([-1, x0, -1], [2, 0, 0], [0, 0, height]))
    for _ in range(rng.integers(2, 5)):  # boxes standing on the ground: four walls and a roof
        lo = np.array([rng.uniform(-0.9, 0.5), rng.uniform(-0.9, 0.5), -1.0])
        ex, ey, ez = np.diag([rng.uniform(0.1, 0.4), rng.uniform(0.1, 0.4), rng.uniform(0.2, 1.0)])
        for origin, u, v in ((lo, ex, ez), (lo + ey, ex, ez), (lo, ey, ez), (lo + ex, ey, ez), (lo + ez, ex, ey)):
            patches.append(("plane", (origin, u, v)))
    for _ in range(rng.integers(1, 4)):  # cylinders (poles, tanks): centre, radius, height
        patches.append(("cylinder", (rng.uniform(-0.8, 0.8, size=2), rng.uniform(0.03, 0.2), rng.uniform(0.3, 1.5))))
    areas = [
        np.linalg.norm(np.cross(p[1], p[2])) if kind == "plane" else 2 * math.pi * p[1] * p[2] for kind, p in patches
    ]
    counts = rng.multinomial(n, np.array(areas) / np.sum(areas))
    points = []
    for (kind, p), m in zip(patches, counts):
        a, b = rng.random((2, m, 1))
        if kind == "plane":
            points.append(p[0] + a * p[1] + b * p[2])
        else:
            (cx, cy), radius, height = p
            angle = 2 * math.pi * a[:, 0]
            wall = [cx + radius * np.cos(angle), cy + radius * np.sin(angle), -1 + b[:, 0] * height]
            points.append(np.stack(wall, 1))
    cloud = np.concatenate(points) + rng.normal(0, 0.002, size=(n, 3))
    return np.clip(cloud, -1, 1 - 1e-6).astype(np.float32)


def make_batch(batch: int, points: int, seed: int = 0, step: float = 0.01) -> tuple[torch.Tensor, torch.Tensor]:
    """Collated voxels of ``batch`` synthetic clouds: (M, 4) int32 coords, (M, 1) float32 ones."""
    rng = np.random.default_rng(seed)
    coords = []
    for b in range(batch):
        voxels = np.unique(np.floor(_sample_surfaces(rng, points) / step).astype(np.int32), axis=0)
        coords.append(np.concatenate([np.full((len(voxels), 1), b, np.int32), voxels], 1))
    c = torch.from_numpy(np.concatenate(coords))
    return c, torch.ones(c.shape[0], 1)


def _rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def _worker(impl: str, args: argparse.Namespace, out_dir: Path) -> None:
    """Serve timed iterations of one implementation: one line "step" in, one line of ms out."""
    backend_name, threads, _ = IMPLEMENTATIONS[impl]
    threads = apply_threads(threads)
    coords, feats = make_batch(args.batch, args.points, args.seed)
    if backend_name == "fused":
        fused_backend.kernels()  # fail (with the reason) where they cannot be built, rather than time the torch code
    backends = {"torch": TorchBackend, "spconv": SpconvBackend, "fused": FusedCpuBackend, "auto": AutoBackend}
    backend = backends[backend_name]()
    forced = IMPLEMENTATIONS[impl][2].get("MINKLOCPP_FUSED_ISA")
    if forced and backend.isa != forced:
        raise RuntimeError(
            f"{impl}: this CPU runs the {backend.isa} kernels, not {forced} (it has {fused_backend.cpu_isas()})"
        )
    torch.manual_seed(0)
    model = MinkFPN(out_channels=128, backend=backend)
    rss_before = _rss_mb()
    result: dict[str, torch.Tensor] = {}

    def step() -> None:
        model.zero_grad(set_to_none=True)
        x = SparseTensor.from_batch(coords, feats, args.batch)
        y = model(x)
        descriptor = segment_mean(y.F, y.batch_index, y.batch_size)
        descriptor.pow(2).sum().backward()
        result["descriptor"] = descriptor.detach()

    for _ in range(args.warmup):
        step()
    print("ready", flush=True)
    for line in sys.stdin:
        if line.strip() != "step":
            break
        if IMPLEMENTATIONS[impl][1] == "auto":
            threads = apply_threads("auto")  # a fresh look at the free cores (its 0.25 s window is not timed)
        start, cpu = time.perf_counter(), time.process_time()
        step()
        print(
            f"{1e3 * (time.perf_counter() - start):.3f} {1e3 * (time.process_time() - cpu):.3f} {threads}", flush=True
        )
    torch.save({"descriptor": result["descriptor"], "conv0_grad": model.conv0.weight.grad}, out_dir / f"{impl}.pt")
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    stats = {
        "threads": threads,
        "omp_wait_policy": os.environ.get("OMP_WAIT_POLICY", "default"),
        "rss_before_mb": round(rss_before, 1),
        "peak_rss_mb": round(peak, 1),
        "peak_rss_increase_mb": round(peak - rss_before, 1),
    }
    if backend_name == "fused":
        stats["isa"] = backend.isa
    if backend_name == "auto":
        stats["auto_choice"] = backend.choices
    if backend_name in ("torch", "fused"):
        stats["kernel_maps_ms"] = round(_time_kernel_maps(coords, feats, args.batch), 1)
    (out_dir / f"{impl}.json").write_text(json.dumps(stats))


def _time_kernel_maps(coords: torch.Tensor, feats: torch.Tensor, batch: int) -> float:
    """Median ms to build every kernel map MinkFPN uses (input sort, k5 at stride 1, k2s2 maps to
    stride 8, k3 at strides 2/4/8); included in each timed iteration above."""
    times = []
    for _ in range(3):
        start = time.perf_counter()
        cs = SparseTensor.from_batch(coords, feats, batch).coordinates
        submanifold_map(cs, 5)
        for _ in range(3):
            cs, _ = strided_map(cs)
            submanifold_map(cs, 3)
        times.append(time.perf_counter() - start)
    return 1e3 * statistics.median(times)


HOG = "import time\nwhile True: time.perf_counter()"  # holds one core, as another user's job would


def _measure(impls: list[str], args: argparse.Namespace, out_dir: Path) -> dict:
    """Interleaved rounds: every round times one iteration of each implementation (rotating order),
    so load changes on a shared machine hit all implementations alike. With ``--hog`` every second round
    runs beside a busy-looping process, and the times of both kinds of round are reported apart."""
    workers: dict[str, subprocess.Popen] = {}
    errors: dict[str, str] = {}

    def fail(impl: str) -> None:
        workers.pop(impl).kill()
        lines = (out_dir / f"{impl}.err").read_text().strip().splitlines()
        errors[impl] = lines[-1] if lines else "worker failed"

    for impl in impls:  # start (and warm up) one at a time
        cmd = [
            sys.executable,
            __file__,
            "--worker",
            impl,
            "--out-dir",
            str(out_dir),
            "--batch",
            str(args.batch),
            "--points",
            str(args.points),
            "--warmup",
            str(args.warmup),
            "--seed",
            str(args.seed),
        ]
        _, threads, extra_env = IMPLEMENTATIONS[impl]
        env = dict(os.environ, OMP_NUM_THREADS=str(threads), **extra_env)
        if threads == "auto":
            env.pop("OMP_NUM_THREADS")
        with open(out_dir / f"{impl}.err", "w") as err:
            workers[impl] = subprocess.Popen(
                cmd, env=env, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=err, text=True
            )
        if workers[impl].stdout.readline().strip() != "ready":
            fail(impl)
    times: dict[str, list[float]] = {i: [] for i in workers}
    cpu: dict[str, list[float]] = {i: [] for i in workers}
    hogged: dict[str, list[bool]] = {i: [] for i in workers}
    chosen: dict[str, list[int]] = {i: [] for i in workers}
    stopped: set[str] = set()
    for r in range(args.repeats * (2 if args.hog else 1)):
        hog = subprocess.Popen([sys.executable, "-c", HOG]) if args.hog and r % 2 else None
        if hog is not None:
            time.sleep(0.5)
        try:
            live = [i for i in workers if i not in stopped]
            for impl in live[r % max(len(live), 1) :] + live[: r % max(len(live), 1)]:
                workers[impl].stdin.write("step\n")
                workers[impl].stdin.flush()
                reply = workers[impl].stdout.readline().split()
                if len(reply) != 3:
                    fail(impl)
                    continue
                times[impl].append(float(reply[0]))
                cpu[impl].append(float(reply[1]))
                chosen[impl].append(int(reply[2]))
                hogged[impl].append(hog is not None)
                if times[impl][-1] > 1e3 * args.iteration_limit:
                    stopped.add(impl)  # starved (e.g. spinning OpenMP threads on a contended machine)
        finally:
            if hog is not None:
                hog.kill()
                hog.wait()
    results: dict = {impl: {"error": message} for impl, message in errors.items()}
    for impl, proc in workers.items():
        proc.communicate("finish\n")
        if proc.returncode != 0:
            results[impl] = {"error": (out_dir / f"{impl}.err").read_text().strip()[-300:] or "worker failed"}
            continue
        stats = json.loads((out_dir / f"{impl}.json").read_text())
        stats.update(
            median_ms=round(statistics.median(times[impl]), 1),
            min_ms=round(min(times[impl]), 1),
            times_ms=[round(t, 1) for t in times[impl]],
            cpu_per_wall=[round(c / t, 2) for c, t in zip(cpu[impl], times[impl])],
        )
        if args.hog:
            for label, on in (("idle", False), ("hog", True)):
                ts = [t for t, h in zip(times[impl], hogged[impl]) if h == on]
                if ts:
                    stats[f"median_ms_{label}"] = round(statistics.median(ts), 1)
                    stats[f"threads_{label}"] = sorted({n for n, h in zip(chosen[impl], hogged[impl]) if h == on})
            if "median_ms_idle" in stats and "median_ms_hog" in stats:
                stats["hog_over_idle"] = round(stats["median_ms_hog"] / stats["median_ms_idle"], 3)
        if impl in stopped:
            stats["stopped_early"] = f"an iteration exceeded --iteration-limit {args.iteration_limit} s"
        results[impl] = stats
    return {impl: results[impl] for impl in impls}


def _voxel_stats(coords: torch.Tensor, feats: torch.Tensor, batch: int) -> dict:
    x = SparseTensor.from_batch(coords, feats, batch)
    cs, per_stride = x.coordinates, {}
    for _ in range(4):
        per_stride[str(cs.stride)] = round(len(cs) / batch, 1)
        cs, _ = strided_map(cs)
    return per_stride


def _dense_comparison(seed: int) -> dict:
    """One 32->32 k3 submanifold conv, sparse vs dense conv3d (fwd+bwd), on a 2-cloud 0.04 grid."""
    torch.set_num_threads(1)
    coords, _ = make_batch(2, 4096, seed, step=0.04)
    g = (coords[:, 1:] - coords[:, 1:].amin(0)).long()
    size = [int(v) + 1 for v in g.amax(0)]
    torch.manual_seed(0)
    feats = torch.randn(coords.shape[0], 32)
    conv = SubmanifoldConv3d(32, 32, 3)
    weight = conv.weight.detach()
    dense_weight = weight.reshape(3, 3, 3, 32, 32).permute(4, 3, 0, 1, 2).contiguous()

    def sparse_run() -> torch.Tensor:
        x = SparseTensor.from_batch(coords, feats.requires_grad_(), 2)
        y = conv(x)
        y.F.sum().backward()
        return y

    def dense_run() -> torch.Tensor:
        grid = torch.zeros(2, 32, *size)
        grid[coords[:, 0].long(), :, g[:, 0], g[:, 1], g[:, 2]] = feats.detach()
        w = dense_weight.clone().requires_grad_()
        out = torch.nn.functional.conv3d(grid, w, padding=1)
        out.sum().backward()
        return out

    timings = {}
    for name, fn in (("sparse", sparse_run), ("dense", dense_run)):
        fn()
        t = []
        for _ in range(3):
            start = time.perf_counter()
            result = fn()
            t.append(time.perf_counter() - start)
        timings[name] = (1e3 * statistics.median(t), result)
    y = timings["sparse"][1]
    yg = (y.C[:, 1:] - coords[:, 1:].amin(0)).long()
    at_sites = timings["dense"][1].detach()[y.C[:, 0], :, yg[:, 0], yg[:, 1], yg[:, 2]]
    return {
        "compared": "one SubmanifoldConv3d(32, 32, k=3) fwd+bwd vs torch conv3d on the dense grid, "
        "2 clouds quantised at 0.04, 1 thread; diff = dense output at the active voxels vs sparse",
        "grid": size,
        "active_voxels": int(coords.shape[0]),
        "sparse_ms": round(timings["sparse"][0], 1),
        "dense_ms": round(timings["dense"][0], 1),
        "max_abs_diff_float32": float((at_sites - y.F.detach()).abs().max()),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--batch", type=int, default=32)
    parser.add_argument("--points", type=int, default=4096)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--warmup", type=int, default=1)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--quick", action="store_true", help="batch 4 x 2048 points, 3 repeats")
    parser.add_argument(
        "--iteration-limit",
        type=float,
        default=60.0,
        help="stop timing an implementation after an iteration slower than this (s)",
    )
    parser.add_argument("--only", choices=sorted(IMPLEMENTATIONS), action="append", help="run a subset")
    parser.add_argument(
        "--hog",
        action="store_true",
        help="alternate rounds without and with a busy-looping process on one core (--repeats of each)",
    )
    parser.add_argument("--worker", choices=sorted(IMPLEMENTATIONS), help=argparse.SUPPRESS)
    parser.add_argument("--out-dir", type=Path, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.quick:
        args.batch, args.points, args.repeats = 4, 2048, 3
    if args.worker:
        _worker(args.worker, args, args.out_dir)
        return

    impls = list(dict.fromkeys(args.only)) if args.only else DEFAULT_IMPLEMENTATIONS
    results: dict = {
        "workload": f"MinkFPN(F=128, ECA) forward+backward, batch {args.batch} x {args.points} surface points, "
        "quantised at 0.01, kernel maps built inside every iteration, float32, CPU; loss = sum of squares of the "
        "descriptor (per-sample mean of the stride-4 output, (B, 128)), which the *_diff_vs_spconv fields compare",
        "batch": args.batch,
        "points": args.points,
        "repeats": args.repeats,
        "torch": torch.__version__,
        "cpu_count": os.cpu_count(),
    }
    coords, feats = make_batch(args.batch, args.points, args.seed)
    results["voxels_per_cloud_by_stride"] = _voxel_stats(coords, feats, args.batch)
    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        out_dir = Path(tmp)
        results.update(_measure(impls, args, out_dir))
        outputs = {i: torch.load(out_dir / f"{i}.pt") for i in impls if (out_dir / f"{i}.pt").exists()}
    # 1-, 5- and 15-minute load averages (/proc/loadavg) before and after the timed rounds: other users' work
    results["load_average_before_after"] = [[round(v, 2) for v in load_before], [round(v, 2) for v in os.getloadavg()]]
    for ref in ("spconv_1thread", "torch_1thread"):  # the torch backend where spconv is not installed
        base = results.get(ref, {})
        if "median_ms" in base:
            for impl in impls:
                if impl != ref and "median_ms" in results[impl]:
                    results[impl][f"ratio_vs_{ref}"] = round(results[impl]["median_ms"] / base["median_ms"], 3)
    results["median_cpu_per_wall"] = {
        i: round(statistics.median(r["cpu_per_wall"]), 2)
        for i, r in results.items()
        if isinstance(r, dict) and r.get("cpu_per_wall")
    }
    if "spconv_1thread" in outputs:
        ref = outputs["spconv_1thread"]
        for impl, out in outputs.items():
            if impl == "spconv_1thread":
                continue
            d = (out["descriptor"] - ref["descriptor"]).abs().max()
            g = (out["conv0_grad"] - ref["conv0_grad"]).abs().max() / ref["conv0_grad"].abs().max()
            results[impl]["descriptor_max_abs_diff_vs_spconv"] = float(d)
            results[impl]["descriptor_max_rel_diff_vs_spconv"] = float(d / ref["descriptor"].abs().max())
            results[impl]["conv0_weight_grad_rel_diff_vs_spconv"] = float(g)
    results["dense_comparison"] = _dense_comparison(args.seed)
    print(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
