"""Training-free baselines with the PointNetVLAD protocol: tuned on the validation set, scored on the
evaluation set, written like any run (results.json, descriptors.npz); as in ``eval.py``, optionally with degraded
queries (``eval.corruptions``: results.json's ``robustness``) and revisits split by direction
(``eval/directions=split``: ``directions``)."""

from __future__ import annotations

import itertools
import json
import logging
from pathlib import Path
from typing import Any

import hydra
import numpy as np
from omegaconf import DictConfig, OmegaConf
from tqdm import tqdm

from minklocpp.baselines.base import Baseline
from minklocpp.data.datasets import Element, corruption_rng, element_key
from minklocpp.data.formats import read_cloud_bin, read_image
from minklocpp.data.layout import EvalLayout
from minklocpp.evaluation.protocol import RecallResult, evaluate
from minklocpp.evaluation.robustness import RobustResult
from minklocpp.run_dir import RunDir
from minklocpp.tasks.common import build_datamodule, setup_runtime
from minklocpp.tasks.conditions import check_conditions, run_conditions
from minklocpp.tasks.config_checks import check_eval_config
from minklocpp.tasks.evaluate import robustness_table, select_corruptions
from minklocpp.tasks.launch import Launch
from minklocpp.tasks.protocols import build_directions, run_directions

log = logging.getLogger(__name__)


class RawSet:
    """The raw inputs of an evaluation set, loaded once: full submaps (P, 3) and closest images (H, W, 3).

    Baselines see every stored point and the image at its stored size.
    """

    def __init__(self, datamodule: Any, name: str, use_cloud: bool, use_image: bool) -> None:
        self.layout: EvalLayout = datamodule.layouts[name]
        f = datamodule.files
        elements = [Element(p, (float(x[0]), float(x[1]))) for p, x in zip(self.layout.rel_path, self.layout.position)]
        self.clouds = self.images = None
        if use_cloud:
            self.clouds = [
                read_cloud_bin(Path(f.cloud_root) / e.rel_path, datamodule.num_points)
                for e in tqdm(elements, desc=f"{name}: clouds", unit="submap", leave=False)
            ]
        if use_image:
            lookup = datamodule._images
            self.images = [
                read_image(lookup.candidates(e)[0])
                for e in tqdm(elements, desc=f"{name}: images", unit="image", leave=False)
            ]

    def inputs(self, modality: str) -> list[Any]:
        """Per element: points, image, or (points, image) for a fused baseline."""
        if modality == "cloud":
            return self.clouds
        if modality == "image":
            return self.images
        return list(zip(self.clouds, self.images))


def describe_all(baseline: Baseline, raw: RawSet) -> np.ndarray:
    """(N, D) float32 descriptors of every element of ``raw``."""
    return np.stack([baseline.describe(x) for x in raw.inputs(baseline.modality)])


def score(baseline: Baseline, raw: RawSet, desc: np.ndarray | None = None) -> tuple[RecallResult, np.ndarray]:
    """The protocol's result of ``baseline`` on ``raw`` (its own ranking) and the descriptors."""
    desc = describe_all(baseline, raw) if desc is None else desc
    result = evaluate(raw.layout, desc, ranker=lambda db, q, k: baseline.rank(desc[q], desc[db], k))
    return result, desc


def corrupted_queries(baseline: Baseline, raw: RawSet, corruption: Any, seed: int) -> np.ndarray | None:
    """(Q, D) descriptors of ``raw``'s queries (``layout.is_query`` order) from inputs degraded by ``corruption``,
    each drawing from :func:`~minklocpp.data.datasets.corruption_rng` of ``seed`` and its submap, as ``eval.py``'s
    queries do; None when the corruption removes a sensor the baseline needs."""
    out = []
    for i in np.flatnonzero(raw.layout.is_query):
        pts = raw.clouds[i] if raw.clouds is not None else None
        img = raw.images[i] if raw.images is not None else None
        pts, img = corruption(pts, img, corruption_rng(seed, element_key(raw.layout.rel_path[i])))
        if (raw.clouds is not None and pts is None) or (raw.images is not None and img is None):
            return None
        out.append(baseline.describe({"cloud": pts, "image": img, "fused": (pts, img)}[baseline.modality]))
    return np.stack(out)


def robustness(baseline: Baseline, raw: RawSet, desc: np.ndarray, corruptions: dict[str, Any], seed: int) -> list[dict]:
    """Per corruption: the degraded queries against the clean database ``desc`` (N, D), ranked by the baseline;
    rows shaped like ``eval.py``'s (``{"corruption", "description", <head>: {ar1, ar1p, recall_at_n, used}}``)."""
    head = baseline.modality
    q_idx = np.flatnonzero(raw.layout.is_query)
    rows = []
    for name, corruption in corruptions.items():
        queries = corrupted_queries(baseline, raw, corruption, seed)
        if queries is None:
            res = RobustResult(None, None)
        else:
            mixed = desc.copy()
            mixed[q_idx] = queries
            result = evaluate(
                raw.layout,
                mixed,
                ranker=lambda db, q, k, m=mixed: baseline.rank(m[q], m[db], k),
                name=f"{head} (corrupted queries)",
            )
            res = RobustResult(result, head)
        rows.append({"corruption": name, "description": corruption.describe(), head: res.to_dict()})
    return rows


def grid_points(grid: DictConfig | dict | None) -> list[dict[str, Any]]:
    """Every combination of a ``{dotted key: [values]}`` grid ([{}] when empty)."""
    grid = OmegaConf.to_container(grid, resolve=True) if OmegaConf.is_config(grid) else dict(grid or {})
    for key, values in grid.items():
        if not isinstance(values, list) or not values:
            raise ValueError(f"baseline.grid.{key} must be a non-empty list of values, got {values!r}")
    keys = list(grid)
    return [dict(zip(keys, combo)) for combo in itertools.product(*(grid[k] for k in keys))]


def build(descriptor: DictConfig, point: dict[str, Any]) -> Baseline:
    """Instantiate ``descriptor`` with the grid ``point`` (dotted keys) applied."""
    node = OmegaConf.create(OmegaConf.to_container(descriptor, resolve=True))
    for key, value in point.items():
        if OmegaConf.select(node, key, default="__missing__") == "__missing__":
            raise ValueError(f"baseline.grid.{key}: not a parameter of {descriptor.get('_target_')}")
        OmegaConf.update(node, key, value, merge=False)
    return hydra.utils.instantiate(node, _convert_="object")


def run_baseline(cfg: DictConfig) -> dict[str, Any]:
    """Tune ``cfg.baseline`` on the validation set (if ``cfg.tune``), score it on ``cfg.eval_set``,
    write results.json and descriptors.npz into the run directory (new, or a baseline run's:
    :mod:`minklocpp.tasks.launch`). Returns results.json's content."""
    launch = Launch.start(cfg).check()
    corruption_names = check_eval_config(cfg)  # eval.corruptions and eval.directions, before any data is read
    build_directions(cfg)
    launch.record()
    setup_runtime(cfg)
    out = Path(cfg.paths.output_dir)
    probe = build(cfg.baseline.descriptor, {})
    use_cloud, use_image = probe.modality in ("cloud", "fused"), probe.modality in ("image", "fused")
    datamodule = build_datamodule(cfg)
    datamodule.prepare_data()
    datamodule.setup("test")
    if cfg.eval_set not in datamodule.layouts:
        raise ValueError(f"eval_set={cfg.eval_set}: the dataset has the evaluation sets {sorted(datamodule.layouts)}")
    check_conditions(cfg, datamodule, cfg.eval_set)  # eval.protocol: the split by condition, before any descriptor
    points = grid_points(cfg.baseline.get("grid")) if cfg.tune else [{}]
    tuning: list[dict[str, Any]] = []
    best: dict[str, Any] = {}
    if len(points) > 1:
        if "val" not in datamodule.layouts:
            raise ValueError("tune=true needs a validation set (this dataset has none); set tune=false")
        val = RawSet(datamodule, "val", use_cloud, use_image)
        for point in tqdm(points, desc=f"tuning on val ({len(points)} settings)", unit="setting"):
            res, _ = score(build(cfg.baseline.descriptor, point), val)
            tuning.append({"params": point, "val_ar1": res.ar1, "val_ar1p": res.ar1p})
        best = max(tuning, key=lambda t: (t["val_ar1"], t["val_ar1p"]))["params"]
    baseline = build(cfg.baseline.descriptor, best)
    raw = RawSet(datamodule, cfg.eval_set, use_cloud, use_image)
    result, desc = score(baseline, raw)
    head = probe.modality
    doc = {
        "dataset": cfg.data.name,
        "eval_set": cfg.eval_set,
        "checkpoint": None,
        "primary": head,
        "baseline": {
            "name": cfg.baseline.name,
            "target": cfg.baseline.descriptor._target_,
            "params": baseline.params(),
            "tuned_on": "val" if tuning else None,
            "tuning": tuning,
        },
        head: result.to_dict(),
    }
    conditions = run_conditions(
        cfg, raw.layout, {head: desc}, {head: lambda db, q, k: baseline.rank(desc[q], desc[db], k)}
    )
    if conditions is not None:  # eval.protocol (minklocpp.tasks.conditions)
        doc["conditions"] = conditions
    corruptions = select_corruptions(cfg, corruption_names)
    if corruptions:  # eval.corruptions: the queries' draws keyed as eval.py's (data.loader.seed, the submap)
        doc["robustness"] = robustness(baseline, raw, desc, corruptions, int(cfg.data.loader.seed))
        print("\nDegraded queries (clean database):\n" + robustness_table(doc["robustness"]))
    rankers = {head: lambda db, q, k: baseline.rank(desc[q], desc[db], k)}
    directions = run_directions(cfg, raw.layout, {head: desc}, rankers)
    if directions is not None:  # eval.directions
        doc["directions"] = directions
    layout = raw.layout
    run = RunDir(out)
    run.write_descriptors(
        {
            "run": layout.run,
            "is_query": layout.is_query,
            "position": layout.position,
            "rel_path": np.asarray(layout.rel_path, dtype=str),
            head: desc.astype(np.float32),
        }
    )
    run.write_results(doc)
    print(
        f"\n{cfg.data.name} / {cfg.eval_set} set, training-free baseline {cfg.baseline.name} ({head}): "
        f"AR@1 {result.ar1:.2f}  AR@1% {result.ar1p:.2f}  ({result.num_pairs} pairs, {result.num_queries} queries)"
    )
    print(f"parameters: {json.dumps(baseline.params())}" + (f" (best of {len(tuning)} on val)" if tuning else ""))
    print(f"results: {(run / RunDir.RESULTS).resolve()}")
    return doc
