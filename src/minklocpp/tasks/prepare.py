"""Build a benchmark's prepared files (and the synthetic dataset itself)."""

from __future__ import annotations

import json
import time

import hydra
from omegaconf import DictConfig


def prepare(cfg: DictConfig) -> dict:
    """Prepare ``cfg.data.benchmark``; ``force=true`` rebuilds. Prints and returns the summary."""
    benchmark = hydra.utils.instantiate(cfg.data.benchmark)
    t0 = time.perf_counter()
    summary = benchmark.prepare(force=bool(cfg.get("force")), progress=True)
    print(f"prepared {cfg.data.name} in {time.perf_counter() - t0:.1f} s")
    print(json.dumps(summary, indent=2, default=str))
    return summary
