"""Batch-hard triplet mining with masks and the multi-head triplet loss of MinkLoc++.

L = (1 - alpha - beta) * L_F + alpha * L_PC + beta * L_RGB, each term a batch-hard triplet
margin loss (pytorch-metric-learning's TripletMarginLoss with swap, Euclidean distance, mean over
triplets with non-zero loss) on its own descriptor. The statistics of every head are computed at
every step, also for a head whose weight is 0: they drive dynamic batch sizing and the
dominating-modality diagnostics.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch
from pytorch_metric_learning import distances, losses, reducers
from torch import nn

from minklocpp.arguments import number
from minklocpp.heads import HEADS


@dataclass
class MinedTriplets:
    """Hardest triplets: one per anchor that has >= 1 positive and >= 1 negative.

    Attributes:
        anchors, positives, negatives: (T,) int64 batch indices.
        pos_dist, neg_dist: (T,) float, distances anchor-hardest positive / anchor-hardest negative.
    """

    anchors: torch.Tensor
    positives: torch.Tensor
    negatives: torch.Tensor
    pos_dist: torch.Tensor
    neg_dist: torch.Tensor

    def __len__(self) -> int:
        return int(self.anchors.shape[0])


@torch.no_grad()
def mine_batch_hard(
    embeddings: torch.Tensor, positives_mask: torch.Tensor, negatives_mask: torch.Tensor
) -> MinedTriplets:
    """Batch-hard mining with masks (the authors' ``HardTripletMinerWithMasks``).

    For each anchor: the positive at the largest distance and the negative at the smallest one,
    Euclidean distance on the raw (not normalised) embeddings.

    Args:
        embeddings: (B, D).
        positives_mask, negatives_mask: (B, B) bool.
    """
    emb = embeddings.detach()
    dist = torch.cdist(emb, emb)
    pos_mask, neg_mask = positives_mask.bool(), negatives_mask.bool()
    hardest_pos_d, hardest_pos = torch.where(pos_mask, dist, torch.zeros_like(dist)).max(dim=1)
    hardest_neg_d, hardest_neg = torch.where(neg_mask, dist, torch.full_like(dist, float("inf"))).min(dim=1)
    keep = pos_mask.any(dim=1) & neg_mask.any(dim=1)
    a = torch.nonzero(keep).flatten()
    return MinedTriplets(a, hardest_pos[a], hardest_neg[a], hardest_pos_d[a], hardest_neg_d[a])


@dataclass
class HeadStats:
    """Statistics of one head on one batch (tensors are 0-d, detached except ``loss``)."""

    loss: torch.Tensor
    num_triplets: int
    num_active: int
    pos_dist: tuple[float, float, float]  # min, mean, max
    neg_dist: tuple[float, float, float]
    embedding_norm: float

    @property
    def active_fraction(self) -> float:
        return self.num_active / self.num_triplets if self.num_triplets else 0.0


class BatchHardTripletHead:
    """One head: mine the hardest triplets, then PML's triplet margin loss on them."""

    def __init__(self, margin: float = 0.2, swap: bool = True) -> None:
        self.margin = margin = number("margin", margin, minimum=0, strict_min=True)
        self.loss_fn = losses.TripletMarginLoss(
            margin=margin,
            swap=swap,
            distance=distances.LpDistance(normalize_embeddings=False, collect_stats=True),
            reducer=reducers.AvgNonZeroReducer(collect_stats=True),
        )

    def __call__(
        self, embeddings: torch.Tensor, positives_mask: torch.Tensor, negatives_mask: torch.Tensor
    ) -> HeadStats:
        mined = mine_batch_hard(embeddings, positives_mask, negatives_mask)
        norm = float(embeddings.detach().norm(dim=1).mean())
        if len(mined) == 0:
            return HeadStats(embeddings.sum() * 0.0, 0, 0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), norm)
        labels = torch.arange(embeddings.shape[0], device=embeddings.device)
        loss = self.loss_fn(embeddings, labels, (mined.anchors, mined.positives, mined.negatives))
        active = int(self.loss_fn.reducer.num_past_filter)

        def mmm(x: torch.Tensor) -> tuple[float, float, float]:
            return float(x.min()), float(x.mean()), float(x.max())

        return HeadStats(loss, len(mined), active, mmm(mined.pos_dist), mmm(mined.neg_dist), norm)


@dataclass
class LossOutput:
    """Total loss and the statistics of every head that has a descriptor."""

    total: torch.Tensor
    heads: dict[str, HeadStats] = field(default_factory=dict)
    weights: dict[str, float] = field(default_factory=dict)


def head_weights(alpha: float, beta: float) -> dict[str, float]:
    """The weight of each head in the paper's Eq. 1: fused 1 - alpha - beta, cloud alpha, image beta."""
    return {"fused": max(1.0 - alpha - beta, 0.0), "cloud": alpha, "image": beta}


class MultiHeadTripletLoss(nn.Module):
    """L = (1 - alpha - beta) L_F + alpha L_PC + beta L_RGB (the paper's Eq. 1, :func:`head_weights`).

    A term enters the total only when its weight is > 0; the statistics of all heads with a
    descriptor are always computed. ``alpha`` scales the cloud head and ``beta`` the image head.
    A single-modality model has no fused descriptor; its modality config sets the weights so
    that its own head carries the whole loss (e.g. cloud only: alpha=1, beta=0).
    """

    def __init__(self, alpha: float = 0.5, beta: float = 0.0, margin: float = 0.2, swap: bool = True) -> None:
        super().__init__()
        self.alpha = number("alpha", alpha, minimum=0, maximum=1)
        self.beta = number("beta", beta, minimum=0, maximum=1)
        if self.alpha + self.beta > 1.0 + 1e-9:
            raise ValueError(f"alpha + beta must be <= 1 (the fused weight is 1 - alpha - beta), got {alpha} + {beta}")
        self.head = BatchHardTripletHead(margin, swap)

    @property
    def weights(self) -> dict[str, float]:
        return head_weights(self.alpha, self.beta)

    def forward(
        self, descriptors: dict[str, torch.Tensor | None], positives_mask: torch.Tensor, negatives_mask: torch.Tensor
    ) -> LossOutput:
        """descriptors: name -> (B, D) or None; masks (B, B) bool."""
        weights = self.weights
        for name, w in weights.items():
            if w > 0 and descriptors.get(name) is None:
                raise ValueError(
                    f"loss: the {name} head has weight {w:g} but the model gives no {name} descriptor; "
                    f"set loss.alpha / loss.beta for this modality (the fused weight is 1 - alpha - beta)"
                )
        total = None
        heads = {}
        for name in HEADS:
            emb = descriptors.get(name)
            if emb is None:
                continue
            stats = self.head(emb, positives_mask, negatives_mask)
            heads[name] = stats
            if weights[name] > 0:
                term = weights[name] * stats.loss
                total = term if total is None else total + term
        return LossOutput(total, heads, weights)


class NonFiniteLossError(FloatingPointError):
    """A training loss is NaN or inf: the run stops (its weights would be spoilt by the step)."""


def check_finite_loss(out: LossOutput, where: str) -> None:
    """Raise :class:`NonFiniteLossError` if ``out.total`` is NaN or inf, naming ``where`` (the step) and the heads
    whose loss is not finite, with their weights; a None total (no weighted head) passes."""
    if out.total is None or bool(torch.isfinite(out.total.detach()).all()):
        return
    bad = [
        f"'{name}' (weight {out.weights.get(name, 0.0):g}, loss {float(s.loss.detach()):g})"
        for name, s in out.heads.items()
        if not bool(torch.isfinite(s.loss.detach()).all())
    ]
    heads = (
        f"the non-finite head loss: {', '.join(bad)}"
        if bad
        else "every head's loss is finite, their weighted sum is not"
    )
    raise NonFiniteLossError(
        f"training stopped: the loss is {float(out.total.detach()):g} at {where}; {heads}. No step was taken "
        "with it; lower the learning rate, check the data (validate.py) or resume from an earlier checkpoint"
    )
