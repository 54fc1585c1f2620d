"""Every option of every config group composes, and instantiates (models, losses, data specs)."""

from __future__ import annotations


import hydra
import pytest
import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from tinydata import CONF, REPO

SKIP_GROUPS = {"hydra", "pooling"}  # pooling files are reached through cloud_pooling / image_pooling
# groups that belong to another primary config than train.yaml
PRIMARY = {"index": ("index_build", ["ckpt_path=x.ckpt"]), "baseline": ("baseline", [])}


def _options():
    for group in sorted(p for p in CONF.iterdir() if p.is_dir() and p.name not in SKIP_GROUPS):
        for f in sorted(group.glob("*.yaml")):
            yield group.name, f.stem


def _compose(overrides: list[str], config: str = "train"):
    with initialize_config_dir(version_base="1.3", config_dir=str(CONF)):
        return compose(config, overrides=overrides, return_hydra_config=True)


def _resolve(cfg):
    """Make ${hydra:...} resolvable, then check that every interpolation outside the hydra node resolves."""
    from hydra.core.hydra_config import HydraConfig

    HydraConfig.instance().set_config(cfg)
    for key in cfg:
        if key != "hydra":
            node = cfg[key]  # accessing a value resolves it
            if OmegaConf.is_config(node):
                OmegaConf.to_container(node, resolve=True)
    return cfg


@pytest.mark.parametrize("group,option", list(_options()))
def test_every_option_composes_and_instantiates(group, option, tmp_path):
    extra = [f"paths.output_dir={tmp_path}", f"paths.data_dir={tmp_path}/data"]
    if group == "data":
        extra += [f"data.root={tmp_path}/raw"] if option != "synthetic" else []
    primary, more = PRIMARY.get(group, ("train", []))
    cfg = _resolve(_compose([f"{group}={option}"] + extra + more, primary))
    if group in {
        "model",
        "cloud_pooling",
        "image_pooling",
        "fusion",
        "modality",
        "cloud_block",
        "sparse_backend",
        "experiment",
    }:
        if group == "sparse_backend" and option == "spconv":
            pytest.importorskip("spconv")
        if group == "sparse_backend" and option == "fused_cpu":
            from minklocpp.sparse import fused_backend

            try:
                fused_backend.kernels()
            except RuntimeError as error:  # no AVX-512 CPU or no compiler here
                pytest.skip(str(error))
        net = hydra.utils.instantiate(cfg.model)
        assert sum(p.numel() for p in net.parameters()) > 0
    if group in {"loss", "modality", "experiment"}:
        hydra.utils.instantiate(cfg.loss)
    if group == "baseline":
        from minklocpp.tasks.baseline import build, grid_points

        assert build(cfg.baseline.descriptor, {}).modality in ("cloud", "image", "fused")
        for point in grid_points(cfg.baseline.grid):  # every setting of the tuning grid builds
            build(cfg.baseline.descriptor, point)
    if group in {"optimizer", "scheduler"}:
        opt = hydra.utils.instantiate(cfg.optimizer)(params=[torch.nn.Parameter(torch.zeros(1))])
        hydra.utils.instantiate(cfg.scheduler)(opt)
    if group == "data":
        hydra.utils.instantiate(cfg.data.benchmark)
    if group == "index":
        import numpy as np

        kind = hydra.utils.instantiate(cfg.index)
        assert kind.build(np.random.default_rng(0).standard_normal((200, 8)).astype("float32")).ntotal == 200
    if group in {"callbacks"}:
        [hydra.utils.instantiate(c) for c in cfg.callbacks.values() if c is not None]


@pytest.mark.parametrize("config", ["train", "eval", "prepare", "index_build"])
def test_primary_configs_compose(config, tmp_path):
    overrides = [f"paths.output_dir={tmp_path}"] + (["ckpt_path=x.ckpt"] if config in ("eval", "index_build") else [])
    _resolve(_compose(overrides, config))


def test_advertised_cli_lands_in_the_model():
    cfg = _compose(["fusion=add_mlp", "loss.alpha=0.2", "cloud_pooling=netvlad", "image_pooling=mac"])
    assert cfg.model.fusion._target_.endswith("AddFusion") and cfg.model.fusion.head._target_.endswith("MLPHead")
    assert cfg.loss.alpha == 0.2
    assert cfg.model.cloud.pooling._target_.endswith("NetVLAD") and cfg.model.cloud.pooling.feature_size == 128
    assert cfg.model.image.pooling._target_.endswith("MAC")


def test_single_modality_configs_use_k256():
    c = _compose(["modality=cloud"])
    assert c.model.image is None and c.model.fusion is None and c.model.cloud_dim == 256
    assert c.loss.alpha == 1.0 and c.callbacks.batch_size.limit == 256
    i = _compose(["modality=image", "image_pooling=netvlad"])
    assert i.model.cloud is None and i.model.image_dim == 256 and i.model.image.pooling.output_dim == 256


def _sweep_points(name: str) -> list[list[str]]:
    """Overrides for every value of every axis of a sweep file (the other axes at their first value)."""
    import yaml

    params = yaml.safe_load((REPO / "sweeps" / "sweep" / f"{name}.yaml").read_text())["hydra"]["sweeper"]["params"]
    axes = {k: str(v).split(",") for k, v in params.items()}
    first = {k: v[0] for k, v in axes.items()}
    return [[f"{a}={b}" for a, b in {**first, k: value}.items()] for k, values in axes.items() for value in values]


@pytest.mark.parametrize("name", sorted(p.stem for p in (REPO / "sweeps" / "sweep").glob("*.yaml")))
def test_every_sweep_point_composes(name, tmp_path):
    """Each table's sweep file, at every value of its axes, composes, resolves and builds its model."""
    searchpath = f"hydra.searchpath=[file://{REPO / 'sweeps'}]"
    for point in _sweep_points(name):
        cfg = _resolve(_compose([searchpath, f"+sweep={name}", f"paths.output_dir={tmp_path}"] + point))
        assert cfg.ablation.table
        assert sum(p.numel() for p in hydra.utils.instantiate(cfg.model).parameters()) > 0


def test_shortcut_preset_keeps_its_runs_apart_and_turns_the_shortcut_on():
    cfg = _compose(["preset=shortcut"])
    assert cfg.data.name == "synthetic_shortcut" and cfg.data.root.endswith("synthetic_shortcut")
    assert cfg.data.generator.image_shortcut is True
    assert cfg.data.loader.train_image_choices == 4 and cfg.trainer.max_epochs == 10
