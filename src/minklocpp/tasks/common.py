"""Pieces shared by the entry points: building the objects of a composed config, resolving
checkpoints, printing result tables."""

from __future__ import annotations

import logging
import os
from pathlib import Path
from typing import Any

import lightning as L
import torch
from omegaconf import DictConfig, OmegaConf, open_dict

from minklocpp.checkpoints import CheckpointMeta, build_network, load_network, selected_in_run
from minklocpp.data.input_pipeline import InputPipeline
from minklocpp.reporting.runs import Run
from minklocpp.run_dir import RunDir
from minklocpp.tasks.instantiate import build
from minklocpp.tasks.overrides import command_line_keys
from minklocpp.training.checkpoint_guard import name_checkpoints
from minklocpp.training.loader_workers import SpareCoreWorker
from minklocpp.training.threads import AdaptiveThreads, apply_threads

log = logging.getLogger(__name__)


def setup_runtime(cfg: DictConfig) -> None:
    """Seed everything, set the torch thread count (``threads``: null, an int, or auto: the cores other
    processes leave free, :mod:`minklocpp.training.threads`), quieten chatty third-party loggers."""
    logging.getLogger("faiss.loader").setLevel(logging.WARNING)
    apply_threads(cfg.get("threads") or None)
    L.seed_everything(int(cfg.seed), workers=True, verbose=False)


def build_datamodule(cfg: DictConfig) -> L.LightningDataModule:
    """The benchmark of ``cfg.data`` and its data module (a bad argument: a ConfigError naming its full key)."""
    return build(cfg, "data.loader", benchmark=build(cfg, "data.benchmark"), name=cfg.data.name)


def build_loss(cfg: DictConfig) -> Any:
    """The loss of ``cfg.loss`` (a bad weight or margin: a ConfigError naming its full key)."""
    return build(cfg, "loss")


def run_datamodule(run: Run, **loader_overrides: Any) -> L.LightningDataModule:
    """The data module of a finished run (same dataset, transforms and evaluation sets), set up;
    ``loader_overrides`` replace keys of its ``data.loader``."""
    cfg = run.config.copy()
    with open_dict(cfg):
        for k, v in loader_overrides.items():
            cfg.data.loader[k] = v
    dm = build_datamodule(cfg)
    dm.setup()
    return dm


def build_module(cfg: DictConfig) -> L.LightningModule:
    """Network (built by the checkpoint contract, :func:`minklocpp.checkpoints.build_network`), loss,
    optimiser and scheduler wrapped in the LightningModule of ``cfg.module``, with the model, modality and
    input configs every checkpoint of it will store."""
    warn_fine_tuning_rate_from_scratch(cfg)
    model_config = OmegaConf.to_container(cfg.model, resolve=True)
    net = build_network(model_config, "model")
    optimizer = build(cfg, "optimizer")
    scheduler = build(cfg, "scheduler") if cfg.get("scheduler") else None
    return build(
        cfg,
        "module",
        net=net,
        loss=build_loss(cfg),
        optimizer=optimizer,
        scheduler=scheduler,
        model_config=model_config,
        modality_config=OmegaConf.to_container(cfg.modality, resolve=True),
        input_config=input_config(cfg),
    )


def load_for_evaluation(cfg: DictConfig) -> tuple[Path, torch.nn.Module, CheckpointMeta, L.LightningDataModule]:
    """The checkpoint ``cfg.ckpt_path`` selects (a run directory: the one its training selected), its network
    and :class:`CheckpointMeta`, and the data module of ``cfg.data`` fed as the model was trained: the
    checkpoint's modality and input pipeline replace those of ``cfg`` (keys given on the command line win)."""
    path = selected_checkpoint(str(cfg.ckpt_path), cfg.paths.log_dir, "train")
    setup_runtime(cfg)
    net, meta = load_network(path)
    if meta.modality_config:
        with open_dict(cfg):
            cfg.modality = OmegaConf.create(meta.modality_config)
    apply_checkpoint_inputs(cfg, meta, str(path))
    return path, net, meta, build_datamodule(cfg)


def warn_fine_tuning_rate_from_scratch(cfg: DictConfig) -> None:
    """Warn when the image branch starts from random weights (``model.image.weights`` null) but gets a
    fine-tuning learning rate: a tenth of the rest of the network's or less (the paper's 1e-4 against 1e-3,
    meant for ImageNet weights). The CPU presets' 1e-3 against 3e-3 is a from-scratch rate (docs/learning.md)."""
    image = cfg.model.get("image") if cfg.get("model") else None
    if not (cfg.get("modality") and cfg.modality.get("use_image")) or image is None or image.get("weights") is not None:
        return
    image_lr = (cfg.get("module") or {}).get("lr_overrides", {}).get("image")
    base_lr = (cfg.get("optimizer") or {}).get("lr")
    if image_lr is not None and base_lr is not None and float(image_lr) <= 0.1 * float(base_lr) * (1 + 1e-9):
        log.warning(
            "model.image.weights is null, so the image branch starts from random weights, but "
            "module.lr_overrides.image=%g is a tenth of optimizer.lr=%g or less (a fine-tuning rate for ImageNet "
            "weights); "
            "from scratch, set module.lr_overrides.image=%g or give model.image.weights=<resnet18.pth>",
            float(image_lr),
            float(base_lr),
            float(base_lr),
        )


def _plain(value: Any) -> Any:
    return OmegaConf.to_container(value, resolve=True) if OmegaConf.is_config(value) else value


def input_config(cfg: DictConfig) -> dict[str, Any]:
    """The evaluation-time input pipeline of ``cfg.data.loader`` (:class:`InputPipeline`, as every checkpoint
    stores it): points kept, voxel size or quantiser, image size, the stored points and the inputs used."""
    return InputPipeline.from_loader(lambda path: _plain(OmegaConf.select(cfg, f"data.loader.{path}"))).to_dict()


def apply_checkpoint_inputs(cfg: DictConfig, meta: CheckpointMeta, source: str = "the checkpoint") -> None:
    """Evaluate a model with the input pipeline it was trained with (points, voxel size or quantiser, image
    size: :data:`minklocpp.data.input_pipeline.MODEL_FACTS`), except for keys given on the command line.
    Checkpoints from before this was stored keep ``cfg``; ``source`` names the checkpoint in messages."""
    if not meta.input_config:
        log.warning("the checkpoint stores no input pipeline; using data.loader of this config as it is")
        return
    stored = InputPipeline.from_dict(meta.input_config, f"{source}: input_config")  # only the suite's quantisers
    given = command_line_keys()
    applied = []
    with open_dict(cfg):
        for path, value in stored.loader_values().items():
            key = f"data.loader.{path}"
            # the evaluation image size follows the training one unless either is given
            if key in given or (
                path.startswith("eval_image_transform.") and "data.loader.train_image_transform.size" in given
            ):
                continue
            OmegaConf.update(cfg, key, value, merge=False)
            applied.append(f"{key}={value}")
    seed = subsample_seed(meta.input_config, Path(source))
    if cfg.data.loader.get("max_points") is not None and seed is not None and "data.loader.seed" not in given:
        # which max_points of the stored points a submap keeps: the run's own test drew them with its seed
        OmegaConf.update(cfg, "data.loader.seed", seed, merge=False)
        applied.append(f"data.loader.seed={seed}")
    if applied:
        log.info("input pipeline of the checkpoint: %s (override on the command line to change)", ", ".join(applied))


def subsample_seed(stored: dict, ckpt: Path) -> int | None:
    """The seed the checkpoint's run drew its evaluation subsets of ``max_points`` with: the stored pipeline's,
    else (a checkpoint from before the pipeline recorded it) the ``data.loader.seed`` of the run directory the
    checkpoint is in (``<run>/checkpoints/<file>``); None when neither says."""
    if "seed" in stored:
        return int(stored["seed"])
    config = ckpt.parent.parent / RunDir.CONFIG
    if ckpt.parent.name != RunDir.CHECKPOINTS or not config.is_file():
        return None
    try:
        value = OmegaConf.select(OmegaConf.load(config), "data.loader.seed")
    except Exception:  # noqa: BLE001 - an interpolation the run's config cannot resolve outside its app
        return None
    return int(value) if isinstance(value, int) and not isinstance(value, bool) else None


def build_callbacks(cfg: DictConfig) -> list[L.Callback]:
    callbacks = [build(cfg, f"callbacks.{name}") for name, c in (cfg.get("callbacks") or {}).items() if c is not None]
    if str(cfg.get("threads")).lower() == "auto":  # follow the free cores during training too
        callbacks.append(AdaptiveThreads())
    if str(OmegaConf.select(cfg, "data.loader.num_workers")).lower() == "auto":  # a worker while a core is spare
        callbacks.append(SpareCoreWorker())
    name_checkpoints(callbacks)
    return callbacks


def build_logger(cfg: DictConfig) -> Any:
    return build(cfg, "logger") if cfg.get("logger") else False


def find_checkpoint(spec: str, log_dir: str | os.PathLike, task_name: str = "train") -> Path:
    """``last`` -> the newest ``checkpoints/last.ckpt`` under ``<log_dir>/<task>/``; a run
    directory -> its ``checkpoints/last.ckpt`` (see :func:`selected_checkpoint` to evaluate, and
    :mod:`minklocpp.tasks.resume` for resuming, which skips finished runs); a file -> itself."""
    if spec == "last":
        cands = sorted(Path(log_dir, task_name).glob("**/" + RunDir.LAST), key=lambda p: p.stat().st_mtime)
        if not cands:
            raise FileNotFoundError(f"ckpt_path=last: no {RunDir.LAST} under {Path(log_dir, task_name)}")
        return cands[-1]
    p = Path(spec)
    if p.is_dir():
        p = p / RunDir.LAST
    if not p.is_file():
        raise FileNotFoundError(
            f"ckpt_path: {spec} is neither a checkpoint file nor a run directory with {RunDir.LAST}"
        )
    return p


def selected_checkpoint(spec: str, log_dir: str | os.PathLike, task_name: str = "train") -> Path:
    """Like :func:`find_checkpoint`, but a run directory (or ``last``) gives the checkpoint its training
    selected on validation (``checkpoints/selection.json``, else the callback state of ``last.ckpt``, else
    the checkpoint file names: see :func:`minklocpp.checkpoints.selected_in_run`), else ``last.ckpt``."""
    if spec != "last" and not Path(spec).is_dir():
        return find_checkpoint(spec, log_dir, task_name)
    run_dir = Path(spec) if spec != "last" else find_checkpoint(spec, log_dir, task_name).parent.parent
    return selected_in_run(run_dir)


def results_table(results: dict[str, Any]) -> str:
    """A small text table of AR@1 / AR@1% per descriptor."""
    lines = [f"{'descriptor':<10} {'AR@1':>7} {'AR@1%':>7} {'pairs':>6} {'queries':>8}"]
    for name, r in results.items():
        lines.append(f"{name:<10} {r.ar1:7.2f} {r.ar1p:7.2f} {r.num_pairs:6d} {r.num_queries:8d}")
    return "\n".join(lines)
