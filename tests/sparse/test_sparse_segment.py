"""Segment reductions against plain per-sample loops."""

from __future__ import annotations

import pytest
import torch

from minklocpp.sparse import segment_count, segment_max, segment_mean, segment_pad, segment_sum


def _data(sorted_rows: bool) -> tuple[torch.Tensor, torch.Tensor, int]:
    gen = torch.Generator().manual_seed(0)
    batch_index = torch.tensor([0, 0, 0, 2, 2, 3, 3, 3, 3, 0, 2])  # sample 1 has no rows
    if sorted_rows:
        batch_index = batch_index.sort().values
    feats = torch.randn(batch_index.shape[0], 5, generator=gen, dtype=torch.float64)
    return feats, batch_index, 5  # sample 4 has no rows either


@pytest.mark.parametrize("sorted_rows", [True, False])
def test_sum_mean_count(sorted_rows: bool) -> None:
    feats, bi, b = _data(sorted_rows)
    for s in range(b):
        rows = feats[bi == s]
        assert segment_count(bi, b)[s] == rows.shape[0]
        assert torch.allclose(segment_sum(feats, bi, b)[s], rows.sum(0))
        expected = rows.mean(0) if rows.shape[0] else torch.zeros(5, dtype=feats.dtype)
        assert torch.allclose(segment_mean(feats, bi, b)[s], expected)


@pytest.mark.parametrize("sorted_rows", [True, False])
def test_max_and_its_gradient(sorted_rows: bool) -> None:
    feats, bi, b = _data(sorted_rows)
    feats = feats.clone()
    feats[bi == 3] = torch.relu(feats[bi == 3]) * 0  # all-zero sample: ties everywhere
    feats.requires_grad_()
    out = segment_max(feats, bi, b)
    out.sum().backward()
    expected_grad = torch.zeros_like(feats)
    for s in range(b):
        rows = torch.nonzero(bi == s).squeeze(1)
        if rows.numel() == 0:
            assert torch.equal(out[s], torch.zeros(5, dtype=feats.dtype))
            continue
        for c in range(5):
            values = feats[rows, c].detach()
            assert out[s, c] == values.max()
            first = rows[int(torch.nonzero(values == values.max())[0])]
            expected_grad[first, c] = 1
    assert torch.equal(feats.grad, expected_grad)


@pytest.mark.parametrize("sorted_rows", [True, False])
def test_pad(sorted_rows: bool) -> None:
    feats, bi, b = _data(sorted_rows)
    feats.requires_grad_()
    padded, mask = segment_pad(feats, bi, b, pad_value=-1.0)
    n_max = int(torch.bincount(bi).max())
    assert padded.shape == (b, n_max, 5) and mask.shape == (b, n_max) and mask.dtype == torch.bool
    for s in range(b):
        rows = feats[bi == s]
        k = rows.shape[0]
        assert torch.equal(padded[s, :k], rows) and bool(mask[s, :k].all())
        assert bool((padded[s, k:] == -1).all()) and not bool(mask[s, k:].any())
    (padded * mask.unsqueeze(-1)).sum().backward()
    assert torch.equal(feats.grad, torch.ones_like(feats))


def test_empty_input() -> None:
    feats, bi = torch.zeros(0, 3), torch.zeros(0, dtype=torch.int64)
    assert torch.equal(segment_max(feats, bi, 2), torch.zeros(2, 3))
    assert torch.equal(segment_mean(feats, bi, 2), torch.zeros(2, 3))
    padded, mask = segment_pad(feats, bi, 2)
    assert padded.shape == (2, 0, 3) and mask.shape == (2, 0)
