"""Truncated Smooth-AP, the loss of MinkLoc3Dv2 (Komorowski, ICPR 2022), as a head of the multi-head loss.

Per anchor q of the batch, with similarity s(q, z) = -||e_q - e_z|| (raw Euclidean distance, the
authors' ``similarity='euclidean'``, no L2 normalisation):

* P(q): its positives in the batch, N(q): its negatives (pairs that are neither are ignored, and so
  is q itself); P_k(q): the ``positives_per_query`` positives most similar to q (all of them when
  q has fewer).
* For each i in P_k(q) the smoothed ranks (sigma(x) = sigmoid(x / tau))

      R(i, P) = 1 + sum_{j in P(q), j != i} sigma(s(q, j) - s(q, i))
      R(i, O) = R(i, P) + sum_{j in N(q)} sigma(s(q, j) - s(q, i))

  (R(i, P) ranks i among *all* positives, not only the k selected ones, as in the authors' code).
* AP(q) = mean_{i in P_k(q)} R(i, P) / R(i, O); the loss is 1 - mean_q AP(q) over the anchors with
  at least one positive.

"Truncated" is the restriction of the positives to the k closest: the far positives of a place
(another traversal 9 m away) are not pushed above every negative. Every negative enters the
denominator, but with tau = 0.01 a negative adds to it only when it lies within a few tau of a
selected positive's similarity or above it, so the loss, and its gradient, come from the hardest
negatives. The authors' settings (MinkLoc3Dv2 ``config_baseline_v2.txt``): tau1 = 0.01,
positives_per_query = 4. Their sigmoid clamps its exponent at +-50; ``torch.sigmoid`` differs from
it only below 2e-22.
"""

from __future__ import annotations

import torch

from minklocpp.arguments import number
from minklocpp.losses.triplet import HeadStats, MultiHeadTripletLoss


def select_positives(sim: torch.Tensor, positives_mask: torch.Tensor, k: int) -> tuple[torch.Tensor, torch.Tensor]:
    """(B, B) similarities, (B, B) bool positives -> (B, k') indices of each anchor's k' = min(k, B) most similar
    positives (chosen on detached similarities) and (B, k') bool, False where an anchor has fewer than k'."""
    top = sim.detach().masked_fill(~positives_mask, float("-inf")).topk(min(k, sim.shape[0]), dim=1).indices
    return top, positives_mask.gather(1, top)


class TruncatedSmoothAPHead:
    """One head: truncated Smooth-AP on one descriptor, with the statistics of :class:`HeadStats`.

    Statistics ("active" for this loss):
        num_triplets: anchors in the loss (at least one positive in the batch).
        num_active: anchors whose *hard* AP over their k selected positives is < 1, i.e. some
            negative is strictly closer to the anchor than one of those positives; an anchor whose
            ranking is already perfect still has a small smoothed loss, but no wrong order left
            to fix. This plays the role of the triplet loss's active (non-zero-loss) triplets for
            the dynamic batch size and the dominating-modality diagnostics.
        pos_dist: min / mean / max over the anchors of the distance to the farthest of their k
            selected positives; neg_dist: of the distance to their closest negative (anchors
            without a negative are left out of neg_dist).

    Args:
        tau: sigmoid temperature (the authors' tau1).
        positives_per_query: k, how many of the closest positives each anchor ranks.
    """

    def __init__(self, tau: float = 0.01, positives_per_query: int = 4) -> None:
        self.tau = number("tau", tau, minimum=0, strict_min=True)
        self.positives_per_query = number("positives_per_query", positives_per_query, integer=True, minimum=1)

    def __call__(
        self, embeddings: torch.Tensor, positives_mask: torch.Tensor, negatives_mask: torch.Tensor
    ) -> HeadStats:
        """embeddings (B, D); masks (B, B) bool. Returns the head's loss (0-d, with gradient) and statistics."""
        pos_mask, neg_mask = positives_mask.bool(), negatives_mask.bool()
        b = embeddings.shape[0]
        norm = float(embeddings.detach().norm(dim=1).mean()) if b else 0.0
        anchors = pos_mask.any(dim=1)
        if b == 0 or not bool(anchors.any()):
            return HeadStats(embeddings.sum() * 0.0, 0, 0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), norm)
        dist = torch.cdist(embeddings, embeddings)  # (B, B)
        sim = -dist
        # the k most similar positives of each anchor (padding entries, where an anchor has fewer, are masked below)
        top, valid = select_positives(sim, pos_mask, self.positives_per_query)  # (B, k), (B, k)
        s_top = sim.gather(1, top)  # (B, k)
        # sigma((s(q, j) - s(q, i)) / tau) for every anchor q, selected positive i and element j: (B, k, B)
        soft = torch.sigmoid((sim.unsqueeze(1) - s_top.unsqueeze(2)) / self.tau)
        not_self = torch.ones_like(soft, dtype=torch.bool).scatter_(2, top.unsqueeze(2), False)
        rank_pos = 1.0 + (soft * (pos_mask.unsqueeze(1) & not_self)).sum(dim=2)  # R(i, P): (B, k)
        rank_all = rank_pos + (soft * neg_mask.unsqueeze(1)).sum(dim=2)  # R(i, O): (B, k)
        ratio = torch.where(valid, rank_pos / rank_all, torch.zeros_like(rank_pos))
        n_valid = valid.sum(dim=1)
        ap = ratio[anchors].sum(dim=1) / n_valid[anchors]
        loss = 1.0 - ap.mean()

        with torch.no_grad():
            d = dist.detach()
            # an anchor is active when a negative is strictly closer than its farthest selected positive
            far_pos = (
                torch.where(valid, d.gather(1, top), torch.full_like(s_top, float("-inf"))).max(dim=1).values
            )  # (B,)
            near_neg = torch.where(neg_mask, d, torch.full_like(d, float("inf"))).min(dim=1).values  # (B,)
            active = anchors & (near_neg < far_pos)
            fp = far_pos[anchors]
            nn_ = near_neg[anchors & neg_mask.any(dim=1)]

        def mmm(x: torch.Tensor) -> tuple[float, float, float]:
            return (float(x.min()), float(x.mean()), float(x.max())) if x.numel() else (0.0, 0.0, 0.0)

        return HeadStats(loss, int(anchors.sum()), int(active.sum()), mmm(fp), mmm(nn_), norm)


class MultiHeadTruncatedSmoothAP(MultiHeadTripletLoss):
    """L = (1 - alpha - beta) L_F + alpha L_PC + beta L_RGB with a truncated Smooth-AP term per head.

    The weighting, the checks and the per-head statistics are those of :class:`MultiHeadTripletLoss`
    (the statistics of every head with a descriptor are computed, also at weight 0); only the head
    differs (:class:`TruncatedSmoothAPHead`).

    Args:
        alpha: weight of the cloud head; beta: of the image head.
        tau: sigmoid temperature (MinkLoc3Dv2: 0.01).
        positives_per_query: k closest positives ranked per anchor (MinkLoc3Dv2: 4).
    """

    def __init__(self, alpha: float = 0.5, beta: float = 0.0, tau: float = 0.01, positives_per_query: int = 4) -> None:
        super().__init__(alpha=alpha, beta=beta)
        self.head = TruncatedSmoothAPHead(tau, positives_per_query)
