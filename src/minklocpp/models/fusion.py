"""Late fusion of the cloud and image descriptors (the paper's aggregation table).

Concatenation or addition, each optionally followed by a head: a fully connected layer or a
2-layer MLP (Linear without bias -> BatchNorm1d -> ReLU -> Linear, as in the authors' code).
Heads are passed as factories (``_partial_: true`` in Hydra) and built with the right sizes.
"""

from __future__ import annotations

import abc
from typing import Callable

import torch
from torch import nn

HeadFactory = Callable[[int, int], nn.Module]


class FCHead(nn.Sequential):
    """Linear(in_dim, out_dim) with bias."""

    def __init__(self, in_dim: int, out_dim: int) -> None:
        super().__init__(nn.Linear(in_dim, out_dim))


class MLPHead(nn.Sequential):
    """Linear(in, out, bias=False) -> BatchNorm1d(out) -> ReLU -> Linear(out, out)."""

    def __init__(self, in_dim: int, out_dim: int) -> None:
        super().__init__(
            nn.Linear(in_dim, out_dim, bias=False),
            nn.BatchNorm1d(out_dim),
            nn.ReLU(inplace=True),
            nn.Linear(out_dim, out_dim),
        )


class _Fusion(nn.Module, abc.ABC):
    def __init__(self, merged_dim: int, head: HeadFactory | None, out_dim: int | None) -> None:
        super().__init__()
        self.out_dim = int(out_dim) if out_dim is not None else int(merged_dim)
        if head is None and self.out_dim != merged_dim:
            raise ValueError(
                f"fusion: out_dim {self.out_dim} differs from the merged size {merged_dim} but there is no head"
            )
        self.head = head(merged_dim, self.out_dim) if head is not None else None

    @abc.abstractmethod
    def merge(self, cloud: torch.Tensor, image: torch.Tensor) -> torch.Tensor:
        """(B, Dc), (B, Di) -> (B, merged_dim)."""

    def forward(self, cloud: torch.Tensor, image: torch.Tensor) -> torch.Tensor:
        """(B, Dc), (B, Di) -> (B, out_dim)."""
        x = self.merge(cloud, image)
        return self.head(x) if self.head is not None else x


class ConcatFusion(_Fusion):
    """[cloud, image] (B, Dc + Di), optionally followed by ``head``."""

    def __init__(
        self, cloud_dim: int, image_dim: int, head: HeadFactory | None = None, out_dim: int | None = None
    ) -> None:
        super().__init__(cloud_dim + image_dim, head, out_dim)

    def merge(self, cloud: torch.Tensor, image: torch.Tensor) -> torch.Tensor:
        return torch.cat([cloud, image], dim=1)


class AddFusion(_Fusion):
    """cloud + image (B, D), optionally followed by ``head``; needs Dc == Di."""

    def __init__(
        self, cloud_dim: int, image_dim: int, head: HeadFactory | None = None, out_dim: int | None = None
    ) -> None:
        if cloud_dim != image_dim:
            raise ValueError(
                "fusion=add needs equal descriptor sizes, "
                f"got model.cloud_dim={cloud_dim} and model.image_dim={image_dim}"
            )
        super().__init__(cloud_dim, head, out_dim)

    def merge(self, cloud: torch.Tensor, image: torch.Tensor) -> torch.Tensor:
        return cloud + image
