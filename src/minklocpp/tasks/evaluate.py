"""Evaluate a checkpoint on any configured dataset with the PointNetVLAD protocol."""

from __future__ import annotations

import logging
from pathlib import Path

import hydra
import torch
from omegaconf import DictConfig, OmegaConf, open_dict

from minklocpp.tasks.common import build_datamodule, build_logger, find_checkpoint, results_table, setup_runtime
from minklocpp.training.module import PlaceRecognitionModule

log = logging.getLogger(__name__)


def load_checkpoint_module(path: Path, loss: torch.nn.Module, output_dir: str | None, dataset_name: str) -> tuple[PlaceRecognitionModule, dict]:
    """Rebuild the network from the model config stored in a training checkpoint and load its weights."""
    # a Lightning checkpoint written by this suite holds configs and optimizer state, not only tensors
    ckpt = torch.load(path, map_location="cpu", weights_only=False)
    meta = ckpt.get("minklocpp", {})
    if meta.get("model_config") is None:
        raise ValueError(f"ckpt_path: {path} was not written by minklocpp's train.py (no stored model config)")
    net = hydra.utils.instantiate(OmegaConf.create(meta["model_config"]))
    module = PlaceRecognitionModule(net, loss, optimizer=torch.optim.Adam, primary=meta.get("modality_config", {}).get("primary"),
                                    output_dir=output_dir, dataset_name=dataset_name)
    missing, unexpected = module.load_state_dict(ckpt["state_dict"], strict=False)
    if missing or unexpected:
        raise ValueError(f"ckpt_path: {path}: weights do not match the stored model config ({len(missing)} missing, {len(unexpected)} unexpected keys)")
    module.model_config, module.modality_config = meta["model_config"], meta.get("modality_config", {})
    return module, meta


def evaluate(cfg: DictConfig) -> dict:
    """Test ``cfg.ckpt_path`` on ``cfg.data`` (set ``eval_set``: test | val); writes results.json."""
    path = find_checkpoint(str(cfg.ckpt_path), cfg.paths.log_dir, "train")
    setup_runtime(cfg)
    ckpt_meta = torch.load(path, map_location="cpu", weights_only=False).get("minklocpp", {})
    modality = ckpt_meta.get("modality_config")
    if modality:
        with open_dict(cfg):
            cfg.modality = OmegaConf.create(modality)
    module, _ = load_checkpoint_module(path, hydra.utils.instantiate(cfg.loss), cfg.paths.output_dir, cfg.data.name)
    datamodule = build_datamodule(cfg)
    trainer = hydra.utils.instantiate(cfg.trainer, logger=build_logger(cfg), callbacks=[])
    module.checkpoint_path = str(path)
    trainer.test(module, datamodule=datamodule)
    print(f"\n{cfg.data.name} / {cfg.data.loader.test_set} set, checkpoint {path}")
    print(results_table(module.last_results))
    print(f"\nresults: {Path(cfg.paths.output_dir).resolve() / 'results.json'}")
    return {k: v.to_dict() for k, v in module.last_results.items()}
