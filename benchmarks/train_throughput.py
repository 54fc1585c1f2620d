"""Training throughput: samples per second of the whole training step (data loading, collate,
forward, multi-head loss, backward, Adam step) and peak RSS, for the default (CPU) and the paper
configs, on the synthetic benchmark with the suite's own data module and LightningModule pieces.
Each config runs in its own process. Prints one JSON object.

    python benchmarks/train_throughput.py [--steps 20] [--batch 16]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time

import torch

from _suite import peak_rss_mb, suite_config


def measure(size: str, steps: int, batch: int, warmup: int = 2) -> dict:
    from minklocpp.tasks.common import build_datamodule, build_module

    cfg = suite_config(size, [f"data.loader.batch_size={batch}"])
    torch.manual_seed(0)
    dm = build_datamodule(cfg)
    dm.prepare_data()
    dm.setup()
    module = build_module(cfg)
    opt = module.configure_optimizers()
    opt = opt["optimizer"] if isinstance(opt, dict) else opt
    module.train()
    loader = iter(dm.train_dataloader())
    n = t_data = t_step = 0.0
    for i in range(steps + warmup):
        t0 = time.perf_counter()
        b = next(loader)
        t1 = time.perf_counter()
        out = module.loss(module.net(b).as_dict(), b.positives_mask, b.negatives_mask)
        opt.zero_grad(set_to_none=True)
        out.total.backward()
        opt.step()
        t2 = time.perf_counter()
        if i >= warmup:
            n += b.batch_size
            t_data += t1 - t0
            t_step += t2 - t1
    return {
        "size": size,
        "threads": torch.get_num_threads(),
        "batch": batch,
        "steps": steps,
        "samples_per_s": round(n / (t_data + t_step), 2),
        "data_ms_per_sample": round(1000 * t_data / n, 2),
        "compute_ms_per_sample": round(1000 * t_step / n, 2),
        "peak_rss_mb": round(peak_rss_mb(), 1),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", nargs="+", default=["default", "paper"])
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--child", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        print(json.dumps(measure(args.child, args.steps, args.batch)))
        return
    results = {}
    for size in args.sizes:
        proc = subprocess.run(
            [sys.executable, __file__, "--child", size, "--steps", str(args.steps), "--batch", str(args.batch)],
            capture_output=True,
            text=True,
        )
        if proc.returncode != 0:
            raise SystemExit(f"throughput of size {size} failed:\n{proc.stderr[-3000:]}")
        results[size] = json.loads(proc.stdout.strip().splitlines()[-1])
    print(json.dumps({"benchmark": "train_throughput", **results}))


if __name__ == "__main__":
    main()
