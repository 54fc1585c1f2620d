"""Global pooling of a set of local features into one descriptor per sample.

Every pooling works on a flat feature set ``(N, C)`` with a per-row sample index, so the same
module pools a sparse 3-D map (its voxels) and a dense 2-D map (its pixels, see
:func:`flatten_dense`). MAC, SPoC and GeM keep the dimension C; NetVLAD maps C to ``output_dim``.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from minklocpp.sparse import segment_max, segment_mean, segment_pad


def flatten_dense(x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, int]:
    """(B, C, H, W) -> features (B*H*W, C), sample index (B*H*W,), B."""
    b, c, h, w = x.shape
    feats = x.permute(0, 2, 3, 1).reshape(b * h * w, c)
    index = torch.arange(b, device=x.device).repeat_interleave(h * w)
    return feats, index, b


class MAC(nn.Module):
    """Maximum activations of convolutions: per-sample channel-wise max. (N, C) -> (B, C)."""

    def forward(self, feats: torch.Tensor, index: torch.Tensor, batch_size: int) -> torch.Tensor:
        return segment_max(feats, index, batch_size)


class SPoC(nn.Module):
    """Sum-pooled convolutional features (as the authors: the per-sample mean). (N, C) -> (B, C)."""

    def forward(self, feats: torch.Tensor, index: torch.Tensor, batch_size: int) -> torch.Tensor:
        return segment_mean(feats, index, batch_size)


class GeM(nn.Module):
    """Generalised mean: (mean_i clamp(x_i, eps)^p)^(1/p) per sample, one p for all channels.

    Args:
        p: initial exponent (3 in MinkLoc++); trainable unless ``trainable=False``.
    """

    def __init__(self, p: float = 3.0, eps: float = 1e-6, trainable: bool = True) -> None:
        super().__init__()
        self.p = nn.Parameter(torch.ones(1) * p, requires_grad=trainable)
        self.eps = eps

    def forward(self, feats: torch.Tensor, index: torch.Tensor, batch_size: int) -> torch.Tensor:
        pooled = segment_mean(feats.clamp(min=self.eps).pow(self.p), index, batch_size)
        return pooled.pow(1.0 / self.p)


class ContextGating(nn.Module):
    """x * sigmoid(BN(x W)), W (D, D) ~ N(0, 1/D) (the NetVLAD-CG gate of Miech et al.)."""

    def __init__(self, dim: int) -> None:
        super().__init__()
        self.gating_weights = nn.Parameter(torch.randn(dim, dim) / math.sqrt(dim))
        self.bn = nn.BatchNorm1d(dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x * torch.sigmoid(self.bn(x @ self.gating_weights))


class NetVLAD(nn.Module):
    """NetVLAD (the ``NetVLADLoupe`` of PointNetVLAD / MinkLoc3D): soft assignment to K clusters
    (logits through BatchNorm instead of biases), residual aggregation, intra- and global L2
    normalisation, a linear projection to ``output_dim``, BatchNorm, optional context gating.

    Args:
        feature_size: C of the local features.
        output_dim: descriptor size.
        cluster_size: K (64 in MinkLoc3D).
        gating: add context gating (NetVLAD-CG).
        mask_padding: the authors zero-pad sparse samples to a common length and let the padding
            rows take part in the soft assignment (and the assignment BatchNorm statistics) in
            training; ``False`` reproduces that, ``True`` ignores the padding rows. Outside training
            the padding is always ignored, so a descriptor does not depend on the other elements of
            its batch (as in the authors' evaluation, which embeds one element at a time).
    """

    def __init__(
        self,
        feature_size: int,
        output_dim: int,
        cluster_size: int = 64,
        gating: bool = False,
        mask_padding: bool = False,
    ) -> None:
        super().__init__()
        c, k = feature_size, cluster_size
        self.feature_size, self.cluster_size, self.output_dim = c, k, output_dim
        self.mask_padding = mask_padding
        self.cluster_weights = nn.Parameter(torch.randn(c, k) / math.sqrt(c))
        self.cluster_weights2 = nn.Parameter(torch.randn(1, c, k) / math.sqrt(c))
        self.hidden1_weights = nn.Parameter(torch.randn(k * c, output_dim) / math.sqrt(c))
        self.bn1 = nn.BatchNorm1d(k)
        self.bn2 = nn.BatchNorm1d(output_dim)
        self.gating = ContextGating(output_dim) if gating else None

    def forward(self, feats: torch.Tensor, index: torch.Tensor, batch_size: int) -> torch.Tensor:
        """(N, C) features, (N,) sample index -> (B, output_dim)."""
        x, mask = segment_pad(feats, index, batch_size)  # (B, M, C), (B, M)
        b, m, c = x.shape
        logits = x @ self.cluster_weights  # (B, M, K)
        if self.mask_padding or not self.training:
            flat = logits[mask]
            assign = torch.zeros_like(logits)
            assign[mask] = torch.softmax(self.bn1(flat), dim=-1)
        else:
            assign = torch.softmax(self.bn1(logits.reshape(b * m, -1)).reshape(b, m, -1), dim=-1)
        a = assign.sum(dim=1, keepdim=True) * self.cluster_weights2  # (B, C, K)
        vlad = (assign.transpose(1, 2) @ x).transpose(1, 2) - a  # (B, C, K)
        vlad = F.normalize(vlad, p=2, dim=1).reshape(b, c * self.cluster_size)
        vlad = F.normalize(vlad, p=2, dim=1) @ self.hidden1_weights
        vlad = self.bn2(vlad)
        return self.gating(vlad) if self.gating is not None else vlad
