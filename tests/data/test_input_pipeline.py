"""InputPipeline: one versioned schema, checked on load (the key and the file named), the unversioned dicts the
suite wrote before it still read (a checkpoint's input_config, a place index's pipeline, an export manifest of
version 1), and a query batch equal to a by-hand oracle of the evaluation loader's steps."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_dir
from torchvision.transforms import v2 as T

from minklocpp.data.input_pipeline import SCHEMA_VERSION, InputPipeline
from minklocpp.data.quantize import CylindricalQuantizer, spec_of
from minklocpp.localization.exported import MANIFEST, ExportedModel, read_manifest
from minklocpp.localization.index import PlaceIndex
from tinydata import CONF

CYLINDER = {
    "_target_": "minklocpp.data.quantize.CylindricalQuantizer",
    "radial_m": 0.5,
    "angular_deg": 1.0,
    "height_m": 0.25,
    "scale_m": 50.0,
}

# what the code before InputPipeline wrote, key for key (tasks/common.py INPUT_KEYS, tasks/build_index.py, and
# tasks/export.py's manifest of version 1, prose included)
OLD_CHECKPOINT = {"max_points": 2048, "quantization_step": 0.02, "quantizer": None, "image_size": [48, 64]}
OLD_INDEX = {"quantization_step": 0.02, "quantizer": CYLINDER, "max_points": 2048, "image_size": [48, 64], "seed": 42}
OLD_MANIFEST_PIPELINE = {
    "points": {
        "dtype": "float32",
        "shape": ["N", 3],
        "frame": "the training submaps' frame (PointNetVLAD: centred, ...)",
        "max_points": 2048,
        "subsample": "if N > max_points, keep a random subset ...",
        "quantization_step": 0.02,
        "quantizer": None,
        "quantize": "inside the graphs cloud / fused: ...",
    },
    "voxels": {"dtype": "int64", "shape": ["M", 3], "what": "the quantised points ..."},
    "image": {
        "dtype": "float32",
        "shape": [1, 3, "H", "W"],
        "size": [48, 64],
        "steps": "RGB uint8 (H, W, 3) -> ...",
        "mean": [0.485, 0.456, 0.406],
        "std": [0.229, 0.224, 0.225],
    },
    "batch": "one element per call (outputs are (1, D))",
}


def test_the_schema_round_trips_and_is_versioned():
    p = InputPipeline(0.02, 2048, (48, 64), 42, CylindricalQuantizer(), 4096, True, False)
    d = p.to_dict()
    assert d["version"] == SCHEMA_VERSION and d["quantizer"] == CYLINDER and d["image_size"] == [48, 64]
    assert json.loads(json.dumps(d)) == d  # plain JSON
    assert InputPipeline.from_dict(d, "f") == p
    assert p.quantizer == CYLINDER and isinstance(p.quantizer_fn, CylindricalQuantizer)


@pytest.mark.parametrize(
    "old, expect",
    [
        (OLD_CHECKPOINT, InputPipeline(0.02, 2048, (48, 64))),
        (OLD_INDEX, InputPipeline(0.02, 2048, (48, 64), 42, CYLINDER)),
        (OLD_MANIFEST_PIPELINE, InputPipeline(0.02, 2048, (48, 64))),
        ({"points": {"quantization_step": 0.01}}, InputPipeline(0.01)),
        ({"quantization_step": 0.01, "max_points": None, "image_size": None}, InputPipeline(0.01)),
    ],
)
def test_the_dicts_written_before_the_schema_still_read(old, expect):
    assert InputPipeline.from_dict(old, "old file") == expect


@pytest.mark.parametrize(
    "change, message",
    [
        ({"version": 2}, r"^f\.json: pipeline\.version: input pipeline version 2; this version reads 1"),
        ({"quantization_step": 0}, r"^f\.json: pipeline\.quantization_step: must be a number > 0, got 0$"),
        ({"max_points": 0}, r"^f\.json: pipeline\.max_points: must be an integer >= 1 or null, got 0$"),
        ({"image_size": [48]}, r"^f\.json: pipeline\.image_size: must be \[H, W\]"),
        ({"seed": "x"}, r"^f\.json: pipeline\.seed: must be an integer"),
        ({"use_image": "yes"}, r"^f\.json: pipeline\.use_image: must be true, false or null"),
        ({"quantizer": {"_target_": "os.system"}}, r"^f\.json: pipeline\.quantizer: 'os\.system' is not one of"),
        (
            {"image_std": [1, 1, 1]},
            r"^f\.json: pipeline\.image_std: is \[1, 1, 1\]; this version normalises images with "
            r"ImageNet's",
        ),
        ({"colour": "rgb"}, r"^f\.json: pipeline: unknown keys colour \(an input pipeline of version 1 has"),
        ({"seed": None}, None),  # deleted below: a missing key
    ],
)
def test_a_bad_pipeline_is_refused_naming_the_key_and_the_file(change, message):
    d = {**InputPipeline(0.02).to_dict(), **change}
    if message is None:
        del d["seed"]
        message = r"^f\.json: pipeline: no seed \("
    with pytest.raises(ValueError, match=message):
        InputPipeline.from_dict(d, "f.json: pipeline")


def test_an_unversioned_dict_with_an_unknown_key_or_no_step_is_refused():
    with pytest.raises(ValueError, match=r"^old: unknown keys colour in an unversioned input pipeline"):
        InputPipeline.from_dict({**OLD_CHECKPOINT, "colour": 1}, "old")
    with pytest.raises(ValueError, match=r"^old: no quantization_step"):
        InputPipeline.from_dict({"max_points": 10}, "old")
    with pytest.raises(ValueError, match=r"^old: the input pipeline must be a mapping, got list"):
        InputPipeline.from_dict([0.01], "old")


def _old_index(folder: Path, pipeline: dict) -> Path:
    vecs = {"cloud": np.random.default_rng(0).normal(size=(5, 4)).astype(np.float32)}
    idx = PlaceIndex.build(
        vecs, np.zeros((5, 2)), ["r"] * 5, [f"r/{i}.bin" for i in range(5)], meta={"pipeline": pipeline}
    )
    return idx.save(folder)


def test_a_place_index_of_the_old_format_loads_and_a_bad_one_is_refused_on_load(tmp_path):
    index = PlaceIndex.load(_old_index(tmp_path / "old", OLD_INDEX))
    assert index.pipeline == InputPipeline(0.02, 2048, (48, 64), 42, CYLINDER)
    bad = _old_index(tmp_path / "bad", {**OLD_INDEX, "max_points": -5})
    with pytest.raises(ValueError, match=rf"^{bad / 'meta.json'}: pipeline\.max_points: must be an integer >= 1"):
        PlaceIndex.load(bad)


def _manifest(folder: Path, version: int, pipeline: dict) -> Path:
    folder.mkdir(parents=True)
    manifest = {
        "manifest_version": version,
        "format": "onnx",
        "model_fingerprint": "0" * 64,
        "descriptor_dims": {"cloud": 8},
        "graphs": {"cloud": {"file": "cloud.onnx", "sha256": "0" * 64}},
        "input_pipeline": pipeline,
    }
    (folder / MANIFEST).write_text(json.dumps(manifest))
    return folder


def test_an_export_manifest_of_version_1_reads_and_a_bad_pipeline_is_refused(tmp_path):
    old = _manifest(tmp_path / "v1", 1, OLD_MANIFEST_PIPELINE)
    assert ExportedModel(read_manifest(old), {}, old).input_pipeline == InputPipeline(0.02, 2048, (48, 64))
    new = _manifest(tmp_path / "v2", 2, InputPipeline(0.02, 2048).to_dict())
    assert ExportedModel(read_manifest(new), {}, new).input_pipeline == InputPipeline(0.02, 2048)
    bad = _manifest(tmp_path / "bad", 2, {**InputPipeline(0.02).to_dict(), "image_size": "48x64"})
    with pytest.raises(ValueError, match=rf"^{bad / MANIFEST}: input_pipeline\.image_size: must be \[H, W\]"):
        read_manifest(bad)


def _oracle_voxels(points: np.ndarray, step: float) -> set[tuple[int, int, int]]:
    return {tuple(int(c) for c in np.floor(p.astype(np.float32) / np.float32(step))) for p in points}


def test_a_query_batch_equals_the_loader_steps_by_hand():
    rng = np.random.default_rng(3)
    cloud = rng.uniform(-1, 1, (500, 3))
    image = rng.integers(0, 256, (30, 40, 3), dtype=np.uint8)
    p = InputPipeline(0.1, 200, (12, 16), seed=5)
    batch = p.batch(cloud, image)
    kept = p.keep(cloud)
    assert kept.shape == (200, 3)
    rows = {tuple(r) for r in cloud.tolist()}
    assert all(tuple(r) in rows for r in kept.tolist())  # a subset of the points ...
    order = [int(np.flatnonzero((cloud == r).all(axis=1))[0]) for r in kept]
    assert order == sorted(order)  # ... in their original order
    coords = batch.coords.numpy()
    assert (coords[:, 0] == 0).all() and batch.feats.shape == (coords.shape[0], 1)
    got = {tuple(int(c) for c in r) for r in coords[:, 1:]}
    assert got == _oracle_voxels(kept, 0.1) and len(got) == coords.shape[0]  # unique voxels
    x = T.functional.resize(torch.from_numpy(image).permute(2, 0, 1), [12, 16], antialias=True).float() / 255
    mean, std = torch.tensor(p.image_mean)[:, None, None], torch.tensor(p.image_std)[:, None, None]
    assert torch.allclose(batch.images[0], (x - mean) / std, atol=1e-6)
    assert p.batch(cloud, None).images is None and p.batch(None, image).coords is None
    assert InputPipeline(0.1).keep(cloud) is cloud  # no max_points: every point


def test_another_quantiser_makes_its_own_cells():
    q = CylindricalQuantizer(radial_m=5.0, angular_deg=10.0, height_m=5.0, scale_m=50.0)
    cloud = np.random.default_rng(4).uniform(-1, 1, (300, 3))
    p = InputPipeline(0.01, quantizer=spec_of(q))
    assert {tuple(r) for r in p.voxels(cloud).tolist()} == {tuple(r) for r in q(cloud.astype(np.float32)).tolist()}


def test_the_loader_config_gives_the_pipeline_a_checkpoint_stores():
    from minklocpp.tasks.common import input_config

    with initialize_config_dir(version_base="1.3", config_dir=str(CONF)):
        cfg = compose("train", overrides=["preset=converged_round2", "modality=cloud"])
    stored = input_config(cfg)
    p = InputPipeline.from_dict(stored, "input_config")
    assert stored == p.to_dict() and p == InputPipeline(0.02, 1024, (48, 64), 42, None, 4096, True, False)
    assert p.loader_values() == {
        "max_points": 1024,
        "quantization_step": 0.02,
        "quantizer": None,
        "eval_image_transform.size": [48, 64],
    }
    cfg.data.loader.train_image_transform.size = [0, 64]  # the evaluation size follows it
    with pytest.raises(ValueError, match=r"^data\.loader\.eval_image_transform\.size: must be \[H, W\]"):
        input_config(cfg)


@pytest.mark.parametrize(
    "stored", [OLD_CHECKPOINT, InputPipeline(0.02, 2048, (48, 64), 42, None, 4096, True, True).to_dict()]
)
def test_evaluation_feeds_the_model_the_checkpoints_pipeline_old_or_new(stored):
    from minklocpp.checkpoints import CheckpointMeta
    from minklocpp.tasks.common import apply_checkpoint_inputs

    with initialize_config_dir(version_base="1.3", config_dir=str(CONF)):
        cfg = compose("eval", overrides=["ckpt_path=x"])
    apply_checkpoint_inputs(cfg, CheckpointMeta(input_config=stored), "run/last.ckpt")
    loader = cfg.data.loader
    assert (loader.max_points, loader.quantization_step, loader.quantizer) == (2048, 0.02, None)
    assert list(loader.eval_image_transform.size) == [48, 64]
    with pytest.raises(ValueError, match=r"^run/last\.ckpt: input_config\.quantization_step: must be a number > 0"):
        apply_checkpoint_inputs(
            cfg, CheckpointMeta(input_config={**stored, "quantization_step": -1.0}), "run/last.ckpt"
        )


def test_evaluation_draws_the_runs_point_subsets(tmp_path):
    """eval.py of a run reproduces the run's own test: with max_points, which points a submap keeps depends on
    the loader's seed (the run's seed), so the stored pipeline's seed is used, or for a checkpoint from before it
    was stored, the data.loader.seed of the run directory the checkpoint is in; without either, the config's."""
    from minklocpp.checkpoints import CheckpointMeta
    from minklocpp.tasks.common import apply_checkpoint_inputs

    def evaluated_seed(stored: dict, source: str) -> int:
        with initialize_config_dir(version_base="1.3", config_dir=str(CONF)):
            cfg = compose("eval", overrides=["ckpt_path=x"])
        apply_checkpoint_inputs(cfg, CheckpointMeta(input_config=stored), source)
        return cfg.data.loader.seed

    new = InputPipeline(0.02, 2048, (48, 64), 7, None, 4096, True, True).to_dict()
    assert evaluated_seed(new, "run/last.ckpt") == 7
    run = tmp_path / "run"
    (run / ".hydra").mkdir(parents=True)
    (run / ".hydra" / "config.yaml").write_text("seed: 3\ndata:\n  loader:\n    seed: ${seed}\n")
    assert evaluated_seed(OLD_CHECKPOINT, str(run / "checkpoints" / "epoch001.ckpt")) == 3
    with initialize_config_dir(version_base="1.3", config_dir=str(CONF)):
        default = compose("eval", overrides=["ckpt_path=x"]).data.loader.seed
    assert evaluated_seed(OLD_CHECKPOINT, str(tmp_path / "loose.ckpt")) == default
