"""Embed the database of an evaluation set with a trained model and save a place index."""

from __future__ import annotations

import logging
from pathlib import Path

import hydra
import numpy as np
import torch
from omegaconf import DictConfig
from tqdm import tqdm

from minklocpp.data.input_pipeline import InputPipeline
from minklocpp.io import OutputFolderError, check_output_folder
from minklocpp.localization.index import INDEX_KIND, PIPELINE_KEY, PlaceIndex
from minklocpp.tasks.launch import Launch
from minklocpp.localization.localizer import index_cloud_stats, model_fingerprint, model_outputs
from minklocpp.localization.probe import record_probe
from minklocpp.tasks.common import load_for_evaluation

log = logging.getLogger(__name__)


@torch.no_grad()
def build_index(cfg: DictConfig) -> Path:
    """Write ``cfg.out`` (new, empty, or a place index the suite wrote: :func:`minklocpp.io.check_output_folder`,
    checked before the model is read); returns its path."""
    launch = Launch.start(cfg).check()
    out = Path(cfg.out)
    if any(out.absolute() == f.absolute() for f in launch.folders()):
        raise OutputFolderError(f"out={out}: is this command's run directory; give the place index a folder of its own")
    check_output_folder(out, INDEX_KIND, "out")
    launch.record()
    ckpt, net, _, dm = load_for_evaluation(cfg)
    dm.prepare_data()
    dm.setup("test")  # the pre-flight then checks the evaluation sets only, not the training tuples
    if cfg.index_set not in dm.layouts:
        raise ValueError(f"index_set={cfg.index_set}: this dataset has the evaluation sets {sorted(dm.layouts)}")
    layout = dm.layouts[cfg.index_set]
    db = np.flatnonzero(~layout.is_query)
    if db.size == 0:
        raise ValueError(f"index_set={cfg.index_set}: the database is empty")
    vectors: dict[str, list[np.ndarray]] = {}
    for batch in tqdm(dm.element_dataloader(cfg.index_set, "database"), desc="embedding the database"):
        for name, v in net(batch).as_dict().items():
            if v is not None:
                vectors.setdefault(name, []).append(v.float().numpy())
    runs = [Path(layout.rel_path[i]).parent.parent.name for i in db]
    index_type = hydra.utils.instantiate(cfg.index)
    pipeline = InputPipeline.of_datamodule(dm)  # what the database went through: queries will too
    meta = {
        "model_fingerprint": model_fingerprint(net),
        "checkpoint": str(ckpt.resolve()),
        "dataset": cfg.data.name,
        "set": cfg.index_set,
        PIPELINE_KEY: pipeline.to_dict(),
        "cloud_root": str(Path(dm.files.cloud_root).resolve()),
    }
    if dm.use_cloud:  # what a query submap must look like (localize.py refuses others, e.g. a float32 file)
        meta["cloud"] = index_cloud_stats([Path(dm.files.cloud_root) / layout.rel_path[i] for i in db], dm.num_points)
    vecs = {k: np.concatenate(v) for k, v in vectors.items()}
    for name, v in vecs.items():  # a diverged checkpoint: refused here, naming it, before anything is written
        bad = ~np.isfinite(v).all(axis=1)
        if bad.any():
            first = layout.rel_path[db[int(np.flatnonzero(bad)[0])]]
            raise ValueError(
                f"ckpt_path: {ckpt}: the '{name}' descriptors of {int(bad.sum())} of {len(v)} database places "
                "are not finite "
                f"(NaN or inf; the first: {first}); no index was written"
            )
    # the model's answer to the probe query: an ONNX export must reproduce it to be used with this index
    try:
        meta["probe"] = record_probe(
            lambda c, i: model_outputs(net, pipeline, c, i), set(net.descriptor_dims), pipeline.max_points
        )
    except ValueError as e:
        raise ValueError(f"ckpt_path: {ckpt}: {e}; no index was written") from e
    index = PlaceIndex.build(vecs, layout.position[db], runs, [layout.rel_path[i] for i in db], index_type, meta)
    out = index.save(cfg.out)
    print(
        f"place index of {len(index)} places ({', '.join(f'{k}: {d}-d' for k, d in index.meta['dims'].items())}, "
        f"{index.meta['index_type']['type']}) written to {out.resolve()}"
    )
    return out
