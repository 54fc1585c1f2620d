"""Pooling and fusion against plain reference formulas on small hand-made inputs; the image branch."""

from __future__ import annotations

import logging

import pytest
import torch
import torch.nn.functional as F

from minklocpp.models.encoders import ImageEncoder, ResNet18Features, load_resnet_weights
from minklocpp.models.fusion import AddFusion, ConcatFusion, FCHead, MLPHead
from minklocpp.models.pooling import MAC, GeM, NetVLAD, SPoC, flatten_dense


@pytest.fixture
def sets():
    """Three samples with 2, 5 and 1 feature rows (C=4), rows shuffled across samples."""
    g = torch.Generator().manual_seed(0)
    feats = torch.rand(8, 4, generator=g, dtype=torch.float64) + 0.01
    index = torch.tensor([1, 0, 1, 2, 1, 0, 1, 1])
    return feats, index, 3


def _per_sample(feats, index, b):
    return [feats[index == i] for i in range(b)]


def test_mac_spoc_gem_reference(sets):
    feats, index, b = sets
    rows = _per_sample(feats, index, b)
    torch.testing.assert_close(MAC()(feats, index, b), torch.stack([r.max(dim=0).values for r in rows]))
    torch.testing.assert_close(SPoC()(feats, index, b), torch.stack([r.mean(dim=0) for r in rows]))
    gem = GeM(p=3.0).double()
    expect = torch.stack([(r.clamp(min=1e-6) ** 3).mean(dim=0) ** (1 / 3) for r in rows])
    torch.testing.assert_close(gem(feats, index, b), expect)
    assert gem.p.requires_grad and gem.p.item() == 3.0


def test_gem_interpolates_between_mean_and_max(sets):
    feats, index, b = sets
    lo = GeM(p=1.0).double()(feats, index, b)
    hi = GeM(p=60.0).double()(feats, index, b)
    torch.testing.assert_close(lo, SPoC()(feats, index, b))
    assert torch.allclose(hi, MAC()(feats, index, b), rtol=0.05)


def test_gem_p_is_trained(sets):
    feats, index, b = sets
    gem = GeM().double()
    gem(feats, index, b).sum().backward()
    assert gem.p.grad is not None and gem.p.grad.abs() > 0


def test_dense_flattening_matches_global_pooling():
    x = torch.rand(2, 3, 4, 5, dtype=torch.float64)
    f, i, b = flatten_dense(x)
    torch.testing.assert_close(SPoC()(f, i, b), x.mean(dim=(2, 3)))
    torch.testing.assert_close(MAC()(f, i, b), x.amax(dim=(2, 3)))
    torch.testing.assert_close(
        GeM()(f, i, b).double(), F.avg_pool2d(x.clamp(min=1e-6).pow(3), (4, 5)).pow(1 / 3).flatten(1)
    )


def _netvlad_reference(nv: NetVLAD, x: torch.Tensor) -> torch.Tensor:
    """The PointNetVLAD NetVLADLoupe forward on a padded (B, M, C) tensor, written out step by step."""
    b, m, c = x.shape
    act = x @ nv.cluster_weights
    act = nv.bn1(act.reshape(-1, nv.cluster_size)).reshape(b, m, nv.cluster_size)
    act = torch.softmax(act, dim=-1)
    a = act.sum(-2, keepdim=True) * nv.cluster_weights2
    vlad = torch.matmul(act.transpose(2, 1), x).transpose(2, 1) - a
    vlad = F.normalize(vlad, dim=1, p=2).reshape(b, -1)
    vlad = F.normalize(vlad, dim=1, p=2) @ nv.hidden1_weights
    vlad = nv.bn2(vlad)
    if nv.gating is not None:
        gates = torch.sigmoid(nv.gating.bn(vlad @ nv.gating.gating_weights))
        vlad = vlad * gates
    return vlad


@pytest.mark.parametrize("gating", [False, True])
def test_netvlad_matches_the_loupe_reference(sets, gating):
    feats, index, b = sets
    torch.manual_seed(0)
    nv = NetVLAD(4, output_dim=6, cluster_size=3, gating=gating).double()
    out = nv(feats, index, b)
    # reference on the zero-padded samples (the authors' padding)
    rows = _per_sample(feats, index, b)
    m = max(r.shape[0] for r in rows)
    padded = torch.stack([torch.cat([r, r.new_zeros(m - r.shape[0], 4)]) for r in rows])
    torch.testing.assert_close(out, _netvlad_reference(nv, padded))
    assert out.shape == (3, 6)


def test_netvlad_masked_padding_ignores_padding_rows(sets):
    feats, index, b = sets
    torch.manual_seed(0)
    nv = NetVLAD(4, 6, cluster_size=3, mask_padding=True).double().eval()
    out = nv(feats, index, b)
    # adding a sample with many rows changes the padded length but must not change the others
    extra = torch.rand(9, 4, dtype=torch.float64)
    out2 = nv(torch.cat([feats, extra]), torch.cat([index, torch.full((9,), 3)]), 4)
    torch.testing.assert_close(out2[:3], out)
    # the authors' mode lets the padding in only in training; in evaluation a descriptor does not
    # depend on its batch either (the authors embed one element at a time)
    unmasked = NetVLAD(4, 6, cluster_size=3, mask_padding=False).double().eval()
    unmasked.load_state_dict(nv.state_dict())
    out3 = unmasked(torch.cat([feats, extra]), torch.cat([index, torch.full((9,), 3)]), 4)
    torch.testing.assert_close(out3[:3], unmasked(feats, index, b))
    alone = torch.cat(
        [unmasked(feats[index == i], torch.zeros(int((index == i).sum()), dtype=torch.long), 1) for i in range(b)]
    )
    torch.testing.assert_close(alone, out)
    unmasked.train()
    padded_in = unmasked(torch.cat([feats, extra]), torch.cat([index, torch.full((9,), 3)]), 4)
    masked_train = NetVLAD(4, 6, cluster_size=3, mask_padding=True).double().train()
    masked_train.load_state_dict(nv.state_dict())
    assert not torch.allclose(
        padded_in, masked_train(torch.cat([feats, extra]), torch.cat([index, torch.full((9,), 3)]), 4)
    )


def test_fusions_against_formulas():
    torch.manual_seed(0)
    c, i = torch.rand(4, 3), torch.rand(4, 3)
    torch.testing.assert_close(ConcatFusion(3, 3)(c, i), torch.cat([c, i], 1))
    torch.testing.assert_close(AddFusion(3, 3)(c, i), c + i)
    fc = ConcatFusion(3, 3, head=FCHead)
    lin = fc.head[0]
    torch.testing.assert_close(fc(c, i), torch.cat([c, i], 1) @ lin.weight.T + lin.bias)
    mlp = AddFusion(3, 3, head=MLPHead).eval()
    l1, bn, _, l2 = mlp.head
    assert l1.bias is None
    h = torch.relu(
        (((c + i) @ l1.weight.T) - bn.running_mean) / torch.sqrt(bn.running_var + bn.eps) * bn.weight + bn.bias
    )
    torch.testing.assert_close(mlp(c, i), h @ l2.weight.T + l2.bias)
    assert ConcatFusion(3, 5, head=FCHead, out_dim=7)(c, torch.rand(4, 5)).shape == (4, 7)
    with pytest.raises(ValueError, match="equal descriptor sizes"):
        AddFusion(3, 4)


def test_image_branch_shapes_and_parameter_count(caplog):
    with caplog.at_level(logging.WARNING):
        enc = ImageEncoder(GeM(), feature_size=128)
    assert "random initialisation" in caplog.text
    n_backbone = sum(p.numel() for p in enc.backbone.parameters())
    assert n_backbone == 2_782_784  # ResNet18 up to layer3
    assert sum(p.numel() for p in enc.parameters()) == 2_782_784 + 32_896 + 1
    out = enc(torch.rand(2, 3, 64, 80))
    assert out.shape == (2, 128)


def test_local_weights_load_strictly_and_wrong_keys_fail(tmp_path):
    from torchvision.models import resnet18

    ref = resnet18(weights=None)
    torch.nn.init.constant_(ref.conv1.weight, 0.5)
    good = tmp_path / "resnet18.pth"
    torch.save(ref.state_dict(), good)
    feats = ResNet18Features(good)
    assert torch.all(feats[0].weight == 0.5)
    bad = tmp_path / "bad.pth"
    torch.save({"backbone." + k: v for k, v in ref.state_dict().items()}, bad)
    with pytest.raises(ValueError, match=r"model.image.weights.*missing keys"):
        ResNet18Features(bad)
    shape = tmp_path / "shape.pth"
    sd = ref.state_dict()
    sd["fc.weight"] = torch.zeros(10, 512)
    sd["fc.bias"] = torch.zeros(10)
    torch.save(sd, shape)
    with pytest.raises(ValueError, match="wrong shape"):
        load_resnet_weights(resnet18(weights=None), shape)
    with pytest.raises(FileNotFoundError, match="model.image.weights"):
        ResNet18Features(tmp_path / "nope.pth")


def test_no_code_path_downloads(monkeypatch):
    import torch.hub

    def refuse(*a, **k):
        raise AssertionError("attempted a download")

    monkeypatch.setattr(torch.hub, "load_state_dict_from_url", refuse)
    monkeypatch.setattr(torch.hub, "download_url_to_file", refuse)
    ImageEncoder(GeM(), 16)(torch.rand(1, 3, 32, 32))


def test_encoders_normalize_gives_unit_rows_of_the_same_direction() -> None:
    """model.*.normalize: the descriptor is the unnormalised one divided by its norm (both branches)."""
    from minklocpp.models.cloud import MinkFPN
    from minklocpp.models.encoders import CloudEncoder

    torch.manual_seed(0)
    images = torch.rand(3, 3, 32, 32)
    plain = ImageEncoder(GeM(), 16).eval()
    unit = ImageEncoder(GeM(), 16, normalize=True).eval()
    unit.load_state_dict(plain.state_dict())
    raw, out = plain(images), unit(images)
    torch.testing.assert_close(out, raw / raw.norm(dim=1, keepdim=True))
    torch.testing.assert_close(out.norm(dim=1), torch.ones(3))

    coords = torch.cat([torch.tensor([[b]] * 40) for b in range(2)]).int()
    coords = torch.cat([coords, torch.randint(0, 6, (80, 3)).int()], 1).unique(dim=0)
    feats = torch.ones(coords.shape[0], 1)
    plain_c = CloudEncoder(MinkFPN(out_channels=16), GeM(), 16).eval()
    unit_c = CloudEncoder(MinkFPN(out_channels=16), GeM(), 16, normalize=True).eval()
    unit_c.load_state_dict(plain_c.state_dict())
    raw_c, out_c = plain_c(coords, feats, 2), unit_c(coords, feats, 2)
    torch.testing.assert_close(out_c, raw_c / raw_c.norm(dim=1, keepdim=True))


def test_model_normalize_descriptors_normalises_both_branches() -> None:
    """model.normalize_descriptors=true: unit cloud and image descriptors, the fused one built from them."""
    import hydra
    from hydra import compose, initialize_config_dir

    from tinydata import CONF

    with initialize_config_dir(version_base="1.3", config_dir=str(CONF)):
        on = compose("train", overrides=["model.normalize_descriptors=true", "data=oxford", "data.root=/x"])
        off = compose("train", overrides=["data=oxford", "data.root=/x"])
    net_on, net_off = hydra.utils.instantiate(on.model), hydra.utils.instantiate(off.model)
    assert net_on.cloud.normalize and net_on.image.normalize
    assert not net_off.cloud.normalize and not net_off.image.normalize
