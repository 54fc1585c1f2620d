"""Evaluate a checkpoint on any configured dataset with the PointNetVLAD protocol."""

from __future__ import annotations

import logging

import hydra
import numpy as np
import torch
from tqdm import tqdm
from omegaconf import DictConfig

from minklocpp.evaluation.protocol import NonFiniteDescriptorsError
from minklocpp.evaluation.robustness import evaluate_corrupted
from minklocpp.heads import HEADS
from minklocpp.run_dir import RunDir
from minklocpp.tasks.launch import Launch
from minklocpp.tasks.common import build_logger, input_config, load_for_evaluation, results_table
from minklocpp.tasks.conditions import check_conditions
from minklocpp.tasks.protocols import check_protocols, run_protocols
from minklocpp.tasks.verify import build_verification, run_verification
from minklocpp.tasks.config_checks import check_eval_config
from minklocpp.training.checkpoint_guard import SafeCheckpointIO
from minklocpp.training.module import PlaceRecognitionModule

log = logging.getLogger(__name__)


def evaluate(cfg: DictConfig) -> dict:
    """Test ``cfg.ckpt_path`` on ``cfg.data`` (set ``eval_set``: test | val); writes results.json into its own
    run directory (``logs/eval/runs/<date>``), never into a training run's (:mod:`minklocpp.tasks.launch`)."""
    launch = Launch.start(cfg).check()
    # every config check (corruption names included) before the checkpoint or the data are read
    corruption_names = check_eval_config(cfg)
    launch.record()
    path, net, meta, datamodule = load_for_evaluation(cfg)
    check_protocols(cfg, list(datamodule.benchmark.files().eval_sets))  # eval.sets, eval.loop_closure
    check_conditions(cfg, datamodule)  # eval.protocol: the split by condition, before anything is embedded
    build_verification(cfg)  # eval.verify: its settings, before anything is embedded
    # evaluation only: no loss, no optimizer
    module = PlaceRecognitionModule(
        net,
        primary=meta.primary,
        output_dir=cfg.paths.output_dir,
        dataset_name=cfg.data.name,
        model_config=meta.model_config,
        modality_config=meta.modality_config,
        input_config=meta.input_config,
    )
    trainer = hydra.utils.instantiate(cfg.trainer, logger=build_logger(cfg), callbacks=[], plugins=[SafeCheckpointIO()])
    module.checkpoint_path = str(path)
    try:
        trainer.test(module, datamodule=datamodule)
    except NonFiniteDescriptorsError as e:  # a diverged checkpoint: refused before results.json is written
        raise NonFiniteDescriptorsError(f"ckpt_path: {path}: {e}; no results were written") from e
    print(f"\n{cfg.data.name} / {cfg.data.loader.test_set} set, checkpoint {path}")
    print(results_table(module.last_results))
    # what the test wrote into results.json is completed once: the input pipeline fed (the checkpoint's, with
    # the run's subsampling seed; Hydra's saved config shows the command line's), robustness, the protocols
    patch: dict = {"input_pipeline": input_config(cfg)}
    corruptions = select_corruptions(cfg, corruption_names)
    if corruptions:
        patch["robustness"] = run_robustness(module, datamodule, cfg.data.loader.test_set, corruptions)
        print("\nDegraded queries (clean database):")
        print(robustness_table(patch["robustness"]))
    patch.update(run_protocols(cfg, module, datamodule, trainer) or {})
    verify = run_verification(cfg, module.last_layout, module.last_descriptors, datamodule.files.cloud_root)
    if verify is not None:
        patch["verify"] = verify
    run = RunDir(cfg.paths.output_dir)
    if patch:
        run.patch_results(patch)
    print(f"\nresults: {(run / RunDir.RESULTS).resolve()}")
    return {k: v.to_dict() for k, v in module.last_results.items()}


def select_corruptions(cfg: DictConfig, names: list[str] | None = None) -> dict:
    """The corruptions named in ``eval.corruptions`` (``[all]`` for every one in ``eval.available``),
    checked by :func:`minklocpp.tasks.config_checks.check_eval_config` unless ``names`` were checked already."""
    names = check_eval_config(cfg) if names is None else names
    return {n: hydra.utils.instantiate(cfg.eval.available[n]) for n in names}


@torch.no_grad()
def run_robustness(
    module: PlaceRecognitionModule,
    datamodule,  # noqa: ANN001
    set_name: str,
    corruptions: dict,
) -> list[dict]:
    """Per corruption: re-embed the corrupted queries, evaluate against the clean database."""
    layout = datamodule.layouts[set_name]
    clean = module.last_descriptors
    if module.last_layout is not layout and len(module.last_layout) != len(layout):
        raise ValueError("robustness evaluation needs the full clean evaluation (no fast_dev_run / limit_test_batches)")
    net = module.net.eval()
    device = module.device
    rows = []
    for name, corruption in corruptions.items():
        descs: dict[str, list] = {}
        has_cloud, has_image = [], []
        for batch in tqdm(datamodule.element_dataloader(set_name, "queries", corruption), desc=name, leave=False):
            out = net(batch.to(device)).as_dict()
            for k, v in out.items():
                if v is not None:
                    descs.setdefault(k, []).append(v.float().cpu().numpy())
            n = batch.batch_size
            has_cloud.append(batch.has_cloud.numpy() if batch.has_cloud is not None else np.zeros(n, bool))
            has_image.append(batch.has_image.numpy() if batch.has_image is not None else np.zeros(n, bool))
        q = {k: np.concatenate(v) for k, v in descs.items()}
        res = evaluate_corrupted(layout, clean, q, np.concatenate(has_cloud), np.concatenate(has_image))
        rows.append(
            {"corruption": name, "description": corruption.describe(), **{k: r.to_dict() for k, r in res.items()}}
        )
    return rows


def robustness_table(rows: list[dict]) -> str:
    """Text table: AR@1 / AR@1% per corruption and descriptor (the fallback descriptor in brackets)."""
    names = [n for n in HEADS if any(n in r for r in rows)]
    lines = [f"{'corruption':<18}" + "".join(f"{n + ' AR@1 / AR@1%':>28}" for n in names)]
    for r in rows:
        cells = []
        for n in names:
            c = r.get(n) or {}
            if c.get("ar1") is None:
                cells.append(f"{'—':>28}")
            else:
                tag = f" [{c['used']}]" if c["used"] != n else ""
                cells.append(f"{c['ar1']:>12.2f} / {c['ar1p']:6.2f}{tag:>8}")
        lines.append(f"{r['corruption']:<18}" + "".join(cells))
    return "\n".join(lines)
