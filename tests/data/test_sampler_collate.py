"""The pair batch sampler, collate (quantisation, masks) and augmentations."""

from __future__ import annotations

import random

import numpy as np
import torch

from minklocpp.data import transforms as T
from minklocpp.data.datasets import Collate, quantize
from minklocpp.data.sampler import PairBatchSampler, generate_pair_batches, generate_place_batches, positives_per_anchor
from minklocpp.data.tuples import build_training_tuples


def _route_tuples(n: int = 60, spacing: float = 4.0):
    pos = np.c_[np.arange(n) * spacing, np.zeros(n)]
    return build_training_tuples([f"x/r/f/{i}.bin" for i in range(n)], np.arange(n), pos)


def test_batches_are_pairs_of_positives_covering_the_epoch():
    tuples = _route_tuples()
    positives = [t.positives for t in tuples.values()]
    batches = generate_pair_batches(positives, 8, random.Random(0))
    seen = []
    for b in batches:
        assert len(b) % 2 == 0 and len(b) >= 4 and len(b) <= 8
        for a, p in zip(b[::2], b[1::2]):
            assert p in tuples[a].positives
        seen += b
    # every element is used at least once (all have positives here); anchors are never repeated
    assert set(seen) == set(range(len(tuples)))
    anchors = [x for b in batches for x in b[::2]]
    assert len(anchors) == len(set(anchors))


def test_elements_without_positives_are_never_anchors():
    positives = [
        np.array([1]),
        np.array([0]),
        np.array([], dtype=np.int64),
        np.array([4]),
        np.array([3]),
        np.array([], dtype=np.int64),
    ]
    batches = generate_pair_batches(positives, 4, random.Random(3))
    used = {x for b in batches for x in b}
    assert 2 not in used and 5 not in used


def test_sampler_is_deterministic_per_epoch_and_resizable():
    positives = [t.positives for t in _route_tuples().values()]
    s = PairBatchSampler(positives, 8, seed=5)
    e0 = list(s)
    assert list(PairBatchSampler(positives, 8, seed=5)) == e0
    s.set_epoch(1)
    assert list(s) != e0
    s.batch_size = 12
    assert max(len(b) for b in s) == 12
    fixed = PairBatchSampler(positives, 8, seed=5, fixed_epoch=0)
    fixed.set_epoch(7)
    assert list(fixed) == e0


def test_ddp_shards_are_disjoint_and_equal():
    positives = [t.positives for t in _route_tuples(90).values()]
    full = PairBatchSampler(positives, 8, seed=1)
    shards = [list(PairBatchSampler(positives, 8, seed=1, rank=r, world_size=3)) for r in range(3)]
    assert len({len(s) for s in shards}) == 1
    flat = [tuple(b) for s in shards for b in s]
    assert len(flat) == len(set(flat))
    assert set(flat) <= {tuple(b) for b in full}


def _positives_in_batch(batch: list[int], positives) -> list[int]:
    """Brute force: per element of the batch, how many of its positives the batch holds."""
    return [sum(1 for o in batch if o != x and o in set(positives[x].tolist())) for x in batch]


def test_place_batches_give_every_member_of_a_group_its_positives():
    """Along a route with 4 m spacing and a 10 m radius, i, i+1, i+2 are mutual positives: groups of 3 are
    cliques where the route allows, so every element has >= 2 positives in its batch, and pairs give fewer."""
    tuples = _route_tuples(90)
    positives = [t.positives for t in tuples.values()]
    batches = generate_place_batches(positives, 12, random.Random(0), 3)
    for b in batches:
        assert len(b) == len(set(b)) and len(b) >= 6
        for g in range(0, len(b), 3):
            group = b[g : g + 3]
            assert all(p in tuples[group[0]].positives for p in group[1:])  # the anchor's positives
    counts = [c for b in batches for c in _positives_in_batch(b, positives)]
    assert np.mean(counts) >= 2.0 and sum(c >= 2 for c in counts) >= 0.9 * len(counts)
    assert positives_per_anchor(batches, positives) == np.mean(counts)
    pairs = generate_pair_batches(positives, 12, random.Random(0))
    assert positives_per_anchor(pairs, positives) < positives_per_anchor(batches, positives)
    assert set(x for b in batches for x in b) == set(range(len(tuples)))  # the whole epoch (a short group borrows)


def test_place_batches_fill_a_short_group_from_used_positives_never_twice_in_a_batch():
    # element 0 has positives 1..4; the others only 0: after the first group {0, a, b} the later anchors' only
    # positive is used, so their groups borrow it (once per batch) and stay short where the batch holds it
    positives = (
        [np.array([1, 2, 3, 4])]
        + [np.array([0]) for _ in range(4)]
        + [np.array([6, 7]), np.array([5, 7]), np.array([5, 6])]
    )
    for seed in range(20):
        for b in generate_place_batches(positives, 6, random.Random(seed), 3):
            assert len(b) == len(set(b))
            assert all(sum(1 for o in b if o in set(positives[x].tolist())) >= 1 for x in b)


def test_place_sampler_option_and_the_pair_default_unchanged():
    positives = [t.positives for t in _route_tuples().values()]
    rng = random.Random(5 * 1_000_003)
    assert list(PairBatchSampler(positives, 8, seed=5)) == generate_pair_batches(positives, 8, rng)
    s = PairBatchSampler(positives, 12, seed=5, per_place=4)
    assert list(s) == generate_place_batches(positives, 12, random.Random(5 * 1_000_003), 4)
    assert list(s) == list(PairBatchSampler(positives, 12, seed=5, per_place=4))  # deterministic per (seed, epoch)
    import pytest

    with pytest.raises(ValueError, match="positives_per_place"):
        PairBatchSampler(positives, 8, per_place=1)


def test_quantize_is_floor_and_unique():
    pts = np.array([[0.005, 0.0, 0.0], [0.009, 0.001, 0.0], [-0.001, 0.0, 0.0], [0.0, 0.0, 0.0]])
    assert quantize(pts, 0.01).tolist() == [[-1, 0, 0], [0, 0, 0]]


def test_collate_masks_and_coords():
    tuples = _route_tuples(10, spacing=6.0)
    samples = [
        {
            "id": i,
            "position": tuple(tuples[i].position),
            "cloud": np.random.default_rng(i).uniform(-1, 1, (50, 3)).astype(np.float32),
        }
        for i in (0, 1, 5, 9)
    ]
    batch = Collate(0.01, tuples)(samples)
    ids = [0, 1, 5, 9]
    for a in range(4):
        for b in range(4):
            d = abs(ids[a] - ids[b]) * 6.0
            assert bool(batch.positives_mask[a, b]) == (0 < d <= 10.0)
            assert bool(batch.negatives_mask[a, b]) == (d > 50.0)
    assert batch.coords.dtype == torch.int32 and batch.coords.shape[1] == 4
    for b, s in enumerate(samples):
        own = batch.coords[batch.coords[:, 0] == b, 1:].numpy()
        assert own.tolist() == quantize(s["cloud"], 0.01).tolist()
    assert batch.feats.shape == (batch.coords.shape[0], 1) and float(batch.feats.sum()) == batch.coords.shape[0]


def test_collate_skips_failed_elements_and_counts_them():
    tuples = _route_tuples(10, spacing=6.0)
    samples = [{"id": i, "position": (0.0, 0.0), "cloud": np.zeros((5, 3), np.float32)} for i in (0, 1, 2)] + [None]
    batch = Collate(0.01, tuples)(samples)
    assert batch.batch_size == 3 and batch.num_skipped == 1


def test_cloud_augmentations_do_what_they_say():
    rng = np.random.default_rng(0)
    pts = rng.uniform(-1, 1, (1000, 3))
    j = T.JitterPoints(0.001, 0.002)(pts, np.random.default_rng(1))
    assert 0 < np.abs(j - pts).max() <= 0.002 + 1e-12
    r = T.RemoveRandomPoints(0.1, 0.1)(pts, np.random.default_rng(1))
    assert ((r == 0).all(axis=1)).sum() == 100
    t = T.RandomTranslation(0.01)(pts, np.random.default_rng(1))
    d = t - pts
    assert np.allclose(d, d[0]) and 0 < np.abs(d[0]).max() < 0.06
    b = T.RemoveRandomBlock(p=1.0, scale=(0.2, 0.2), ratio=(1.0, 1.0))(pts, np.random.default_rng(2))
    removed = (b == 0).all(axis=1)
    xy = pts[removed][:, :2]
    assert 0.1 < removed.mean() < 0.3  # ~20% of a uniform square
    side = np.sqrt(0.2) * 2.0  # of the ~2 x 2 bounding box
    assert np.ptp(xy[:, 0]) <= side + 1e-9 and np.ptp(xy[:, 1]) <= side + 1e-9
    assert np.ptp(pts[removed][:, 2]) > 1.5  # over the full z range
    assert (T.RemoveRandomBlock(p=0.0)(pts, rng) == pts).all()
    rot = T.RandomRotationZ(5.0)(pts, np.random.default_rng(3))
    np.testing.assert_allclose(np.linalg.norm(rot[:, :2], axis=1), np.linalg.norm(pts[:, :2], axis=1))
    np.testing.assert_allclose(rot[:, 2], pts[:, 2])
    angle = np.degrees(np.arctan2(rot[0, 1], rot[0, 0]) - np.arctan2(pts[0, 1], pts[0, 0]))
    assert abs((angle + 180) % 360 - 180) <= 5.0
    flips = {
        tuple(np.sign(T.RandomFlip()(np.ones((1, 3)), np.random.default_rng(s))[0]).astype(int)) for s in range(50)
    }
    assert flips == {(1, 1, 1), (-1, 1, 1), (1, -1, 1)}


def test_compose_switches_off_null_entries():
    c = T.ComposeCloud({"a": T.JitterPoints(), "b": None})
    assert len(c) == 1


def test_image_transform_is_reproducible_and_normalised():
    img = np.random.default_rng(0).integers(0, 256, (24, 32, 3), dtype=np.uint8)
    tr = T.ImageTransform(size=(12, 16), color_jitter=(0.2, 0.2, 0.2, 0.1), erasing_p=0.5)
    a = tr(img, np.random.default_rng(5))
    b = tr(img, np.random.default_rng(5))
    c = tr(img, np.random.default_rng(6))
    assert a.shape == (3, 12, 16) and torch.equal(a, b) and not torch.equal(a, c)
    plain = T.ImageTransform()(img)
    expect = (
        torch.from_numpy(img).permute(2, 0, 1).float() / 255 - torch.tensor(T.IMAGENET_MEAN)[:, None, None]
    ) / torch.tensor(T.IMAGENET_STD)[:, None, None]
    torch.testing.assert_close(plain, expect)
