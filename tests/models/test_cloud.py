"""MinkFPN (the MinkLoc++ cloud branch): structure, parameter count, init, invariances, backends."""

from __future__ import annotations

import functools
import math
from collections.abc import Iterator

import pytest
import torch

from minklocpp.models.cloud import BasicBlock, ECABasicBlock, MinkFPN
from minklocpp.sparse import (
    SparseBatchNorm,
    SparseTensor,
    SpconvBackend,
    StridedConv3d,
    SubmanifoldConv3d,
    TorchBackend,
    TransposedConv3d,
    segment_mean,
)


@pytest.fixture(autouse=True)
def single_threaded() -> Iterator[None]:
    """Tiny ops run much faster single-threaded on a shared 2-core machine; results are unaffected."""
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(previous)


def _clouds(batch: int = 2, points: int = 400, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    """Voxels of random points on a few planes in a 40^3 box, constant features (as MinkLoc++)."""
    gen = torch.Generator().manual_seed(seed)
    coords = []
    for b in range(batch):
        t = torch.rand(points, 2, generator=gen) * 40
        axis = torch.randint(0, 3, (points,), generator=gen)
        level = torch.randint(0, 4, (points,), generator=gen).float() * 10
        xyz = torch.stack([t[:, 0], t[:, 1], level], 1)
        xyz = torch.stack([torch.roll(row, int(a)) for row, a in zip(xyz, axis)])
        v = torch.unique(xyz.floor().long() - 20, dim=0)
        coords.append(torch.cat([torch.full((len(v), 1), b), v], 1))
    c = torch.cat(coords)
    return c, torch.ones(c.shape[0], 1)


def _count(module: torch.nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())


@pytest.mark.parametrize(("out_channels", "expected"), [(128, 646_121), (256, 1_055_721)])
def test_parameter_count(out_channels: int, expected: int) -> None:
    model = MinkFPN(out_channels=out_channels)
    assert _count(model) == expected
    top_down = _count(model.conv1x1) + _count(model.tconvs)
    assert _count(model) - top_down == 498_665  # stem + three stages, ECA included
    assert top_down == 2 * 64 * out_channels + 8 * out_channels**2


def test_structure_follows_minkloc() -> None:
    model = MinkFPN()
    assert model.conv0.kernel_size == 5 and model.conv0.weight.shape == (125, 1, 32)
    assert [c.weight.shape for c in model.convs] == [(8, 32, 32), (8, 32, 32), (8, 64, 64)]
    blocks = [stage[0] for stage in model.blocks]
    assert all(isinstance(b, ECABasicBlock) for b in blocks)
    assert [b.downsample is not None for b in blocks] == [False, True, False]
    assert blocks[1].downsample[0].weight.shape == (1, 32, 64)
    assert [b.eca.conv.kernel_size for b in blocks] == [(3,), (3,), (3,)]
    assert [c.weight.shape for c in model.conv1x1] == [(1, 64, 128), (1, 64, 128)]
    assert [c.weight.shape for c in model.tconvs] == [(8, 128, 128)]
    assert model.output_stride == 4


def test_initialisation() -> None:
    torch.manual_seed(0)
    model = MinkFPN()
    for m in model.modules():
        if isinstance(m, (SubmanifoldConv3d, StridedConv3d)):
            volume, c_in, c_out = m.weight.shape
            fan = c_in if volume == 1 else volume * c_out
            assert abs(m.weight.std().item() / math.sqrt(2 / fan) - 1) < 0.25
        elif isinstance(m, TransposedConv3d):
            bound = 1 / math.sqrt(8 * m.out_channels)
            assert 0.9 * bound < m.weight.abs().max().item() <= bound
        elif isinstance(m, SparseBatchNorm):
            assert torch.equal(m.weight, torch.ones_like(m.weight)) and torch.equal(m.bias, torch.zeros_like(m.bias))


@pytest.mark.parametrize(("num_top_down", "stride"), [(0, 8), (1, 4), (2, 2), (3, 1)])
def test_output_level_and_backward(num_top_down: int, stride: int) -> None:
    coords, feats = _clouds()
    torch.manual_seed(0)
    model = MinkFPN(out_channels=16, num_top_down=num_top_down)
    x = SparseTensor.from_batch(coords, feats)
    y = model(x)
    assert y.stride == stride and y.F.shape[1] == 16
    level = x.coordinates
    while level.stride < stride:
        level = level.child
    assert y.coordinates is level
    segment_mean(y.F, y.batch_index, y.batch_size).pow(2).sum().backward()
    for name, p in model.named_parameters():
        assert p.grad is not None and torch.isfinite(p.grad).all(), name


@pytest.mark.parametrize("train", [True, False])
def test_point_order_invariance(train: bool) -> None:
    coords, feats = _clouds(batch=3)
    torch.manual_seed(0)
    model = MinkFPN(out_channels=32).to(torch.float64).train(train)
    perm = torch.randperm(coords.shape[0], generator=torch.Generator().manual_seed(1))
    a = model(SparseTensor.from_batch(coords, feats.double()))
    b = model(SparseTensor.from_batch(coords[perm], feats[perm].double()))
    rows_a = {tuple(c): f for c, f in zip(a.C.tolist(), a.F.tolist())}
    rows_b = {tuple(c): f for c, f in zip(b.C.tolist(), b.F.tolist())}
    assert rows_a.keys() == rows_b.keys()
    assert all(torch.allclose(torch.tensor(rows_a[k]), torch.tensor(rows_b[k]), atol=1e-12) for k in rows_a)
    mean_a = segment_mean(a.F, a.batch_index, a.batch_size)
    mean_b = segment_mean(b.F, b.batch_index, b.batch_size)
    assert torch.allclose(mean_a, mean_b, atol=1e-12)


def test_samples_are_independent_in_eval_mode() -> None:
    """A cloud's descriptor does not depend on the other clouds of the batch (BN in eval mode)."""
    coords, feats = _clouds(batch=2)
    torch.manual_seed(0)
    model = MinkFPN(out_channels=16).double().eval()
    both = model(SparseTensor.from_batch(coords, feats.double()))
    first = coords[:, 0] == 0
    alone = model(SparseTensor.from_batch(coords[first], feats[first].double(), batch_size=1))
    mean_both = segment_mean(both.F, both.batch_index, 2)[0]
    assert torch.allclose(mean_both, segment_mean(alone.F, alone.batch_index, 1)[0], atol=1e-12)


def test_block_factories_and_hydra_config() -> None:
    from hydra.utils import instantiate
    from omegaconf import OmegaConf

    plain = MinkFPN(out_channels=16, block=functools.partial(BasicBlock, bn_momentum=0.05))
    assert all(type(stage[0]) is BasicBlock for stage in plain.blocks)
    assert plain.blocks[0][0].norm1.momentum == 0.05
    assert _count(MinkFPN()) - _count(MinkFPN(block=BasicBlock)) == 3 * 3  # three ECA Conv1d(k=3)
    cfg = OmegaConf.create(
        {
            "_target_": "minklocpp.models.cloud.MinkFPN",
            "out_channels": 256,
            "block": {"_target_": "minklocpp.models.cloud.ECABasicBlock", "_partial_": True},
            "backend": {"_target_": "minklocpp.sparse.TorchBackend"},
        }
    )
    model = instantiate(cfg)
    assert isinstance(model.backend, TorchBackend) and _count(model) == 1_055_721
    assert all(conv.backend is model.backend for conv in model.modules() if isinstance(conv, SubmanifoldConv3d))


def test_spconv_backend_gives_the_same_network() -> None:
    pytest.importorskip("spconv.pytorch", reason="spconv is not installed (optional: pip install spconv)")
    coords, feats = _clouds(batch=2, points=300)
    outputs = []
    for backend in (TorchBackend(), SpconvBackend()):
        torch.manual_seed(0)
        model = MinkFPN(out_channels=16, backend=backend).double()
        y = model(SparseTensor.from_batch(coords, feats.double()))
        segment_mean(y.F, y.batch_index, y.batch_size).pow(2).sum().backward()
        outputs.append((y, [p.grad for p in model.parameters()]))
    (a, grads_a), (b, grads_b) = outputs
    assert torch.equal(a.C, b.C)
    assert torch.allclose(a.F, b.F, atol=1e-10)
    for ga, gb in zip(grads_a, grads_b):
        assert torch.allclose(ga, gb, atol=1e-10, rtol=1e-8)
