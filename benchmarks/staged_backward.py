"""Peak memory and time of one training step's forward + loss + backward on one large batch of the
synthetic benchmark: the full backward against the staged backward (``module.batch_split_size``).
Each (mode, batch) runs in its own process, so the peak RSS is that step's. Prints one JSON object.

    python benchmarks/staged_backward.py [--batch 128] [--chunk 16] [--experiment minkloc3dv2]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time

import torch

from _suite import peak_rss_mb, prepared_suite, suite_config


def measure(experiment: str, batch: int, chunk: int | None) -> dict:
    from minklocpp.training.staged_backward import staged_backward

    cfg = suite_config("default", [f"experiment={experiment}", f"data.loader.batch_size={batch}", "augment=none"])
    dm, module = prepared_suite(cfg)
    b = next(iter(dm.train_dataloader()))
    base = peak_rss_mb()
    t0 = time.perf_counter()
    if chunk is None:
        out = module.loss(module.net(b).as_dict(), b.positives_mask, b.negatives_mask)
        out.total.backward()
        loss = float(out.total.detach())
    else:
        loss = float(staged_backward(module.net, b, module.loss, chunk).total)
    seconds = time.perf_counter() - t0
    return {
        "batch": b.batch_size,
        "chunk": chunk,
        "seconds": round(seconds, 2),
        "loss": loss,
        "peak_rss_mb": round(peak_rss_mb(), 1),
        "rss_before_step_mb": round(base, 1),
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--batch", type=int, default=128)
    ap.add_argument("--chunk", type=int, default=16)
    ap.add_argument("--experiment", default="minkloc3dv2")
    ap.add_argument("--child", choices=["full", "staged"])
    a = ap.parse_args()
    if a.child:
        torch.set_num_threads(1)
        print(json.dumps(measure(a.experiment, a.batch, None if a.child == "full" else a.chunk)))
        return
    res = {}
    for mode in ("full", "staged"):
        cmd = [
            sys.executable,
            __file__,
            "--child",
            mode,
            "--batch",
            str(a.batch),
            "--chunk",
            str(a.chunk),
            "--experiment",
            a.experiment,
        ]
        res[mode] = json.loads(
            subprocess.run(cmd, capture_output=True, text=True, check=True).stdout.strip().splitlines()[-1]
        )
    print(json.dumps({"experiment": a.experiment, "threads": 1, **res}, indent=2))


if __name__ == "__main__":
    main()
