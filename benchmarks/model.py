"""Model cost: parameter counts per branch, forward and forward+backward time per batch for the cloud
branch, the image branch and the whole model, descriptor extraction latency per element at batch 1 and
batch 32, and peak RSS — at the default (CPU) and the paper sizes, on batches of the synthetic benchmark
built by the suite's own data module. Each size runs in its own process (honest peak RSS). Prints one
JSON object.

    python benchmarks/model.py            # both sizes, ~2-4 minutes on 2 cores
    python benchmarks/model.py --quick    # fewer repeats
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time

import torch

from _suite import peak_rss_mb, suite_config


def _median_ms(fn, repeats: int, warmup: int = 1) -> float:
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) * 1000)
    return round(statistics.median(times), 1)


def measure(size: str, repeats: int, batch: int) -> dict:
    from minklocpp.tasks.common import build_datamodule, build_module

    cfg = suite_config(size, [f"data.loader.batch_size={batch}", f"data.loader.eval_batch_size={batch}"])
    torch.manual_seed(0)
    dm = build_datamodule(cfg)
    dm.prepare_data()
    dm.setup()
    net = build_module(cfg).net
    b = next(iter(dm.train_dataloader()))
    ev = dm.eval_dataloader("test")
    one = next(iter(torch.utils.data.DataLoader(ev.dataset, batch_size=1, collate_fn=ev.collate_fn)))
    full = next(iter(ev))
    params = {
        name: sum(p.numel() for p in getattr(net, name).parameters())
        for name in ("cloud", "image", "fusion")
        if getattr(net, name) is not None
    }
    params["total"] = sum(p.numel() for p in net.parameters())

    def cloud_fwd() -> torch.Tensor:
        return net.cloud(b.coords, b.feats, b.batch_size)

    def image_fwd() -> torch.Tensor:
        return net.image(b.images)

    def model_fwd() -> torch.Tensor:
        return net(b).fused

    out: dict = {
        "size": size,
        "threads": torch.get_num_threads(),
        "batch": b.batch_size,
        "parameters": params,
        "voxels_per_cloud": round(b.coords.shape[0] / b.batch_size, 1),
        "image_hw": list(b.images.shape[2:]),
    }
    net.train()
    for name, fn in (("cloud_branch", cloud_fwd), ("image_branch", image_fwd), ("model", model_fwd)):
        with torch.no_grad():
            fwd = _median_ms(fn, repeats)
        fb = _median_ms(lambda f=fn: f().square().sum().backward(), repeats)
        net.zero_grad(set_to_none=True)
        out[name] = {"forward_ms_per_batch": fwd, "forward_backward_ms_per_batch": fb}
    net.eval()
    with torch.no_grad():
        out["descriptor_ms_per_element"] = {
            "batch_1": _median_ms(lambda: net(one), repeats * 4, warmup=2),
            f"batch_{full.batch_size}": round(_median_ms(lambda: net(full), repeats) / full.batch_size, 2),
        }
    out["peak_rss_mb"] = round(peak_rss_mb(), 1)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", nargs="+", default=["default", "paper"])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--batch", type=int, default=32)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    args = ap.parse_args()
    repeats = 2 if args.quick else args.repeats
    if args.child:
        print(json.dumps(measure(args.child, repeats, args.batch)))
        return
    results = {}
    for size in args.sizes:
        proc = subprocess.run(
            [sys.executable, __file__, "--child", size, "--repeats", str(repeats), "--batch", str(args.batch)],
            capture_output=True,
            text=True,
        )
        if proc.returncode != 0:
            raise SystemExit(f"benchmark of size {size} failed:\n{proc.stderr[-3000:]}")
        results[size] = json.loads(proc.stdout.strip().splitlines()[-1])
    print(json.dumps({"benchmark": "model", "machine_threads": torch.get_num_threads(), **results}))


if __name__ == "__main__":
    main()
