"""The spconv backend equals the torch backend (forward and backward) on the same weights."""

from __future__ import annotations

import sys

import pytest
import torch
from sparse_helpers import random_voxels

from minklocpp.sparse import (
    SparseTensor,
    SpconvBackend,
    StridedConv3d,
    SubmanifoldConv3d,
    TorchBackend,
    TransposedConv3d,
)


def test_missing_spconv_raises_a_helpful_import_error(monkeypatch: pytest.MonkeyPatch) -> None:
    for name in [m for m in sys.modules if m == "spconv" or m.startswith("spconv.")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "spconv", None)
    with pytest.raises(ImportError, match=r"pip install spconv.*\[spconv\]"):
        SpconvBackend()


def _run(backend, coords, feats, seed: int):
    torch.manual_seed(seed)
    layers = [
        SubmanifoldConv3d(3, 4, 5, backend),
        SubmanifoldConv3d(4, 4, 1, backend),
        StridedConv3d(4, 6, backend),
        SubmanifoldConv3d(6, 6, 3, backend),
        StridedConv3d(6, 5, backend),
        SubmanifoldConv3d(5, 5, 3, backend),
        TransposedConv3d(5, 6, backend),
        TransposedConv3d(6, 2, backend),
    ]
    for layer in layers:
        layer.to(feats.dtype)
    leaf = feats.clone().requires_grad_()
    x = SparseTensor.from_batch(coords, leaf)
    y = x
    for layer in layers:
        y = layer(y)
    weights = torch.linspace(-1, 1, y.F.numel(), dtype=feats.dtype).view_as(y.F)
    (y.F * weights).sum().backward()
    return y, leaf.grad, [layer.weight.grad for layer in layers]


@pytest.mark.parametrize(("dtype", "tol"), [(torch.float64, 1e-10), (torch.float32, 1e-4)])
def test_spconv_matches_torch_backend(dtype: torch.dtype, tol: float) -> None:
    pytest.importorskip("spconv.pytorch", reason="spconv is not installed (optional: pip install spconv)")
    torch.set_num_threads(2)  # spconv alone races with 2 threads; the backend must pin it to 1
    coords, feats = random_voxels(2, 12, 0.2, seed=0, low=-5, dtype=dtype)
    y_t, gx_t, gw_t = _run(TorchBackend(), coords, feats, seed=1)
    y_s, gx_s, gw_s = _run(SpconvBackend(), coords, feats, seed=1)
    assert torch.get_num_threads() == 2
    assert torch.equal(y_t.C, y_s.C)
    scale = max(1.0, y_t.F.abs().max().item())
    assert (y_t.F - y_s.F).abs().max().item() <= tol * scale
    assert (gx_t - gx_s).abs().max().item() <= tol * max(1.0, gx_t.abs().max().item())
    for a, b in zip(gw_t, gw_s):
        assert (a - b).abs().max().item() <= tol * max(1.0, a.abs().max().item())


def test_spconv_pools_one_set_twice_and_survives_deepcopy() -> None:
    pytest.importorskip("spconv.pytorch", reason="spconv is not installed (optional: pip install spconv)")
    import copy

    coords, feats = random_voxels(2, 10, 0.2, seed=3, low=-4)
    x = SparseTensor.from_batch(coords, feats)
    backend = copy.deepcopy(SpconvBackend())
    results = []
    for b in (TorchBackend(), backend):
        torch.manual_seed(0)
        down_a, down_b = StridedConv3d(3, 4, b).double(), StridedConv3d(3, 4, b).double()
        up = TransposedConv3d(4, 3, b).double()
        xb = x.replace_feats(x.F.clone())
        a, c = down_a(xb), down_b(xb)
        results.append((a.F, c.F, up(c).F))
    for t, s in zip(*results):
        assert torch.allclose(t, s, atol=1e-12)
