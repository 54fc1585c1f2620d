"""The MinkLoc3Dv2 configs: parameter counts against counts worked out by hand from the authors'
published layer configuration (jac99/MinkLoc3Dv2 models/minkloc3dv2.txt: planes 64,128,64,32,
layers 1,1,1,1, num_top_down 2, conv0_kernel_size 5, feature_size 256, ECABasicBlock, GeM), and
the output shapes."""

from __future__ import annotations

import hydra
import pytest
import torch
from hydra import compose, initialize_config_dir

from test_combinations import _batch
from tinydata import CONF


def _bn(c: int) -> int:
    return 2 * c  # weight and bias


def _sub(k: int, cin: int, cout: int) -> int:
    return k**3 * cin * cout  # sparse conv, no bias (MinkowskiEngine's default)


def _eca(c: int) -> int:
    # ECA's Conv1d(1, 1, k) without bias, k from t = int((log2 C + 1) / 2), made odd:
    # C = 32: t = 3 -> 3; C = 64: t = 3 (3.5) -> 3; C = 128: t = 4 -> 5
    return {32: 3, 64: 3, 128: 5}[c]


def _eca_block(cin: int, cout: int) -> int:
    """conv3 BN conv3 BN ECA, plus a 1x1 conv + BN shortcut when the channel count changes."""
    n = _sub(3, cin, cout) + _bn(cout) + _sub(3, cout, cout) + _bn(cout) + _eca(cout)
    return n + (_sub(1, cin, cout) + _bn(cout) if cin != cout else 0)


def v2_cloud_branch(feature_size: int) -> int:
    """MinkLoc3Dv2's cloud branch counted by hand, stage by stage."""
    stem = _sub(5, 1, 64) + _bn(64)  # 8,000 + 128
    # each stage: k2 s2 conv keeping the incoming channels, BN, one ECA block to the stage's planes
    stage1 = _sub(2, 64, 64) + _bn(64) + _eca_block(64, 64)  # 32,768 + 128 + 221,443
    stage2 = _sub(2, 64, 64) + _bn(64) + _eca_block(64, 128)  # 32,768 + 128 + 672,517
    stage3 = _sub(2, 128, 128) + _bn(128) + _eca_block(128, 64)  # 131,072 + 256 + 340,355
    stage4 = _sub(2, 64, 64) + _bn(64) + _eca_block(64, 32)  # 32,768 + 128 + 85,187
    # top-down: 1x1 from stage 4 (32 ch) to F, then two (k2 transposed conv F->F + 1x1 lateral from
    # stage 3 (64 ch), stage 2 (128 ch)); no bias, no BN
    top_down = (
        _sub(1, 32, feature_size)
        + 2 * _sub(2, feature_size, feature_size)
        + _sub(1, 64, feature_size)
        + _sub(1, 128, feature_size)
    )
    gem = 1  # the trainable p
    return stem + stage1 + stage2 + stage3 + stage4 + top_down + gem


# ResNet18 up to layer3 (torchvision): conv1 9,408 + bn1 128 + layer1 147,968 + layer2 525,568 +
# layer3 2,099,712; then the 1x1 conv 256 -> 128 with bias (32,896) and GeM's p
RESNET18_TO_LAYER3 = 9_408 + 128 + 147_968 + 525_568 + 2_099_712
IMAGE_BRANCH_128 = RESNET18_TO_LAYER3 + (256 * 128 + 128) + 1


def _model(experiment: str):
    with initialize_config_dir(version_base="1.3", config_dir=str(CONF)):
        cfg = compose("train", overrides=[f"experiment={experiment}", "data=oxford", "data.root=/x"])
    return hydra.utils.instantiate(cfg.model), cfg


def _count(m: torch.nn.Module) -> int:
    return sum(p.numel() for p in m.parameters())


def test_hand_counts():
    assert RESNET18_TO_LAYER3 == 2_782_784
    assert v2_cloud_branch(256) == 2_663_567
    assert v2_cloud_branch(128) == 1_848_463


def test_minkloc3dv2_parameter_count_and_shapes():
    net, cfg = _model("minkloc3dv2")
    assert net.image is None and net.fusion is None and net.descriptor_dims == {"cloud": 256}
    assert _count(net.cloud) == _count(net) == v2_cloud_branch(256)
    assert net.cloud.backbone.output_stride == 4
    d = net(_batch())
    assert d.cloud.shape == (3, 256) and torch.isfinite(d.cloud).all()
    assert (
        cfg.module.batch_split_size == 128 and cfg.data.loader.batch_size == 2048 and cfg.callbacks.batch_size is None
    )


def test_minklocpp_v2_parameter_count_and_shapes():
    net, cfg = _model("minklocpp_v2")
    assert _count(net.cloud) == v2_cloud_branch(128)
    assert _count(net.image) == IMAGE_BRANCH_128
    assert _count(net) == v2_cloud_branch(128) + IMAGE_BRANCH_128 == 4_664_144  # concatenation has no parameters
    d = net(_batch())
    assert d.fused.shape == (3, 256) and d.cloud.shape == (3, 128) and d.image.shape == (3, 128)
    assert (cfg.loss.alpha, cfg.loss.beta) == (0.5, 0.0)


@pytest.mark.parametrize("backbone,planes", [("minkloc", [32, 64, 64]), ("minkloc3dv2", [64, 128, 64, 32])])
def test_cloud_backbone_group(backbone, planes):
    with initialize_config_dir(version_base="1.3", config_dir=str(CONF)):
        cfg = compose(
            "train", overrides=[f"cloud_backbone={backbone}", "modality=cloud", "data=oxford", "data.root=/x"]
        )
    net = hydra.utils.instantiate(cfg.model)
    assert list(net.cloud.backbone.planes) == planes and net.cloud.backbone.out_channels == 256
    if backbone == "minkloc3dv2":
        assert _count(net) == v2_cloud_branch(256)
