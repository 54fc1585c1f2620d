"""Modality dropout (model.modality_dropout): what it hides from the fused descriptor, and from which gradients."""

from __future__ import annotations

import hydra
import pytest
import torch
from hydra import compose, initialize_config_dir

from tinydata import CONF
from minklocpp.models.modality_dropout import ModalityDropout
from minklocpp.checkpoints import build_network
from test_combinations import _batch


def _descriptors(b: int = 400) -> tuple[torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(1)
    return torch.rand(b, 4, generator=g) + 0.5, torch.rand(b, 3, generator=g) + 0.5


def test_rows_are_dropped_at_the_rate_one_modality_at_a_time():
    cloud, image = _descriptors()
    drop = ModalityDropout(rate=0.6, modalities=["cloud", "image"]).train()
    torch.manual_seed(0)
    c, i = drop(cloud, image)
    lost_cloud = (c == 0).all(1)
    lost_image = (i == 0).all(1)
    assert not (lost_cloud & lost_image).any(), "a sample keeps at least one modality"
    # kept rows are untouched, dropped rows are exactly zero
    torch.testing.assert_close(c[~lost_cloud], cloud[~lost_cloud])
    torch.testing.assert_close(i[~lost_image], image[~lost_image])
    rate = float((lost_cloud | lost_image).float().mean())
    assert abs(rate - 0.6) < 0.08, rate  # 400 draws: SD 0.025
    assert lost_cloud.sum() > 80 and lost_image.sum() > 80  # both modalities are dropped


def test_only_the_named_modality_is_dropped_and_eval_is_the_identity():
    cloud, image = _descriptors()
    drop = ModalityDropout(rate=0.5, modalities=["image"]).train()
    c, i = drop(cloud, image)
    assert torch.equal(c, cloud) and (i == 0).all(1).any()
    drop.eval()
    c, i = drop(cloud, image)
    assert torch.equal(c, cloud) and torch.equal(i, image)


def test_a_dropped_branch_gets_no_gradient_from_the_fused_term():
    """Per sample: the fused term's gradient to a branch's descriptor is zero exactly on its dropped rows."""
    cloud, image = (t.clone().requires_grad_(True) for t in _descriptors(64))
    drop = ModalityDropout(rate=0.9, modalities=["cloud"]).train()
    torch.manual_seed(3)
    c, i = drop(cloud, image)
    fused = torch.cat([c, i], 1)
    (fused**2).sum().backward()
    dropped = (c == 0).all(1)
    assert dropped.sum() > 40
    assert (cloud.grad[dropped] == 0).all() and (cloud.grad[~dropped] != 0).all()
    assert (image.grad != 0).all()


@pytest.mark.parametrize(
    "rate,modalities", [(1.0, ["cloud"]), (-0.1, ["cloud"]), (0.5, []), (0.5, ["lidar"]), (0.5, ["image", "image"])]
)
def test_bad_arguments_name_the_argument(rate, modalities):
    with pytest.raises(ValueError, match="rate|modalities"):
        ModalityDropout(rate=rate, modalities=modalities)


def _cfg(overrides: list[str]):
    with initialize_config_dir(version_base="1.3", config_dir=str(CONF)):
        return compose("train", overrides=overrides + ["data=oxford", "data.root=/x"])


def test_the_config_group_builds_it_and_the_branch_descriptors_are_untouched():
    cfg = _cfg(["modality_dropout=either"])
    net = hydra.utils.instantiate(cfg.model)
    assert isinstance(net.modality_dropout, ModalityDropout) and net.modality_dropout.rate == pytest.approx(0.667)
    net.train()
    torch.manual_seed(0)
    d = net(_batch(6))
    assert d.cloud.abs().sum(1).min() > 0 and d.image.abs().sum(1).min() > 0  # own descriptors keep every row
    # the fused rows are the concatenation of the kept parts
    halves = d.fused[:, :128], d.fused[:, 128:]
    for part, own in zip(halves, (d.cloud, d.image)):
        kept = part.abs().sum(1) > 0
        torch.testing.assert_close(part[kept], own[kept])
    assert hydra.utils.instantiate(_cfg([]).model).modality_dropout is None


def test_a_checkpoints_model_config_with_it_rebuilds():
    from omegaconf import OmegaConf

    plain = OmegaConf.to_container(_cfg(["modality_dropout=image"]).model, resolve=True)
    net = build_network(plain)
    assert net.modality_dropout.modalities == ("image",)


def test_a_single_modality_model_refuses_it():
    from minklocpp.tasks.config_checks import ConfigError, check_unused_choices

    overrides = ["modality=cloud", "modality_dropout=either"]
    with pytest.raises(ConfigError, match="modality_dropout=either has no effect"):
        check_unused_choices(_cfg(overrides), overrides)
    with pytest.raises(Exception, match="model.modality_dropout needs both branches"):
        hydra.utils.instantiate(_cfg(overrides).model)
