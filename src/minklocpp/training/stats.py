"""Per-epoch accumulation of the loss heads' statistics (one source of truth for logging,
dynamic batch sizing and the dominating-modality diagnostics)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import torch

from minklocpp.heads import HEADS
from minklocpp.losses.triplet import LossOutput

# columns of the per-head sums
_FIELDS = ("batches", "triplets", "active", "loss", "pos_dist", "neg_dist", "embedding_norm")


@dataclass
class HeadEpochSummary:
    """Means over the batches of one epoch for one head.

    ``active_fraction`` is mean(active) / mean(triplets), the authors' ratio of means.
    """

    batches: int
    triplets: float
    active: float
    loss: float
    pos_dist: float
    neg_dist: float
    embedding_norm: float

    @property
    def active_fraction(self) -> float:
        return self.active / self.triplets if self.triplets > 0 else 0.0


@dataclass
class EpochStats:
    """Sums of the per-batch head statistics over an epoch (a (heads, fields) float64 tensor)."""

    sums: torch.Tensor = field(default_factory=lambda: torch.zeros(len(HEADS), len(_FIELDS), dtype=torch.float64))
    loss_sum: float = 0.0
    loss_batches: int = 0

    def reset(self) -> None:
        self.sums.zero_()
        self.loss_sum, self.loss_batches = 0.0, 0

    def update(self, out: LossOutput) -> None:
        for h, name in enumerate(HEADS):
            s = out.heads.get(name)
            if s is None:
                continue
            row = torch.tensor(
                [
                    1.0,
                    s.num_triplets,
                    s.num_active,
                    float(s.loss.detach()),
                    s.pos_dist[1],
                    s.neg_dist[1],
                    s.embedding_norm,
                ],
                dtype=torch.float64,
            )
            self.sums[h] += row
        if out.total is not None:
            self.loss_sum += float(out.total.detach())
            self.loss_batches += 1

    def summary(
        self, reduce_sum: Callable[[torch.Tensor], torch.Tensor] | None = None
    ) -> dict[str, HeadEpochSummary | float]:
        """Head name -> summary (heads that saw no batch are omitted), plus ``"loss"`` (mean total).

        Args:
            reduce_sum: sums a tensor over processes (DDP); identity if None.
        """
        extra = torch.tensor([self.loss_sum, float(self.loss_batches)], dtype=torch.float64)
        sums = torch.cat([self.sums.flatten(), extra])
        if reduce_sum is not None:
            sums = reduce_sum(sums)
        table = sums[: self.sums.numel()].reshape(self.sums.shape)
        out: dict[str, HeadEpochSummary | float] = {}
        for h, name in enumerate(HEADS):
            n = float(table[h, 0])
            if n > 0:
                means = (table[h] / n).tolist()
                out[name] = HeadEpochSummary(int(n), *means[1:])
        out["loss"] = float(sums[-2] / sums[-1]) if float(sums[-1]) > 0 else float("nan")
        return out
