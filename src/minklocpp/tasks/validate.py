"""Check a dataset on disk and report every problem."""

from __future__ import annotations

from omegaconf import DictConfig

from minklocpp.data.validate import validate_benchmark
from minklocpp.tasks.instantiate import build
from minklocpp.tasks.launch import Launch


def validate(cfg: DictConfig) -> int:
    """Print each problem (one line naming the file or key) and a summary; return the exit status."""
    Launch.start(cfg).check().record()
    benchmark = build(cfg, "data.benchmark")  # a bad argument: a ConfigError naming its full key
    report = validate_benchmark(benchmark, num_points=cfg.data.loader.num_points, progress=True)
    for p in report.problems:
        print(p)
    print(report.summary())
    return 1 if report.errors else 0
