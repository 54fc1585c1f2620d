"""Pieces shared by the entry points: building the objects of a composed config, resolving
checkpoints, printing result tables."""

from __future__ import annotations

import logging
import os
from pathlib import Path
from typing import Any

import hydra
import lightning as L
import torch
from omegaconf import DictConfig, OmegaConf, open_dict

log = logging.getLogger(__name__)


def setup_runtime(cfg: DictConfig) -> None:
    """Seed everything, set the torch thread count, quieten chatty third-party loggers."""
    logging.getLogger("faiss.loader").setLevel(logging.WARNING)
    if cfg.get("threads"):
        torch.set_num_threads(int(cfg.threads))
    L.seed_everything(int(cfg.seed), workers=True, verbose=False)


def build_datamodule(cfg: DictConfig) -> L.LightningDataModule:
    """The benchmark of ``cfg.data`` and its data module."""
    benchmark = hydra.utils.instantiate(cfg.data.benchmark)
    # objects are passed to a partial: instantiate() would turn a dataclass argument into a config
    return hydra.utils.instantiate(cfg.data.loader, _partial_=True)(benchmark=benchmark, name=cfg.data.name)


def build_module(cfg: DictConfig) -> L.LightningModule:
    """Network, loss, optimiser and scheduler wrapped in the LightningModule of ``cfg.module``."""
    net = hydra.utils.instantiate(cfg.model)
    loss = hydra.utils.instantiate(cfg.loss)
    optimizer = hydra.utils.instantiate(cfg.optimizer)
    scheduler = hydra.utils.instantiate(cfg.scheduler) if cfg.get("scheduler") else None
    module = hydra.utils.instantiate(cfg.module, _partial_=True)(net=net, loss=loss, optimizer=optimizer, scheduler=scheduler)
    module.model_config = OmegaConf.to_container(cfg.model, resolve=True)
    module.modality_config = OmegaConf.to_container(cfg.modality, resolve=True)
    return module


def build_callbacks(cfg: DictConfig) -> list[L.Callback]:
    return [hydra.utils.instantiate(c) for c in (cfg.get("callbacks") or {}).values() if c is not None]


def build_logger(cfg: DictConfig) -> Any:
    return hydra.utils.instantiate(cfg.logger) if cfg.get("logger") else False


def find_checkpoint(spec: str, log_dir: str | os.PathLike, task_name: str = "train") -> Path:
    """``last`` -> the newest ``checkpoints/last.ckpt`` under ``<log_dir>/<task>/``; a run
    directory -> its ``checkpoints/last.ckpt``; a file -> itself."""
    if spec == "last":
        cands = sorted(Path(log_dir, task_name).glob("**/checkpoints/last.ckpt"), key=lambda p: p.stat().st_mtime)
        if not cands:
            raise FileNotFoundError(f"ckpt_path=last: no checkpoints/last.ckpt under {Path(log_dir, task_name)}")
        return cands[-1]
    p = Path(spec)
    if p.is_dir():
        p = p / "checkpoints" / "last.ckpt"
    if not p.is_file():
        raise FileNotFoundError(f"ckpt_path: {spec} is neither a checkpoint file nor a run directory with checkpoints/last.ckpt")
    return p


def redirect_outputs(cfg: DictConfig, run_dir: Path) -> None:
    """Point ``paths.output_dir`` (and so checkpoints, TensorBoard and results) at ``run_dir``."""
    with open_dict(cfg):
        cfg.paths.output_dir = str(run_dir)


def results_table(results: dict[str, Any]) -> str:
    """A small text table of AR@1 / AR@1% per descriptor."""
    lines = [f"{'descriptor':<10} {'AR@1':>7} {'AR@1%':>7} {'pairs':>6} {'queries':>8}"]
    for name, r in results.items():
        lines.append(f"{name:<10} {r.ar1:7.2f} {r.ar1p:7.2f} {r.num_pairs:6d} {r.num_queries:8d}")
    return "\n".join(lines)
