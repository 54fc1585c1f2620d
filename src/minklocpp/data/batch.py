"""The batch contract between the data layer, the model, the loss and the evaluation."""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

import torch


@dataclass
class Batch:
    """One mini-batch of B elements (a LiDAR submap and a camera image each).

    Attributes:
        coords: (M, 4) int32 sparse voxel coordinates ``[batch_index, x, y, z]`` of all clouds,
            quantised at the data's ``quantization_step``; None for an image-only pipeline.
        feats: (M, 1) float32 voxel features (constant 1, as in MinkLoc++).
        images: (B, 3, H, W) float32, ImageNet-normalised; None for a cloud-only pipeline.
        positions: (B, 2) float64 [northing, easting] in metres.
        ids: (B,) int64 element index in its dataset (tuple id, or evaluation element index).
        positives_mask: (B, B) bool, ``[i, j]`` = j is a positive of i (<= 10 m, never i itself);
            None for evaluation batches.
        negatives_mask: (B, B) bool, ``[i, j]`` = j is a negative of i (not a non-negative,
            > 50 m); None for evaluation batches.
        has_cloud: (B,) bool, False where the cloud is missing (sensor failure); its voxels are absent.
        has_image: (B,) bool, False where the image is missing; its image tensor is zeros.
        num_skipped: elements of this batch dropped because they failed to load (``skip_bad``).
    """

    coords: torch.Tensor | None
    feats: torch.Tensor | None
    images: torch.Tensor | None
    positions: torch.Tensor
    ids: torch.Tensor
    positives_mask: torch.Tensor | None = None
    negatives_mask: torch.Tensor | None = None
    has_cloud: torch.Tensor | None = None
    has_image: torch.Tensor | None = None
    num_skipped: int = 0

    @property
    def batch_size(self) -> int:
        return int(self.ids.shape[0])

    def to(self, device: torch.device | str) -> "Batch":
        """A copy with every tensor on ``device``."""
        return replace(self, **{f.name: _move(getattr(self, f.name), device) for f in fields(self)})


def _move(x: object, device: torch.device | str) -> object:
    return x.to(device, non_blocking=True) if isinstance(x, torch.Tensor) else x
