"""Truncated Smooth-AP (MinkLoc3Dv2's loss) against a brute-force loop implementation on hand-made embeddings."""

from __future__ import annotations

import math

import pytest
import torch

from minklocpp.losses.smoothap import MultiHeadTruncatedSmoothAP, TruncatedSmoothAPHead
from test_triplet import _masks  # the brute-force masks of the triplet tests


def _brute(emb: torch.Tensor, pos: torch.Tensor, neg: torch.Tensor, tau: float, k: int):
    """The definition, one anchor and one positive at a time (scalar torch ops, so it has a gradient too).

    Returns loss, anchors, active anchors, [farthest selected positive distance], [closest negative distance].
    """
    b = emb.shape[0]

    def s(i: int, j: int) -> torch.Tensor:
        return -torch.sqrt(((emb[i] - emb[j]) ** 2).sum())

    def sig(x: torch.Tensor) -> torch.Tensor:
        return 1.0 / (1.0 + torch.exp(-x / tau))

    aps, active, far, near = [], 0, [], []
    for q in range(b):
        ps = [j for j in range(b) if pos[q, j]]
        ns = [j for j in range(b) if neg[q, j]]
        if not ps:
            continue
        chosen = sorted(ps, key=lambda j: -float(s(q, j).detach()))[:k]
        terms = []
        for i in chosen:
            r_p = 1.0 + sum((sig(s(q, j) - s(q, i)) for j in ps if j != i), torch.zeros((), dtype=emb.dtype))
            r_o = r_p + sum((sig(s(q, j) - s(q, i)) for j in ns), torch.zeros((), dtype=emb.dtype))
            terms.append(r_p / r_o)
        aps.append(sum(terms) / len(terms))
        worst = max(-float(s(q, i).detach()) for i in chosen)
        far.append(worst)
        if ns:
            best_neg = min(-float(s(q, j).detach()) for j in ns)
            near.append(best_neg)
            active += best_neg < worst
    loss = 1.0 - sum(aps) / len(aps)
    return loss, len(aps), active, far, near


@pytest.fixture
def case():
    """10 elements, 4 places; place 0 has 4 members (3 positives each: more than k=2), place 3 a single
    member (element 8: no positive, not an anchor); some pairs are neither positive nor negative, and
    element 9 (place 2) has no negative at all."""
    g = torch.Generator().manual_seed(3)
    labels = [0, 0, 0, 0, 1, 1, 2, 2, 3, 2]
    centres = torch.randn(4, 6, generator=g, dtype=torch.float64)
    emb = centres[labels] + 0.6 * torch.randn(len(labels), 6, generator=g, dtype=torch.float64)
    ignore = {(0, 4), (2, 6), (5, 7)} | {(9, j) for j in range(9)}
    pos, neg = _masks(labels, ignore)
    return emb, pos, neg


@pytest.mark.parametrize("tau,k", [(0.01, 4), (0.1, 2), (1.0, 1), (0.5, 3)])
def test_loss_statistics_and_gradient_match_the_loops(case, tau, k):
    emb, pos, neg = case
    a = emb.clone().requires_grad_(True)
    stats = TruncatedSmoothAPHead(tau, k)(a, pos, neg)
    b = emb.clone().requires_grad_(True)
    loss, n_anchors, n_active, far, near = _brute(b, pos, neg, tau, k)
    assert float(stats.loss.detach()) == pytest.approx(float(loss.detach()), rel=1e-10, abs=1e-12)
    assert stats.num_triplets == n_anchors == 9  # element 8 (place 3) has no positive
    assert stats.num_active == n_active
    assert stats.pos_dist == pytest.approx((min(far), sum(far) / len(far), max(far)))
    assert stats.neg_dist == pytest.approx((min(near), sum(near) / len(near), max(near)))
    stats.loss.backward()
    loss.backward()
    torch.testing.assert_close(a.grad, b.grad, rtol=1e-8, atol=1e-10)


def test_a_hand_computed_value():
    """1-D: anchor 0 at 0, its positive 1 at 1, a negative 2 at 0.5 (nearer than the positive) and a
    negative 3 at 3. tau = 1: R(1, P) = 1, R(1, O) = 1 + sigmoid(-0.5 + 1) + sigmoid(-3 + 1)."""
    emb = torch.tensor([[0.0], [1.0], [0.5], [3.0]], dtype=torch.float64)
    pos = torch.zeros(4, 4, dtype=torch.bool)
    pos[0, 1] = True
    neg = torch.zeros(4, 4, dtype=torch.bool)
    neg[0, 2] = neg[0, 3] = True
    stats = TruncatedSmoothAPHead(tau=1.0, positives_per_query=4)(emb, pos, neg)
    sig = lambda x: 1 / (1 + math.exp(-x))  # noqa: E731
    assert float(stats.loss) == pytest.approx(1 - 1 / (1 + sig(0.5) + sig(-2.0)))
    assert (stats.num_triplets, stats.num_active) == (1, 1)
    assert stats.pos_dist == pytest.approx((1.0, 1.0, 1.0)) and stats.neg_dist == pytest.approx((0.5, 0.5, 0.5))


def test_a_perfect_ranking_has_no_active_anchor_and_almost_no_loss():
    """Places far apart: every positive is closer than every negative by >> tau."""
    emb = torch.tensor([[0.0, 0.0], [0.1, 0.0], [5.0, 5.0], [5.0, 5.1], [-5.0, 5.0], [-5.1, 5.0]], dtype=torch.float64)
    pos, neg = _masks([0, 0, 1, 1, 2, 2])
    stats = TruncatedSmoothAPHead(tau=0.01, positives_per_query=4)(emb.requires_grad_(True), pos, neg)
    assert stats.num_triplets == 6 and stats.num_active == 0 and stats.active_fraction == 0.0
    assert 0.0 <= float(stats.loss.detach()) < 1e-12
    # swapping a positive and a negative makes exactly the anchors that see the wrong order active
    emb2 = emb.detach().clone()
    emb2[1] = torch.tensor([5.0, 5.05])  # element 1 now sits inside place 1's cluster
    stats2 = TruncatedSmoothAPHead(tau=0.01, positives_per_query=4)(emb2, pos, neg)
    loss2, _, active2, _, _ = _brute(emb2, pos, neg, 0.01, 4)
    assert (
        stats2.num_active == active2 == 4
    )  # 0 (2 and 3 are nearer than 1), 1, and 2 and 3 (1 is nearer than their positive)
    assert float(stats2.loss) == pytest.approx(float(loss2))


def test_float32_large_batch_is_finite_with_duplicates():
    """cdist takes its matrix-product path above 25 rows; identical embeddings (distance 0) must not give NaN
    gradients."""
    g = torch.Generator().manual_seed(0)
    labels = [i // 2 for i in range(64)]
    emb = torch.randn(32, 16, generator=g)[labels].clone()  # positives identical to each other
    emb[::3] += 0.01 * torch.randn(emb[::3].shape, generator=g)
    pos, neg = _masks(labels)
    x = emb.requires_grad_(True)
    stats = TruncatedSmoothAPHead()(x, pos, neg)
    stats.loss.backward()
    assert torch.isfinite(stats.loss.detach()) and torch.isfinite(x.grad).all()
    loss, *_ = _brute(emb.detach().double(), pos, neg, 0.01, 4)
    assert float(stats.loss.detach()) == pytest.approx(float(loss), abs=1e-4)


def test_multi_head_weights_and_statistics_of_every_head(case):
    emb, pos, neg = case
    g = torch.Generator().manual_seed(1)
    descs = {
        "fused": emb,
        "cloud": emb + 0.3 * torch.randn(emb.shape, generator=g, dtype=emb.dtype),
        "image": emb.flip(0).clone(),
    }
    loss = MultiHeadTruncatedSmoothAP(alpha=0.3, beta=0.2, tau=0.1, positives_per_query=2)
    out = loss(descs, pos, neg)
    per_head = {n: _brute(d, pos, neg, 0.1, 2) for n, d in descs.items()}
    expected = 0.5 * per_head["fused"][0] + 0.3 * per_head["cloud"][0] + 0.2 * per_head["image"][0]
    assert float(out.total) == pytest.approx(float(expected))
    assert out.weights == pytest.approx({"fused": 0.5, "cloud": 0.3, "image": 0.2})
    for name, s in out.heads.items():
        assert s.num_active == per_head[name][2]
    # a head with weight 0 is not in the total, but its statistics are computed (the diagnostics read them)
    out0 = MultiHeadTruncatedSmoothAP(alpha=0.5, beta=0.0, tau=0.1, positives_per_query=2)(descs, pos, neg)
    assert float(out0.total) == pytest.approx(float(0.5 * per_head["fused"][0] + 0.5 * per_head["cloud"][0]))
    assert set(out0.heads) == {"fused", "cloud", "image"} and out0.heads["image"].num_triplets == 9


def test_no_positive_in_the_batch_gives_a_zero_loss_with_a_graph():
    emb = torch.randn(4, 3, requires_grad=True)
    stats = TruncatedSmoothAPHead()(emb, torch.zeros(4, 4, dtype=torch.bool), ~torch.eye(4, dtype=torch.bool))
    assert float(stats.loss.detach()) == 0.0 and stats.num_triplets == 0 and stats.loss.requires_grad


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"tau": 0.0}, "^tau must be > 0, got 0.0"),
        ({"positives_per_query": 0}, "^positives_per_query must be >= 1, got 0"),
        ({"positives_per_query": 1.5}, "^positives_per_query must be an integer, got 1.5"),
    ],
)
def test_bad_settings_are_refused_naming_the_argument(kwargs, match):
    """The head names its argument; the task that builds it from ``loss`` names the full key
    (tests/test_config_checks.py)."""
    with pytest.raises(ValueError, match=match):
        TruncatedSmoothAPHead(**kwargs)
