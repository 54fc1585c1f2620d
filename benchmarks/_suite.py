"""Shared set-up of the benchmarks: the suite's own configs, data module and model, so that the
measured work is exactly what training does. Not a benchmark itself."""

from __future__ import annotations

import resource
import sys
from pathlib import Path

from hydra import compose, initialize_config_dir
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

REPO = Path(__file__).resolve().parents[1]

# the two sizes the README talks about; both read the default synthetic benchmark (the paper size
# resizes its stored 96x128 images to 240x320, which costs the same compute as stored 240x320 ones)
SIZES: dict[str, list[str]] = {
    "default": ["preset=cpu"],
    "paper": [
        "preset=paper",
        "data.root=${paths.data_dir}/synthetic",
        "data.generator.camera.image_size=[96,128]",
        "data.loader.train_image_transform.size=[240,320]",
        "data.loader.num_workers=0",
    ],
}


def suite_config(size: str, overrides: list[str] | None = None, output_dir: str = "/tmp/minklocpp_bench") -> DictConfig:
    """The composed train config of ``size`` (``default`` | ``paper``) plus ``overrides``."""
    with initialize_config_dir(version_base="1.3", config_dir=str(REPO / "conf")):
        cfg = compose(
            "train",
            overrides=SIZES[size] + [f"paths.output_dir={output_dir}"] + (overrides or []),
            return_hydra_config=True,
        )
    HydraConfig.instance().set_config(cfg)
    return cfg


def prepared_suite(cfg: DictConfig) -> tuple:
    """(datamodule set up, LightningModule in train mode) of ``cfg``, the weights drawn with seed 0."""
    import torch

    from minklocpp.tasks.common import build_datamodule, build_module

    torch.manual_seed(0)
    dm = build_datamodule(cfg)
    dm.prepare_data()
    dm.setup()
    module = build_module(cfg)
    module.train()
    return dm, module


def peak_rss_mb() -> float:
    """Peak resident set size of this process in MB."""
    r = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return r / 1024.0 if sys.platform != "darwin" else r / 2**20
