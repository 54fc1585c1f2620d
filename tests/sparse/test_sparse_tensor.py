"""SparseTensor construction and the shared-coordinates contract."""

from __future__ import annotations

import pytest
import torch
from sparse_helpers import random_voxels

from minklocpp.sparse import KeyCodec, SparseTensor, StridedConv3d


def test_from_batch_sorts_rows_and_keeps_pairing() -> None:
    coords, feats = random_voxels(3, 6, 0.3, seed=0, low=-3)
    x = SparseTensor.from_batch(coords, feats)
    keys = x.C.tolist()
    assert keys == sorted(keys)
    original = {tuple(c): f for c, f in zip(coords.tolist(), feats.tolist())}
    assert all(original[tuple(c)] == f for c, f in zip(x.C.tolist(), x.F.tolist()))
    assert x.C.dtype == torch.int64 and x.batch_index.dtype == torch.int64
    assert torch.equal(x.batch_index, x.C[:, 0])
    assert x.stride == 1 and x.batch_size == 3 and len(x) == coords.shape[0]


def test_batch_size_and_empty_samples() -> None:
    coords = torch.tensor([[2, 0, 0, 0], [0, 1, 1, 1]], dtype=torch.int32)
    x = SparseTensor.from_batch(coords, torch.ones(2, 1))
    assert x.batch_size == 3
    assert SparseTensor.from_batch(coords, torch.ones(2, 1), batch_size=5).batch_size == 5
    with pytest.raises(ValueError, match="batch indices"):
        SparseTensor.from_batch(coords, torch.ones(2, 1), batch_size=2)
    empty = SparseTensor.from_batch(torch.zeros(0, 4, dtype=torch.int64), torch.zeros(0, 2), batch_size=2)
    assert len(empty) == 0 and empty.batch_size == 2


def test_invalid_inputs_raise() -> None:
    coords = torch.tensor([[0, 1, 2, 3], [0, 1, 2, 3]])
    with pytest.raises(ValueError, match="duplicate"):
        SparseTensor.from_batch(coords, torch.ones(2, 1))
    with pytest.raises(ValueError, match=r"\(M, 4\)"):
        SparseTensor.from_batch(coords[:, :3], torch.ones(2, 1))
    with pytest.raises(ValueError, match="feats"):
        SparseTensor.from_batch(coords[:1], torch.ones(2, 1))
    with pytest.raises(TypeError):
        SparseTensor.from_batch(coords.float(), torch.ones(2, 1))


def test_replace_feats_shares_coordinates_and_cache() -> None:
    coords, feats = random_voxels(2, 6, 0.3, seed=1)
    x = SparseTensor.from_batch(coords, feats)
    y = x.replace_feats(torch.zeros(len(x), 7))
    assert y.coordinates is x.coordinates and y.coordinates.cache is x.coordinates.cache
    assert y.F.shape == (len(x), 7)
    with pytest.raises(ValueError):
        x.replace_feats(torch.zeros(len(x) + 1, 2))
    assert torch.equal((x + x).F, 2 * x.F)
    with pytest.raises(ValueError, match="share"):
        _ = x + SparseTensor.from_batch(coords, feats)


def test_pooled_coordinates_are_multiples_of_the_stride() -> None:
    coords, feats = random_voxels(2, 9, 0.3, seed=2, low=-7)
    x = SparseTensor.from_batch(coords, feats.float())
    for expected in (2, 4, 8):
        x = StridedConv3d(x.F.shape[1], 2)(x)
        assert x.stride == expected
        assert bool((x.C[:, 1:] % expected == 0).all())
        assert x.C.tolist() == sorted(x.C.tolist())


def test_key_codec_round_trip_and_overflow() -> None:
    coords, _ = random_voxels(2, 6, 0.5, seed=3, low=-3)
    codec = KeyCodec.covering(coords, 2, margin=4)
    keys = codec.encode(coords)
    assert torch.equal(codec.decode(keys), coords)
    shifted = coords + torch.tensor([0, 1, -2, 3])
    assert torch.equal(codec.encode(shifted), keys + codec.delta(1, -2, 3))
    huge = torch.tensor([[0, -(2**30), -(2**30), -(2**30)], [0, 2**30, 2**30, 2**30]])
    with pytest.raises(ValueError, match="int64"):
        KeyCodec.covering(huge, 1)
