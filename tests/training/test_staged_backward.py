"""The staged backward gives the gradients of the full backward (eval-mode BatchNorm), of the chunked
forward (train-mode BatchNorm, running statistics updated once), and never builds a graph larger than a chunk."""

from __future__ import annotations

import copy
import itertools
from dataclasses import replace

import hydra
import pytest
import torch
from hydra import compose, initialize_config_dir

from minklocpp.data.batch import Batch
from minklocpp.losses.smoothap import MultiHeadTruncatedSmoothAP
from minklocpp.losses.triplet import MultiHeadTripletLoss
from minklocpp.training.staged_backward import split_batch, staged_backward
from tinydata import CONF

B = 10


def _batch() -> Batch:
    """B elements of 5 places (2 each): random voxel clouds and images; place p's pair shares its voxels."""
    g = torch.Generator().manual_seed(0)
    labels = [i // 2 for i in range(B)]
    base = [torch.unique(torch.randint(-10, 10, (120, 3), generator=g), dim=0) for _ in range(B // 2)]
    coords = []
    for i, p in enumerate(labels):
        c = base[p][torch.randperm(base[p].shape[0], generator=g)[: 90 + 3 * i]]
        coords.append(torch.cat([torch.full((c.shape[0], 1), i), c], 1))
    coords = torch.cat(coords).int()
    pos = torch.zeros(B, B, dtype=torch.bool)
    neg = torch.zeros(B, B, dtype=torch.bool)
    for i, j in itertools.product(range(B), range(B)):
        if i != j:
            pos[i, j] = labels[i] == labels[j]
            neg[i, j] = labels[i] != labels[j] and {labels[i], labels[j]} != {0, 1}  # places 0 and 1: neither
    images = torch.rand(B, 3, 24, 32, generator=g)
    return Batch(
        coords,
        torch.ones(coords.shape[0], 1),
        images,
        torch.zeros(B, 2, dtype=torch.float64),
        torch.arange(B),
        pos,
        neg,
        torch.ones(B, dtype=torch.bool),
        torch.ones(B, dtype=torch.bool),
    )


def _net(overrides: list[str] = ()):
    with initialize_config_dir(version_base="1.3", config_dir=str(CONF)):
        cfg = compose(
            "train",
            overrides=list(overrides) + ["data=oxford", "data.root=/x", "model.cloud_dim=16", "model.image_dim=16"],
        )
    torch.manual_seed(0)
    return hydra.utils.instantiate(cfg.model)


def _case(dtype: torch.dtype, overrides: list[str] = ()):
    """The network and the batch in ``dtype`` (float64 separates the method's exactness from fp32 rounding)."""
    net, batch = _net(overrides).to(dtype), _batch()
    return net, replace(batch, feats=batch.feats.to(dtype), images=batch.images.to(dtype))


LOSSES = {
    "triplet": lambda: MultiHeadTripletLoss(alpha=0.3, beta=0.2),
    "smoothap": lambda: MultiHeadTruncatedSmoothAP(alpha=0.3, beta=0.2, tau=0.05, positives_per_query=4),
}


def _grads(net: torch.nn.Module) -> dict[str, torch.Tensor]:
    return {n: p.grad.clone() for n, p in net.named_parameters() if p.grad is not None}


# largest difference relative to the largest gradient entry of each parameter: float64 shows the method is
# exact (measured 2e-13), float32 allows the rounding of sums taken in another order (measured 9e-5, on GeM's p)
TOL = {torch.float64: 1e-10, torch.float32: 5e-4}


def _assert_same_grads(a: dict, b: dict, dtype: torch.dtype) -> None:
    assert a.keys() == b.keys() and len(a) > 10
    for n in a:
        scale = float(b[n].abs().max()) + 1e-30
        err = float((a[n] - b[n]).abs().max()) / scale
        assert err <= TOL[dtype], f"gradient of {n}: max difference {err:.2e} of its largest entry"


def test_split_batch_renumbers_and_keeps_every_element():
    batch = _batch()
    chunks = split_batch(batch, 4)
    assert [c.batch_size for c in chunks] == [4, 4, 2]
    for lo, c in zip((0, 4, 8), chunks):
        assert int(c.coords[:, 0].min()) == 0 and int(c.coords[:, 0].max()) == c.batch_size - 1
        assert torch.equal(c.positives_mask, batch.positives_mask[lo : lo + c.batch_size, lo : lo + c.batch_size])
        assert torch.equal(c.images, batch.images[lo : lo + c.batch_size])
    assert sum(c.coords.shape[0] for c in chunks) == batch.coords.shape[0]


@pytest.mark.parametrize("loss_name", list(LOSSES))
@pytest.mark.parametrize("chunk,dtype", [(3, torch.float64), (4, torch.float32), (B, torch.float32)])
def test_equals_the_full_backward_with_eval_mode_batchnorm(loss_name, chunk, dtype):
    net, batch = _case(dtype)
    net.train()
    with torch.no_grad():
        net(batch)  # BatchNorm running statistics away from their initial values
    net.eval()
    loss = LOSSES[loss_name]()
    ref = copy.deepcopy(net)
    out_ref = loss(ref(batch).as_dict(), batch.positives_mask, batch.negatives_mask)
    out_ref.total.backward()
    out = staged_backward(net, batch, loss, chunk)
    assert float(out.total) == pytest.approx(float(out_ref.total.detach()), rel=1e-5)
    for name in ("fused", "cloud", "image"):
        assert out.heads[name].num_active == out_ref.heads[name].num_active
    _assert_same_grads(_grads(net), _grads(ref), dtype)


@pytest.mark.parametrize("loss_name", list(LOSSES))
def test_train_mode_batchnorm_equals_the_chunked_forward_and_updates_statistics_once(loss_name):
    """With train-mode BN each chunk is normalised by its own statistics: the staged gradient is that of
    one backward through the chunked forward, and the running statistics are those of one chunked pass."""
    (net, batch), chunk = _case(torch.float64), 4
    net.train()
    loss = LOSSES[loss_name]()
    ref = copy.deepcopy(net)
    parts = [ref(c).as_dict() for c in split_batch(batch, chunk)]
    descs = {k: torch.cat([p[k] for p in parts]) for k in parts[0]}
    out_ref = loss(descs, batch.positives_mask, batch.negatives_mask)
    out_ref.total.backward()
    out = staged_backward(net, batch, loss, chunk)
    assert float(out.total) == pytest.approx(float(out_ref.total.detach()), rel=1e-10)
    _assert_same_grads(_grads(net), _grads(ref), torch.float64)
    bufs, ref_bufs = dict(net.named_buffers()), dict(ref.named_buffers())
    assert any("running_mean" in n for n in bufs)
    for n, b in bufs.items():
        torch.testing.assert_close(b, ref_bufs[n], msg=f"buffer {n}")


def test_cloud_only_model_and_gradients_accumulate():
    """A single-modality model; a second call adds the same gradients again (accumulation, as backward does)."""
    net, batch = _case(torch.float64, ["modality=cloud"])
    net.eval()
    loss = MultiHeadTruncatedSmoothAP(alpha=1.0, beta=0.0)
    ref = copy.deepcopy(net)
    loss(ref(batch).as_dict(), batch.positives_mask, batch.negatives_mask).total.backward()
    staged_backward(net, batch, loss, 3)
    _assert_same_grads(_grads(net), _grads(ref), torch.float64)
    once = _grads(net)
    staged_backward(net, batch, loss, 5)
    for n, g in _grads(net).items():
        torch.testing.assert_close(g, 2 * once[n], rtol=1e-10, atol=1e-14)


def test_no_graph_is_larger_than_a_chunk():
    """Every forward pass that records a graph sees at most ``chunk`` elements; the whole batch only without
    gradients."""
    net, batch = _net(), _batch()
    seen: list[tuple[int, bool]] = []
    hook = net.register_forward_pre_hook(lambda m, args: seen.append((args[0].batch_size, torch.is_grad_enabled())))
    staged_backward(net, batch, LOSSES["smoothap"](), 4)
    hook.remove()
    assert [s for s, grad in seen if grad] == [4, 4, 2]
    assert [s for s, grad in seen if not grad] == [4, 4, 2]
