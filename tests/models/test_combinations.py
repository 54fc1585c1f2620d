"""Output shapes and dimensions for every modality x pooling x fusion combination of the configs."""

from __future__ import annotations

import itertools

import hydra
import pytest
import torch
from hydra import compose, initialize_config_dir

from tinydata import CONF
from minklocpp.data.batch import Batch

POOLINGS = ["gem", "mac", "spoc", "netvlad", "netvlad_cg"]
FUSIONS = ["concat", "concat_fc", "concat_mlp", "add", "add_fc", "add_mlp"]


def _batch(b: int = 3) -> Batch:
    g = torch.Generator().manual_seed(0)
    coords = []
    for i in range(b):
        c = torch.unique(torch.randint(-12, 12, (150, 3), generator=g), dim=0)
        coords.append(torch.cat([torch.full((c.shape[0], 1), i), c], 1))
    coords = torch.cat(coords).int()
    return Batch(
        coords,
        torch.ones(coords.shape[0], 1),
        torch.rand(b, 3, 32, 48, generator=g),
        torch.zeros(b, 2, dtype=torch.float64),
        torch.arange(b),
    )


def _net(overrides: list[str]):
    with initialize_config_dir(version_base="1.3", config_dir=str(CONF)):
        cfg = compose("train", overrides=overrides + ["data=oxford", "data.root=/x"])
    return hydra.utils.instantiate(cfg.model), cfg


@pytest.mark.parametrize("modality,pooling", list(itertools.product(["cloud", "image"], POOLINGS)))
def test_single_modality_shapes(modality, pooling):
    net, cfg = _net([f"modality={modality}", f"{modality}_pooling={pooling}"])
    net.train()
    d = net(_batch())
    assert d.fused is None
    own, other = (d.cloud, d.image) if modality == "cloud" else (d.image, d.cloud)
    assert other is None and own.shape == (3, 256) and torch.isfinite(own).all()
    assert net.descriptor_dims == {modality: 256}


@pytest.mark.parametrize(
    "fusion,cloud_pooling,image_pooling", [(f, "gem", "gem") for f in FUSIONS] + [("concat", p, p) for p in POOLINGS]
)
def test_multimodal_shapes(fusion, cloud_pooling, image_pooling):
    net, _ = _net([f"fusion={fusion}", f"cloud_pooling={cloud_pooling}", f"image_pooling={image_pooling}"])
    net.train()
    d = net(_batch())
    assert d.cloud.shape == (3, 128) and d.image.shape == (3, 128)
    fused_dim = 256 if fusion.startswith("concat") else 128
    assert d.fused.shape == (3, fused_dim) and net.descriptor_dims["fused"] == fused_dim
    if fusion in ("concat", "add"):
        expect = torch.cat([d.cloud, d.image], 1) if fusion == "concat" else d.cloud + d.image
        torch.testing.assert_close(d.fused, expect)
