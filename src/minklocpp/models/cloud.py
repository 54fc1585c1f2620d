"""The point-cloud branch of MinkLoc++: a sparse 3-D ResNet-FPN (MinkFPN) with ECA residual blocks.

Faithful to MinkLocMultimodal's ``models/minkfpn.py`` + ``layers/eca_block.py`` on MinkowskiEngine
0.5.4, with this package's sparse layers. ``block`` and ``backend`` are injected objects, so a Hydra
config chooses them by ``_target_``:

    cloud:
      _target_: minklocpp.models.cloud.MinkFPN
      out_channels: 128
      block: {_target_: minklocpp.models.cloud.ECABasicBlock, _partial_: true}
      backend: {_target_: minklocpp.sparse.TorchBackend}
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

from torch import nn

from minklocpp.sparse import (
    ECALayer,
    SparseBackend,
    SparseBatchNorm,
    SparseReLU,
    SparseTensor,
    StridedConv3d,
    SubmanifoldConv3d,
    TorchBackend,
    TransposedConv3d,
)
from minklocpp.sparse.nn import me_kaiming_normal_

__all__ = ["BasicBlock", "ECABasicBlock", "ECALayer", "MinkFPN"]


class BasicBlock(nn.Module):
    """ME's residual block: conv3 -> BN -> ReLU -> conv3 -> BN (+ shortcut) -> ReLU.

    The shortcut is ``downsample`` (1x1 conv + BN) when given, else the identity.
    """

    expansion = 1

    def __init__(
        self,
        inplanes: int,
        planes: int,
        downsample: nn.Module | None = None,
        backend: SparseBackend | None = None,
        bn_momentum: float = 0.1,
    ) -> None:
        super().__init__()
        self.conv1 = SubmanifoldConv3d(inplanes, planes, 3, backend)
        self.norm1 = SparseBatchNorm(planes, momentum=bn_momentum)
        self.conv2 = SubmanifoldConv3d(planes, planes, 3, backend)
        self.norm2 = SparseBatchNorm(planes, momentum=bn_momentum)
        self.relu = SparseReLU(inplace=True)
        self.downsample = downsample

    def attention(self, x: SparseTensor) -> SparseTensor:
        """Applied after the second BN, before the residual add; identity here."""
        return x

    def forward(self, x: SparseTensor) -> SparseTensor:
        """(N, inplanes) -> (N, planes) on the same voxels."""
        out = self.relu(self.norm1(self.conv1(x)))
        out = self.attention(self.norm2(self.conv2(out)))
        residual = x if self.downsample is None else self.downsample(x)
        return self.relu(out + residual)


class ECABasicBlock(BasicBlock):
    """``BasicBlock`` with ECA channel attention after the second BN (MinkLoc++'s block)."""

    def __init__(
        self,
        inplanes: int,
        planes: int,
        downsample: nn.Module | None = None,
        backend: SparseBackend | None = None,
        bn_momentum: float = 0.1,
    ) -> None:
        super().__init__(inplanes, planes, downsample, backend, bn_momentum)
        self.eca = ECALayer(planes, gamma=2, b=1)

    def attention(self, x: SparseTensor) -> SparseTensor:
        return self.eca(x)


BlockFactory = Callable[..., BasicBlock]


class MinkFPN(nn.Module):
    """Sparse ResNet-FPN: a stride-1 stem, ``len(planes)`` stride-2 stages, ``num_top_down`` FPN steps.

    Bottom-up: conv0 (``conv0_kernel_size``, in -> planes[0]) BN ReLU; stage i: k2s2 conv
    (inplanes -> inplanes) BN ReLU, then ``layers[i]`` blocks to ``planes[i]`` (the first with a
    1x1 conv + BN shortcut when the channel count changes). Top-down: a 1x1 conv from the last
    stage to ``out_channels``; each step a k2s2 transposed conv (out -> out) plus a 1x1 lateral
    conv of the matching bottom-up level; no BN or ReLU in the top-down path.

    ``block`` is called as ``block(inplanes, planes, downsample=..., backend=...)`` (a class or a
    ``functools.partial``); ``backend`` (default ``TorchBackend()``) is shared by every conv.

    Init as MinkLoc's ``ResNetBase``: ME's ``kaiming_normal_(fan_out, relu)`` for every ordinary
    conv (see ``me_kaiming_normal_``), BN weight 1 and bias 0; the transposed convs keep ME's
    default uniform(+-1/sqrt(8 C_out)) and the ECA Conv1d keeps PyTorch's default.
    """

    def __init__(
        self,
        in_channels: int = 1,
        out_channels: int = 128,
        planes: Sequence[int] = (32, 64, 64),
        layers: Sequence[int] = (1, 1, 1),
        num_top_down: int = 1,
        conv0_kernel_size: int = 5,
        block: BlockFactory = ECABasicBlock,
        backend: SparseBackend | None = None,
    ) -> None:
        super().__init__()
        planes, layers = tuple(planes), tuple(layers)
        if len(planes) != len(layers) or not planes:
            raise ValueError(f"planes {planes} and layers {layers} must be non-empty and equally long")
        if not 0 <= num_top_down <= len(planes):
            raise ValueError(f"num_top_down must be in [0, {len(planes)}], got {num_top_down}")
        backend = backend if backend is not None else TorchBackend()
        self.backend = backend
        self.planes, self.layers = planes, layers
        self.num_bottom_up = len(planes)
        self.num_top_down = num_top_down
        self.out_channels = out_channels

        inplanes = planes[0]
        self.conv0 = SubmanifoldConv3d(in_channels, inplanes, conv0_kernel_size, backend)
        self.bn0 = SparseBatchNorm(inplanes)
        self.convs = nn.ModuleList()
        self.bn = nn.ModuleList()
        self.blocks = nn.ModuleList()
        for plane, count in zip(planes, layers):
            self.convs.append(StridedConv3d(inplanes, inplanes, backend))
            self.bn.append(SparseBatchNorm(inplanes))
            stage = []
            for i in range(count):
                downsample = None
                if i == 0 and inplanes != plane:
                    downsample = nn.Sequential(SubmanifoldConv3d(inplanes, plane, 1, backend), SparseBatchNorm(plane))
                stage.append(block(inplanes, plane, downsample=downsample, backend=backend))
                inplanes = plane
            self.blocks.append(nn.Sequential(*stage))

        self.conv1x1 = nn.ModuleList()
        self.tconvs = nn.ModuleList()
        for i in range(num_top_down):
            self.conv1x1.append(SubmanifoldConv3d(planes[-1 - i], out_channels, 1, backend))
            self.tconvs.append(TransposedConv3d(out_channels, out_channels, backend))
        lateral = planes[-1 - num_top_down] if num_top_down < self.num_bottom_up else planes[0]
        self.conv1x1.append(SubmanifoldConv3d(lateral, out_channels, 1, backend))
        self.relu = SparseReLU(inplace=True)
        self._init_weights()

    def _init_weights(self) -> None:
        for m in self.modules():
            if isinstance(m, (SubmanifoldConv3d, StridedConv3d)):
                me_kaiming_normal_(m.weight)
            elif isinstance(m, SparseBatchNorm):
                nn.init.ones_(m.weight)
                nn.init.zeros_(m.bias)

    @property
    def output_stride(self) -> int:
        """Tensor stride of the returned map (4 for the default three stages, one top-down step)."""
        return 2 ** (self.num_bottom_up - self.num_top_down)

    def forward(self, x: SparseTensor) -> SparseTensor:
        """(N, in_channels) at stride 1 -> (N', out_channels) at stride ``output_stride``."""
        feature_maps = []
        x = self.relu(self.bn0(self.conv0(x)))
        if self.num_top_down == self.num_bottom_up:
            feature_maps.append(x)
        for i, (conv, bn, stage) in enumerate(zip(self.convs, self.bn, self.blocks)):
            x = stage(self.relu(bn(conv(x))))
            if self.num_bottom_up - 1 - self.num_top_down <= i < self.num_bottom_up - 1:
                feature_maps.append(x)
        x = self.conv1x1[0](x)
        for i, tconv in enumerate(self.tconvs):
            x = tconv(x) + self.conv1x1[i + 1](feature_maps[-1 - i])
        return x
