"""Build a benchmark's prepared files (and the synthetic dataset itself)."""

from __future__ import annotations

import json
import time
from pathlib import Path

import hydra
from omegaconf import DictConfig


def prepare(cfg: DictConfig) -> dict:
    """Prepare ``cfg.data.benchmark``; ``force=true`` rebuilds. Prints and returns the summary."""
    benchmark = hydra.utils.instantiate(cfg.data.benchmark)
    t0 = time.perf_counter()
    summary = benchmark.prepare(force=bool(cfg.get("force")), progress=True)
    print(f"prepared {cfg.data.name} in {time.perf_counter() - t0:.1f} s")
    files = benchmark.files()
    if files.train_tuples or files.eval_sets:
        where = Path(files.train_tuples or next(iter(files.eval_sets.values())).query).parent
        print(f"prepared files in {where} (sources are only read: {files.cloud_root}" + (f", {files.image_root})" if files.image_root else ")"))
    print(json.dumps(summary, indent=2, default=str))
    return summary
