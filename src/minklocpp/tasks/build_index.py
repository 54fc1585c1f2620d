"""Embed the database of an evaluation set with a trained model and save a place index."""

from __future__ import annotations

import logging
from pathlib import Path

import hydra
import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf, open_dict
from tqdm import tqdm

from minklocpp.localization.index import PlaceIndex
from minklocpp.localization.localizer import index_cloud_stats, model_fingerprint
from minklocpp.tasks.common import apply_checkpoint_inputs, build_datamodule, selected_checkpoint, setup_runtime
from minklocpp.tasks.evaluate import load_checkpoint_module

log = logging.getLogger(__name__)


@torch.no_grad()
def build_index(cfg: DictConfig) -> Path:
    """Write ``cfg.out``; returns its path."""
    ckpt = selected_checkpoint(str(cfg.ckpt_path), cfg.paths.log_dir, "train")
    setup_runtime(cfg)
    module, meta = load_checkpoint_module(ckpt, torch.nn.Identity(), None, cfg.data.name)
    if meta.get("modality_config"):
        with open_dict(cfg):
            cfg.modality = OmegaConf.create(meta["modality_config"])
    apply_checkpoint_inputs(cfg, meta)
    dm = build_datamodule(cfg)
    dm.prepare_data()
    dm.setup("test")  # the pre-flight then checks the evaluation sets only, not the training tuples
    if cfg.index_set not in dm.layouts:
        raise ValueError(f"index_set={cfg.index_set}: this dataset has the evaluation sets {sorted(dm.layouts)}")
    layout = dm.layouts[cfg.index_set]
    db = np.flatnonzero(~layout.is_query)
    if db.size == 0:
        raise ValueError(f"index_set={cfg.index_set}: the database is empty")
    net = module.net.eval()
    vectors: dict[str, list[np.ndarray]] = {}
    for batch in tqdm(dm.element_dataloader(cfg.index_set, "database"), desc="embedding the database"):
        for name, v in net(batch).as_dict().items():
            if v is not None:
                vectors.setdefault(name, []).append(v.float().numpy())
    runs = [Path(layout.rel_path[i]).parent.parent.name for i in db]
    index_type = hydra.utils.instantiate(cfg.index)
    size = dm.eval_image_transform.size
    meta = {"model_fingerprint": model_fingerprint(net), "checkpoint": str(ckpt.resolve()), "dataset": cfg.data.name, "set": cfg.index_set,
            "pipeline": {"quantization_step": dm.quantization_step, "max_points": dm.max_points, "image_size": list(size) if size else None, "seed": dm.seed}}
    if dm.use_cloud:  # what a query submap must look like (localize.py refuses others, e.g. a float32 file)
        meta["cloud"] = index_cloud_stats([Path(dm.files.cloud_root) / layout.rel_path[i] for i in db], dm.num_points)
    index = PlaceIndex.build({k: np.concatenate(v) for k, v in vectors.items()}, layout.position[db], runs, [layout.rel_path[i] for i in db], index_type, meta)
    out = index.save(cfg.out)
    print(f"place index of {len(index)} places ({', '.join(f'{k}: {d}-d' for k, d in index.meta['dims'].items())}, "
          f"{index.meta['index_type']['type']}) written to {out.resolve()}")
    return out
