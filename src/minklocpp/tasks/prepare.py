"""Build a benchmark's prepared files (and the synthetic dataset itself)."""

from __future__ import annotations

import json
import time
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from minklocpp.io import refuse_other_artefact
from minklocpp.tasks.instantiate import build
from minklocpp.tasks.launch import Launch

# the artefact kind of a folder prepare.py writes into (the prepared files' manifest decides which files are its own)
PREPARED_KIND = "prepared data"


def check_data_folders(cfg: DictConfig) -> None:
    """Refuse a ``data.prepared_dir`` or ``data.root`` that is a run directory or another artefact of the
    suite (an index, an export...): prepare writes into them (:func:`minklocpp.io.refuse_other_artefact`)."""
    for key in ("data.prepared_dir", "data.root"):
        folder = OmegaConf.select(cfg, key, default=None)
        if folder:
            refuse_other_artefact(folder, PREPARED_KIND, key)


def prepare(cfg: DictConfig) -> dict:
    """Prepare ``cfg.data.benchmark``; ``force=true`` rebuilds. Prints and returns the summary."""
    launch = Launch.start(cfg).check()
    check_data_folders(cfg)
    launch.record()
    benchmark = build(cfg, "data.benchmark")  # a bad argument: a ConfigError naming its full key
    t0 = time.perf_counter()
    summary = benchmark.prepare(force=bool(cfg.get("force")), progress=True)
    print(f"prepared {cfg.data.name} in {time.perf_counter() - t0:.1f} s")
    files = benchmark.files()
    if files.train_tuples or files.eval_sets:
        where = Path(files.train_tuples or next(iter(files.eval_sets.values())).query).parent
        print(
            f"prepared files in {where} (sources are only read: {files.cloud_root}"
            + (f", {files.image_root})" if files.image_root else ")")
        )
    print(json.dumps(summary, indent=2, default=str))
    return summary
