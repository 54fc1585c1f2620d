"""The convolutions cut every offset group into pieces of ``CHUNK_ROWS`` rows: any piece size gives the
sums of whole groups (to float64 rounding: a matrix product may round a row differently with another
number of rows, and a weight gradient sums the pieces of a group), and a dense conv3d on the active
voxels still agrees when every group is cut."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F
from sparse_helpers import at_voxels, dense_conv_weight, random_voxels, to_dense

from minklocpp.sparse import SparseTensor, StridedConv3d, SubmanifoldConv3d, TransposedConv3d
from minklocpp.sparse import functional


def _hand_made() -> SparseTensor:
    """Batch boundaries next to each other in key order, a sample without voxels (2), a line with
    most offsets empty, isolated voxels and a dense block whose groups are long enough to cut."""
    line = [[0, 0, 0, z] for z in range(-3, 4)]
    edges = [[0, 3, 3, 3], [0, 3, 3, 2], [1, -4, -4, -4], [1, -4, -4, -3], [1, 3, -4, 3], [1, -4, 0, 3]]
    block = [[3, x, y, z] for x in range(-2, 2) for y in range(-2, 2) for z in range(-2, 2)]
    coords = torch.tensor(line + edges + block)
    gen = torch.Generator().manual_seed(0)
    return SparseTensor.from_batch(
        coords, torch.randn(len(coords), 3, generator=gen, dtype=torch.float64), batch_size=4
    )


def _random() -> SparseTensor:
    coords, feats = random_voxels(2, 10, 0.3, seed=4, low=-5, channels=3)
    return SparseTensor.from_batch(coords, feats)


def _network(channels: int) -> torch.nn.ModuleList:
    torch.manual_seed(0)
    layers = [
        SubmanifoldConv3d(channels, 4, 3),
        StridedConv3d(4, 5),
        SubmanifoldConv3d(5, 6, 5),
        TransposedConv3d(6, 2),
    ]
    return torch.nn.ModuleList(layers).double()


def _run(x: SparseTensor, net: torch.nn.ModuleList) -> tuple[list[torch.Tensor], torch.Tensor, list[torch.Tensor]]:
    """Outputs of every layer, the input gradient and the weight gradients of a fixed loss."""
    net.zero_grad(set_to_none=True)
    feats = x.F.detach().clone().requires_grad_()
    t = SparseTensor(feats, x.coordinates)
    outputs = []
    for layer in net:
        t = layer(t)
        outputs.append(t.F)
    sum((o * torch.linspace(-1, 1, o.numel(), dtype=o.dtype).view_as(o)).sum() for o in outputs).backward()
    return [o.detach() for o in outputs], feats.grad, [m.weight.grad.clone() for m in net]


@pytest.mark.parametrize("make", [_hand_made, _random])
@pytest.mark.parametrize("chunk", [1, 2, 5])
def test_cut_groups_equal_whole_groups(make, chunk: int, monkeypatch: pytest.MonkeyPatch) -> None:
    x = make()
    net = _network(x.F.shape[1])
    monkeypatch.setattr(functional, "CHUNK_ROWS", 10**9)
    whole = _run(x, net)
    monkeypatch.setattr(functional, "CHUNK_ROWS", chunk)
    cut = _run(x, net)
    longest = max(b - a for m in x.coordinates.cache.values() if hasattr(m, "groups") for *_, a, b in m.groups)
    assert longest > chunk, "some group must be cut into pieces"
    for a, b in zip(whole[0] + [whole[1]] + whole[2], cut[0] + [cut[1]] + cut[2]):
        torch.testing.assert_close(b, a, rtol=1e-12, atol=1e-12)


def test_cut_groups_equal_dense_conv(monkeypatch: pytest.MonkeyPatch) -> None:
    """With every group cut into 3-row pieces the submanifold conv and its weight gradient equal conv3d's."""
    monkeypatch.setattr(functional, "CHUNK_ROWS", 3)
    x = _random()
    torch.manual_seed(1)
    conv = SubmanifoldConv3d(3, 4, 3).double()
    y = conv(x)
    weight = conv.weight.detach().clone().requires_grad_()
    dense = F.conv3d(to_dense(x, -8, 20), dense_conv_weight(weight, 3), padding=1)
    ref = at_voxels(dense, y, -8)
    torch.testing.assert_close(y.F, ref, rtol=0, atol=1e-10)
    probe = torch.randn_like(ref)
    (y.F * probe).sum().backward()
    (ref * probe).sum().backward()
    torch.testing.assert_close(conv.weight.grad, weight.grad, rtol=0, atol=1e-10)


def test_cut_groups_under_bf16_autocast_sum_in_fp32(monkeypatch: pytest.MonkeyPatch) -> None:
    """bf16 products of the pieces are summed in fp32: cutting changes the weight gradients by rounding only."""
    coords, _ = random_voxels(2, 10, 0.3, seed=5, low=-5)
    x = SparseTensor.from_batch(coords, torch.randn(coords.shape[0], 8))
    torch.manual_seed(2)
    layers = torch.nn.ModuleList([SubmanifoldConv3d(8, 8, 3), StridedConv3d(8, 8), TransposedConv3d(8, 4)])

    def grads(chunk: int) -> list[torch.Tensor]:
        monkeypatch.setattr(functional, "CHUNK_ROWS", chunk)
        layers.zero_grad(set_to_none=True)
        t = x
        with torch.autocast("cpu", dtype=torch.bfloat16):
            for m in layers:
                t = m(t)
        assert t.F.dtype == torch.float32
        t.F.square().sum().backward()
        return [m.weight.grad.clone() for m in layers]

    whole, cut = grads(10**9), grads(2)
    for a, b in zip(whole, cut):
        assert b.dtype == torch.float32
        assert float((a - b).norm() / a.norm()) < 1e-2
