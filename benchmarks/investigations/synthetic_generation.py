"""Generate the default synthetic benchmark into a temporary folder and print one JSON object:
wall and CPU seconds, counts per folder, and bytes on disk.

    .venv/bin/python benchmarks/investigations/synthetic_generation.py [--workers 2] [--keep DIR]
"""

from __future__ import annotations

import argparse
import json
import resource
import shutil
import tempfile
import time
from pathlib import Path

from minklocpp.data.synthetic import SyntheticTownGenerator


def _cpu_seconds() -> float:
    """User + system CPU time of this process and its finished children (the worker processes)."""
    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def _bytes(folder: Path, suffix: str) -> int:
    return sum(p.stat().st_size for p in folder.rglob(f"*{suffix}"))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=2, help="generator processes (default 2)")
    parser.add_argument("--keep", type=Path, default=None, help="generate into this folder and keep it")
    args = parser.parse_args()
    out = args.keep or Path(tempfile.mkdtemp(prefix="minklocpp_synthetic_"))
    try:
        gen = SyntheticTownGenerator(workers=args.workers)
        t0, c0 = time.perf_counter(), _cpu_seconds()
        summary = gen.generate(out / "benchmark_datasets", out / "images", progress=False)
        seconds, cpu = time.perf_counter() - t0, _cpu_seconds() - c0
        root = out / "benchmark_datasets"
        result = {
            "seconds": round(seconds, 2),
            "cpu_seconds": round(cpu, 2),
            "workers": args.workers,
            "reused": summary["reused"],
            "runs": summary["num_runs"],
            "conditions": [r["condition"] for r in summary["runs"]],
            "route_length_m": summary["route_length_m"],
            "training_submaps_per_run": [r["pointcloud_20m_10overlap"] for r in summary["runs"]],
            "evaluation_submaps_per_run": [r["pointcloud_20m"] for r in summary["runs"]],
            "images_per_run": [r["images"] for r in summary["runs"]],
            "training_submaps": summary["training_submaps"],
            "evaluation_submaps": summary["evaluation_submaps"],
            "images": summary["images"],
            "queries_in_test_boxes": summary["queries_in_test_boxes"],
            "training_submaps_in_test_boxes": sum(r["training_submaps_in_test_boxes"] for r in summary["runs"]),
            "training_submaps_in_val_boxes": sum(r["training_submaps_in_val_boxes"] for r in summary["runs"]),
            "bytes_clouds": _bytes(root, ".bin"),
            "bytes_images": _bytes(out / "images", ".png"),
            "bytes_total": _bytes(out, ""),
        }
    finally:
        if args.keep is None:
            shutil.rmtree(out, ignore_errors=True)
    print(json.dumps(result))


if __name__ == "__main__":
    main()
