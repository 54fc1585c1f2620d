"""Modality dropout: a rival remedy for a dominating modality (MinkLoc++v2 in CSIRO's M3GA-Wild recipe).

Instead of re-weighting the loss, training hides one modality from the fused descriptor for a random part
of the batch, so the fusion cannot lean on one branch alone. Only the fused descriptor sees the drop: each
branch's own descriptor (and its loss term) is unchanged. At evaluation the module is the identity.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

DROPPABLE = ("cloud", "image")


class ModalityDropout(nn.Module):
    """Per sample, with probability ``rate``, zero one modality's descriptor before fusion (training only).

    Args:
        rate: probability that a sample loses one modality, in [0, 1).
        modalities: the modalities that may be dropped (``cloud``, ``image``); a dropped sample loses one of
            them, chosen uniformly.

    A dropped row is multiplied by 0, so in that step the fused term gives its branch no gradient for it.
    """

    def __init__(self, rate: float = 0.667, modalities: Sequence[str] = DROPPABLE) -> None:
        super().__init__()
        if not 0.0 <= float(rate) < 1.0:
            raise ValueError(f"rate: must be in [0, 1), got {rate}")
        names = [str(m) for m in modalities]
        unknown = [m for m in names if m not in DROPPABLE]
        if not names or unknown or len(set(names)) != len(names):
            raise ValueError(f"modalities: a non-empty list of distinct names among {list(DROPPABLE)}, got {names}")
        self.rate = float(rate)
        self.modalities = tuple(names)

    def masks(self, batch_size: int, device: torch.device) -> dict[str, torch.Tensor]:
        """Keep-masks (B, 1) per modality, 0 where that modality is dropped for the sample."""
        dropped = torch.rand(batch_size, device=device) < self.rate
        which = torch.randint(len(self.modalities), (batch_size,), device=device)
        keep = {m: torch.ones(batch_size, 1, device=device) for m in DROPPABLE}
        for i, m in enumerate(self.modalities):
            keep[m] = (~(dropped & (which == i))).float().unsqueeze(1)
        return keep

    def forward(self, cloud: torch.Tensor, image: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(B, Dc), (B, Di) -> the same shapes, rows of the dropped modality zeroed (identity in eval mode)."""
        if not self.training or self.rate == 0.0:
            return cloud, image
        keep = self.masks(cloud.shape[0], cloud.device)
        return cloud * keep["cloud"].to(cloud.dtype), image * keep["image"].to(image.dtype)

    def extra_repr(self) -> str:
        return f"rate={self.rate}, modalities={list(self.modalities)}"
