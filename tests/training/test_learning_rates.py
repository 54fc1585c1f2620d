"""One key per learning rate: the image branch trains at ``module.lr_overrides.image`` in every model that has
one, and ``optimizer.lr`` governs the rest (none at all in an RGB-only model)."""

from __future__ import annotations

import functools

import hydra
import pytest
import torch
from hydra import compose, initialize_config_dir

from minklocpp.training.module import PlaceRecognitionModule
from tinydata import CONF


def _groups(*overrides: str) -> tuple[dict[str, tuple[int, float]], object]:
    """{group name: (parameters, lr)} of the optimiser the composed config builds, and the config."""
    with initialize_config_dir(version_base="1.3", config_dir=str(CONF)):
        cfg = compose("train", overrides=list(overrides))
    net = hydra.utils.instantiate(cfg.model)
    module = PlaceRecognitionModule(
        net,
        optimizer=functools.partial(torch.optim.Adam, lr=float(cfg.optimizer.lr)),
        lr_overrides=dict(cfg.module.lr_overrides),
    )
    opt = module.configure_optimizers()
    opt = opt["optimizer"] if isinstance(opt, dict) else opt
    return {g["name"]: (sum(p.numel() for p in g["params"]), g["lr"]) for g in opt.param_groups}, cfg


@pytest.mark.parametrize("preset", ["cpu", "paper"])
def test_rgb_only_trains_every_parameter_at_the_image_branch_rate(preset):
    groups, cfg = _groups("modality=image", f"preset={preset}")
    assert groups["default"][0] == 0  # optimizer.lr governs no parameter of an RGB-only model
    assert groups["image"][0] > 0 and groups["image"][1] == pytest.approx(cfg.module.lr_overrides.image)


def test_the_multimodal_image_branch_has_its_own_rate():
    groups, cfg = _groups("preset=cpu")
    assert groups["default"][0] > 0 and groups["default"][1] == pytest.approx(cfg.optimizer.lr)
    assert groups["image"][0] > 0 and groups["image"][1] == pytest.approx(cfg.module.lr_overrides.image)
    assert cfg.optimizer.lr != cfg.module.lr_overrides.image  # two rates, each with one key
