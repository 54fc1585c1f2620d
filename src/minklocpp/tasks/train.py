"""Train, then test the best checkpoint (validation-selected)."""

from __future__ import annotations

import logging
from pathlib import Path

import hydra
from omegaconf import DictConfig, OmegaConf

from minklocpp.tasks.common import (
    build_callbacks,
    build_datamodule,
    build_logger,
    build_module,
    find_checkpoint,
    redirect_outputs,
    results_table,
    setup_runtime,
)

log = logging.getLogger(__name__)


def train(cfg: DictConfig) -> float | None:
    """Fit and test; returns ``cfg.optimized_metric`` (for sweeps), or None if it was not logged."""
    ckpt = None
    if cfg.get("ckpt_path"):
        ckpt = find_checkpoint(str(cfg.ckpt_path), cfg.paths.log_dir, cfg.task_name)
        run_dir = ckpt.parent.parent
        redirect_outputs(cfg, run_dir)
        log.info("resuming %s from %s", run_dir, ckpt)
    setup_runtime(cfg)
    datamodule = build_datamodule(cfg)
    module = build_module(cfg)
    trainer = hydra.utils.instantiate(cfg.trainer, callbacks=build_callbacks(cfg), logger=build_logger(cfg))
    if trainer.logger:
        trainer.logger.log_hyperparams(_flat_hparams(cfg))
    trainer.fit(module, datamodule=datamodule, ckpt_path=str(ckpt) if ckpt else None)

    value = trainer.callback_metrics.get(cfg.optimized_metric)
    value = float(value) if value is not None else None
    if cfg.get("test"):
        best = trainer.checkpoint_callback.best_model_path if trainer.checkpoint_callback else ""
        trainer.test(module, datamodule=datamodule, ckpt_path=best or None)
        if not trainer.is_global_zero:
            return value
        out = Path(cfg.paths.output_dir)
        print("\nTest set (" + datamodule.name + "), checkpoint: " + (best or "final weights"))
        print(results_table(module.last_results))
        print(f"\nrun directory: {out.resolve()}\nTensorBoard:   tensorboard --logdir {out.resolve()}")
    return value


def _flat_hparams(cfg: DictConfig) -> dict:
    """Hyperparameters worth comparing across runs, flattened for TensorBoard's HPARAMS tab."""
    full = OmegaConf.to_container(cfg, resolve=True)
    container = {k: full.get(k) for k in ("data", "model", "loss", "optimizer", "scheduler", "modality", "seed")}
    flat: dict = {}

    def walk(prefix: str, node: object) -> None:
        if isinstance(node, dict):
            for k, v in node.items():
                walk(f"{prefix}.{k}" if prefix else str(k), v)
        elif isinstance(node, (int, float, str, bool)) or node is None:
            flat[prefix] = node if node is not None else "null"
        else:
            flat[prefix] = str(node)

    walk("", container)
    return flat
