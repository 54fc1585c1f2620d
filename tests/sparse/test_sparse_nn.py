"""Sparse layers: ECA, batch norm, ReLU, weight layouts and init, backend configs."""

from __future__ import annotations

import math

import pytest
import torch
from sparse_helpers import random_voxels

from minklocpp.sparse import (
    ECALayer,
    SparseBatchNorm,
    SparseReLU,
    SparseTensor,
    StridedConv3d,
    SubmanifoldConv3d,
    TorchBackend,
    TransposedConv3d,
    eca_kernel_size,
    me_kaiming_normal_,
)


def _tensor(seed: int = 0, channels: int = 8) -> SparseTensor:
    coords, feats = random_voxels(3, 6, 0.3, seed, channels=channels)
    return SparseTensor.from_batch(coords, feats)


@pytest.mark.parametrize(("channels", "k"), [(16, 3), (32, 3), (64, 3), (128, 5), (256, 5), (512, 5)])
def test_eca_kernel_size(channels: int, k: int) -> None:
    assert eca_kernel_size(channels) == k


def test_eca_matches_per_sample_loop() -> None:
    x = _tensor(channels=32)
    eca = ECALayer(32).to(torch.float64)
    assert eca.conv.kernel_size == (3,) and eca.conv.padding == (1,) and eca.conv.bias is None
    y = eca(x)
    w = eca.conv.weight[0, 0]
    for s in range(x.batch_size):
        rows = x.F[x.batch_index == s]
        mean = torch.nn.functional.pad(rows.mean(0), (1, 1))
        attention = torch.sigmoid(torch.stack([mean[c : c + 3] @ w for c in range(32)]))
        assert torch.allclose(y.F[x.batch_index == s], rows * attention)
    assert y.coordinates is x.coordinates


def test_batch_norm_and_relu_act_on_features() -> None:
    x = _tensor()
    bn = SparseBatchNorm(8).to(torch.float64)
    ref = torch.nn.BatchNorm1d(8).to(torch.float64)
    assert torch.allclose(bn(x).F, ref(x.F))
    assert torch.equal(SparseReLU()(x).F, torch.relu(x.F))
    f = x.F.clone()
    inplace = SparseReLU(inplace=True)(x.replace_feats(f))
    assert inplace.F.data_ptr() == f.data_ptr() and bool((f >= 0).all())


def test_weight_layouts_and_default_init() -> None:
    conv = SubmanifoldConv3d(4, 6, 5)
    assert conv.weight.shape == (125, 4, 6)
    assert conv.weight.abs().max() <= 1 / math.sqrt(4 * 125)
    assert StridedConv3d(4, 6).weight.shape == (8, 4, 6)
    tconv = TransposedConv3d(4, 6)
    assert tconv.weight.shape == (8, 4, 6)
    bound = 1 / math.sqrt(6 * 8)
    assert tconv.weight.abs().max() <= bound and tconv.weight.abs().max() > 0.8 * bound
    assert isinstance(conv.backend, TorchBackend)


def test_me_kaiming_normal_fans() -> None:
    torch.manual_seed(0)
    w = me_kaiming_normal_(torch.empty(27, 64, 128))
    assert abs(w.std().item() - math.sqrt(2 / (27 * 128))) < 0.02 * math.sqrt(2 / (27 * 128))
    w1 = me_kaiming_normal_(torch.empty(1, 256, 64))  # ME's 2-D 1x1 kernel: fan_out reads C_in
    assert abs(w1.std().item() - math.sqrt(2 / 256)) < 0.03 * math.sqrt(2 / 256)


def test_backend_from_hydra_config() -> None:
    from hydra.utils import instantiate
    from omegaconf import OmegaConf

    cfg = OmegaConf.create(
        {
            "_target_": "minklocpp.sparse.SubmanifoldConv3d",
            "in_channels": 2,
            "out_channels": 3,
            "backend": {"_target_": "minklocpp.sparse.TorchBackend"},
        }
    )
    conv = instantiate(cfg)
    assert isinstance(conv.backend, TorchBackend) and conv.weight.shape == (27, 2, 3)


def test_wrong_weight_or_dtype_is_rejected() -> None:
    x = _tensor(channels=3)
    conv = SubmanifoldConv3d(4, 2)
    with pytest.raises(ValueError, match="weight"):
        conv.to(torch.float64)(x)
    with pytest.raises(TypeError, match="float64"):
        SubmanifoldConv3d(3, 2)(x)
    with pytest.raises(ValueError, match="odd"):
        SubmanifoldConv3d(3, 2, 2)
