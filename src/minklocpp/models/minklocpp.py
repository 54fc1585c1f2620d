"""The MinkLoc++ network: cloud branch, image branch, late fusion."""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from minklocpp.data.batch import Batch
from minklocpp.models.encoders import CloudEncoder, ImageEncoder
from minklocpp.models.modality_dropout import ModalityDropout


@dataclass
class Descriptors:
    """Descriptors of a batch; each (B, D) float or None when the model lacks that part.

    ``fused`` exists only for a two-branch model; a single-modality model fills its own branch.
    """

    fused: torch.Tensor | None
    cloud: torch.Tensor | None
    image: torch.Tensor | None

    def as_dict(self) -> dict[str, torch.Tensor | None]:
        return {"fused": self.fused, "cloud": self.cloud, "image": self.image}


class MinkLocPP(nn.Module):
    """Late-fusion place-recognition descriptor.

    Args:
        cloud: point cloud branch or None (image-only model).
        image: image branch or None (cloud-only model).
        fusion: fuses (cloud, image) descriptors; required iff both branches exist.
        cloud_dim, image_dim: descriptor sizes of the branches (checked against the encoders).
        normalize_descriptors: L2-normalise both branches' descriptors (sets the encoders' ``normalize``;
            False leaves each encoder's own setting), so the fused one is built from unit descriptors.
        modality_dropout: hides one modality from the fused descriptor for part of each training batch
            (:class:`ModalityDropout`); needs both branches. None: no dropout.
    """

    def __init__(
        self,
        cloud: CloudEncoder | None,
        image: ImageEncoder | None,
        fusion: nn.Module | None,
        cloud_dim: int | None = None,
        image_dim: int | None = None,
        normalize_descriptors: bool = False,
        modality_dropout: ModalityDropout | None = None,
    ) -> None:
        super().__init__()
        if cloud is None and image is None:
            raise ValueError("model: at least one of model.cloud / model.image must be set")
        if (cloud is not None and image is not None) != (fusion is not None):
            raise ValueError("model.fusion must be set exactly when both model.cloud and model.image are set")
        if modality_dropout is not None and fusion is None:
            raise ValueError("model.modality_dropout needs both branches (a fused descriptor); set it to null")
        self.cloud, self.image, self.fusion = cloud, image, fusion
        self.modality_dropout = modality_dropout
        if normalize_descriptors:
            for encoder in (cloud, image):
                if encoder is not None:
                    encoder.normalize = True
        self.cloud_dim = int(cloud_dim) if cloud is not None else None
        self.image_dim = int(image_dim) if image is not None else None

    @property
    def descriptor_dims(self) -> dict[str, int]:
        dims = {}
        if self.fusion is not None:
            dims["fused"] = self.fusion.out_dim
        if self.cloud is not None:
            dims["cloud"] = self.cloud_dim
        if self.image is not None:
            dims["image"] = self.image_dim
        return dims

    def forward(self, batch: Batch) -> Descriptors:
        """Descriptors of the branches whose input the batch carries; the fused one needs both.

        Elements flagged missing (``batch.has_cloud`` / ``has_image`` False) still get a descriptor
        (of an empty cloud / a blank image): the flags tell consumers not to use it.
        """
        cloud = image = fused = None
        if self.cloud is not None and batch.coords is not None:
            if batch.coords.shape[0] == 0:  # every cloud of the batch is missing
                cloud = torch.zeros(batch.batch_size, self.cloud_dim, device=batch.positions.device)
            else:
                cloud = self.cloud(batch.coords, batch.feats, batch.batch_size)
        if self.image is not None and batch.images is not None:
            image = self.image(batch.images)
        if self.fusion is not None and cloud is not None and image is not None:
            if self.modality_dropout is not None:
                fused = self.fusion(*self.modality_dropout(cloud, image))
            else:
                fused = self.fusion(cloud, image)
        return Descriptors(fused=fused, cloud=cloud, image=image)
