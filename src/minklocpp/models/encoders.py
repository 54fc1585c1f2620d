"""The two descriptor branches: point cloud (sparse FPN + pooling) and image (ResNet18 + pooling)."""

from __future__ import annotations

import logging
import os
from pathlib import Path

import torch
import torch.nn.functional as F
from torch import nn
from torchvision.models import resnet18

from minklocpp.models.pooling import flatten_dense
from minklocpp.sparse import SparseTensor

log = logging.getLogger(__name__)


class CloudEncoder(nn.Module):
    """Sparse voxel cloud -> (B, D) descriptor.

    Args:
        backbone: maps the input SparseTensor to a sparse feature map with ``feature_size`` channels
            (:class:`minklocpp.models.cloud.MinkFPN`).
        pooling: a pooling module of :mod:`minklocpp.models.pooling`.
        feature_size: channels of the backbone output (also D for MAC/SPoC/GeM).
        normalize: L2-normalise the descriptor (unit rows; MinkLoc3Dv2's ``normalize_embeddings``,
            off in the authors' configurations).
    """

    def __init__(self, backbone: nn.Module, pooling: nn.Module, feature_size: int, normalize: bool = False) -> None:
        super().__init__()
        self.backbone, self.pooling, self.feature_size = backbone, pooling, int(feature_size)
        self.normalize = bool(normalize)

    def forward(self, coords: torch.Tensor, feats: torch.Tensor, batch_size: int) -> torch.Tensor:
        """coords (M, 4) int [b, x, y, z], feats (M, 1) -> (batch_size, D)."""
        x = self.backbone(SparseTensor.from_batch(coords, feats, batch_size))
        return self.finish(self.pooling(x.F, x.batch_index, x.batch_size))

    def finish(self, descriptor: torch.Tensor) -> torch.Tensor:
        """(B, D) pooled -> (B, D) descriptor: unit rows when ``normalize``, unchanged otherwise."""
        return F.normalize(descriptor, p=2, dim=1) if self.normalize else descriptor


class ResNet18Features(nn.Sequential):
    """torchvision ResNet18 kept up to ``layer3`` (stride 16, 256 channels), as in MinkLoc++.

    Args:
        weights: path to a local torchvision ResNet18 state dict (e.g. ImageNet weights), loaded
            into the full network with a strict key check before truncation; None keeps the random
            initialisation. Nothing is ever downloaded.
    """

    def __init__(self, weights: str | os.PathLike | None = None) -> None:
        net = resnet18(weights=None)
        if weights is not None:
            load_resnet_weights(net, weights)
        else:
            log.warning("image branch: no ResNet18 weights given (model.image.weights), using a random initialisation")
        super().__init__(net.conv1, net.bn1, net.relu, net.maxpool, net.layer1, net.layer2, net.layer3)
        self.out_channels = 256


def load_resnet_weights(net: nn.Module, path: str | os.PathLike) -> None:
    """Load a state dict file into ``net`` with a strict key and shape check; clear errors naming the file."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"model.image.weights: {path} does not exist")
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # noqa: BLE001 - any unpickling failure is reported with the file name
        raise ValueError(f"model.image.weights: cannot load {path} as a state dict ({e})") from e
    if isinstance(state, dict) and "state_dict" in state and isinstance(state["state_dict"], dict):
        state = state["state_dict"]
    if not isinstance(state, dict):
        raise ValueError(f"model.image.weights: {path} holds a {type(state).__name__}, expected a state dict")
    own = net.state_dict()
    missing = sorted(set(own) - set(state))
    unexpected = sorted(set(state) - set(own))
    if missing or unexpected:
        raise ValueError(
            f"model.image.weights: {path} does not match torchvision resnet18: "
            f"{len(missing)} missing keys (e.g. {missing[:3]}), "
            f"{len(unexpected)} unexpected keys (e.g. {unexpected[:3]})"
        )
    bad = [k for k in own if tuple(own[k].shape) != tuple(state[k].shape)]
    if bad:
        k = bad[0]
        raise ValueError(
            f"model.image.weights: {path}: {len(bad)} tensors have the wrong shape, "
            f"e.g. {k}: {tuple(state[k].shape)} in the file vs {tuple(own[k].shape)} in resnet18"
        )
    net.load_state_dict(state, strict=True)
    log.info("image branch: loaded ResNet18 weights from %s", path)


class ImageEncoder(nn.Module):
    """Image (B, 3, H, W) -> (B, D): backbone, 1x1 conv (with bias) to ``feature_size`` channels, pooling.

    Args:
        pooling: a pooling module of :mod:`minklocpp.models.pooling`.
        feature_size: channels after the 1x1 conv (k).
        weights: local torchvision ResNet18 state dict for the default backbone, or None.
        backbone: a 2-D feature extractor with ``out_channels``; default :class:`ResNet18Features`.
        channels_last: run convolutions in channels-last memory format (faster on CPU).
        normalize: L2-normalise the descriptor (unit rows).
    """

    def __init__(
        self,
        pooling: nn.Module,
        feature_size: int,
        weights: str | os.PathLike | None = None,
        backbone: nn.Module | None = None,
        channels_last: bool = True,
        normalize: bool = False,
    ) -> None:
        super().__init__()
        if backbone is not None and weights is not None:
            raise ValueError("model.image.weights applies to the default ResNet18 backbone only")
        self.backbone = backbone if backbone is not None else ResNet18Features(weights)
        self.conv1x1 = nn.Conv2d(self.backbone.out_channels, feature_size, kernel_size=1)
        self.pooling = pooling
        self.feature_size = int(feature_size)
        self.channels_last = channels_last
        self.normalize = bool(normalize)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        """(B, 3, H, W) -> (B, D)."""
        if self.channels_last:
            images = images.contiguous(memory_format=torch.channels_last)
        fmap = self.conv1x1(self.backbone(images))
        return self.finish(self.pooling(*flatten_dense(fmap)))

    def finish(self, descriptor: torch.Tensor) -> torch.Tensor:
        """(B, D) pooled -> (B, D) descriptor: unit rows when ``normalize``, unchanged otherwise."""
        return F.normalize(descriptor, p=2, dim=1) if self.normalize else descriptor
