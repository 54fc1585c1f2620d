"""Mining, the triplet heads and the multi-head weighting against brute-force loops."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import torch

from minklocpp.losses.triplet import BatchHardTripletHead, MultiHeadTripletLoss, head_weights, mine_batch_hard


def _masks(labels: list[int], ignore: set[tuple[int, int]] = frozenset()):
    """positives: same label, not self; negatives: different label, except pairs in ``ignore``."""
    b = len(labels)
    pos = torch.zeros(b, b, dtype=torch.bool)
    neg = torch.zeros(b, b, dtype=torch.bool)
    for i, j in itertools.product(range(b), range(b)):
        if i == j:
            continue
        if labels[i] == labels[j]:
            pos[i, j] = True
        elif (i, j) not in ignore and (j, i) not in ignore:
            neg[i, j] = True
    return pos, neg


def _brute(emb: np.ndarray, pos: np.ndarray, neg: np.ndarray, margin: float = 0.2, swap: bool = True):
    """Per anchor with a positive and a negative: hardest pair, relu(d_ap - min(d_an, d_pn) + m)."""
    d = lambda a, b: float(np.linalg.norm(emb[a] - emb[b]))  # noqa: E731
    losses, triplets = [], []
    for a in range(emb.shape[0]):
        ps = [j for j in range(emb.shape[0]) if pos[a, j]]
        ns = [j for j in range(emb.shape[0]) if neg[a, j]]
        if not ps or not ns:
            continue
        p = max(ps, key=lambda j: (d(a, j), -j))
        n = min(ns, key=lambda j: (d(a, j), j))
        an = min(d(a, n), d(p, n)) if swap else d(a, n)
        losses.append(max(d(a, p) - an + margin, 0.0))
        triplets.append((a, p, n))
    active = [x for x in losses if x > 0]
    return (sum(active) / len(active) if active else 0.0), triplets, len(active)


@pytest.fixture
def case():
    g = torch.Generator().manual_seed(0)
    emb = torch.randn(8, 5, generator=g, dtype=torch.float64)
    labels = [0, 0, 1, 1, 2, 2, 3, 3]
    pos, neg = _masks(labels, ignore={(0, 2), (4, 7)})
    return emb, pos, neg


def test_miner_picks_the_hardest_pairs(case):
    emb, pos, neg = case
    mined = mine_batch_hard(emb, pos, neg)
    _, triplets, _ = _brute(emb.numpy(), pos.numpy(), neg.numpy())
    got = list(zip(mined.anchors.tolist(), mined.positives.tolist(), mined.negatives.tolist()))
    assert got == triplets
    d = torch.cdist(emb, emb)
    torch.testing.assert_close(mined.pos_dist, d[mined.anchors, mined.positives])
    torch.testing.assert_close(mined.neg_dist, d[mined.anchors, mined.negatives])


def test_miner_skips_anchors_without_positive_or_negative():
    emb = torch.eye(4, dtype=torch.float64)
    pos, neg = _masks([0, 0, 1, 2])
    mined = mine_batch_hard(emb, pos, neg)
    assert mined.anchors.tolist() == [0, 1]  # 2 and 3 have no positive


@pytest.mark.parametrize("scale", [0.05, 0.3, 3.0])
def test_head_loss_and_active_count_match_brute_force(case, scale):
    emb, pos, neg = case
    emb = emb * scale
    stats = BatchHardTripletHead(margin=0.2, swap=True)(emb, pos, neg)
    loss, triplets, active = _brute(emb.numpy(), pos.numpy(), neg.numpy())
    assert stats.num_triplets == len(triplets)
    assert stats.num_active == active
    assert float(stats.loss) == pytest.approx(loss, rel=1e-9, abs=1e-12)
    assert stats.embedding_norm == pytest.approx(float(emb.norm(dim=1).mean()))


def test_swap_uses_the_positive_negative_distance():
    # anchor 0 at 0, positive 1 at 1, negative 2 at 1.05: d(a,n)=1.05 but d(p,n)=0.05
    emb = torch.tensor([[0.0], [1.0], [1.05], [5.0]], dtype=torch.float64)
    pos, neg = _masks([0, 0, 1, 1])
    on = BatchHardTripletHead(0.2, swap=True)(emb, pos, neg)
    off = BatchHardTripletHead(0.2, swap=False)(emb, pos, neg)
    assert float(on.loss) > float(off.loss)
    assert float(on.loss) == pytest.approx(_brute(emb.numpy(), pos.numpy(), neg.numpy(), swap=True)[0])


def test_loss_gradient_flows_and_zero_loss_when_separated():
    emb = torch.tensor([[0.0, 0.0], [0.01, 0.0], [10.0, 0.0], [10.01, 0.0]], dtype=torch.float64, requires_grad=True)
    pos, neg = _masks([0, 0, 1, 1])
    stats = BatchHardTripletHead()(emb, pos, neg)
    assert stats.num_active == 0 and float(stats.loss.detach()) == 0.0
    emb2 = torch.randn(6, 3, dtype=torch.float64, requires_grad=True)
    s2 = BatchHardTripletHead()(emb2 * 0.01, *_masks([0, 0, 1, 1, 2, 2]))
    s2.loss.backward()
    assert emb2.grad is not None and emb2.grad.abs().sum() > 0


@pytest.mark.parametrize("alpha,beta", [(0.5, 0.0), (0.0, 0.0), (0.2, 0.3), (1.0, 0.0)])
def test_multi_head_weighting(case, alpha, beta):
    emb, pos, neg = case
    g = torch.Generator().manual_seed(1)
    descs = {
        "fused": emb,
        "cloud": torch.randn(8, 3, generator=g, dtype=torch.float64) * 0.1,
        "image": torch.randn(8, 4, generator=g, dtype=torch.float64) * 0.1,
    }
    out = MultiHeadTripletLoss(alpha, beta)(descs, pos, neg)
    expect = sum(
        w * _brute(descs[k].numpy(), pos.numpy(), neg.numpy())[0]
        for k, w in (("fused", 1 - alpha - beta), ("cloud", alpha), ("image", beta))
    )
    assert float(out.total) == pytest.approx(expect, rel=1e-9)
    assert set(out.heads) == {"fused", "cloud", "image"}  # stats of every head, also with weight 0
    for k in out.heads:
        assert out.heads[k].num_active == _brute(descs[k].numpy(), pos.numpy(), neg.numpy())[2]


@pytest.mark.parametrize(
    "alpha,beta,margin,match",
    [
        (-0.1, 0.0, 0.2, "^alpha must be >= 0, got -0.1"),
        (0.5, 1.2, 0.2, "^beta must be <= 1, got 1.2"),
        (0.7, 0.4, 0.2, r"^alpha \+ beta must be <= 1 \(the fused weight is 1 - alpha - beta\), got 0.7 \+ 0.4"),
        ("abc", 0.0, 0.2, "^alpha must be a number, got 'abc'"),
        (0.5, 0.0, 0.0, "^margin must be > 0, got 0.0"),
    ],
)
def test_bad_weights_fail_naming_the_argument(alpha, beta, margin, match):
    """The loss names its argument; the task that builds it from ``loss`` names the full key
    (tests/test_config_checks.py)."""
    with pytest.raises(ValueError, match=match):
        MultiHeadTripletLoss(alpha, beta, margin)


def test_the_head_weights_are_eq_1():
    assert head_weights(0.25, 0.5) == {"fused": 0.25, "cloud": 0.25, "image": 0.5}
    assert MultiHeadTripletLoss(0.25, 0.5).weights == head_weights(0.25, 0.5)
    assert head_weights(1.0, 0.0) == {"fused": 0.0, "cloud": 1.0, "image": 0.0}


def test_missing_descriptor_with_weight_fails_clearly(case):
    emb, pos, neg = case
    with pytest.raises(ValueError, match="fused head has weight"):
        MultiHeadTripletLoss(0.5, 0.0)({"fused": None, "cloud": emb, "image": None}, pos, neg)
    out = MultiHeadTripletLoss(1.0, 0.0)({"fused": None, "cloud": emb, "image": None}, pos, neg)
    assert set(out.heads) == {"cloud"}
