"""Mixed precision on CPU: the sparse convolutions under bf16 autocast (fp32 accumulation, int64 index
math), a bf16 autocast training step of the whole model, and train.py with trainer.precision=bf16-mixed."""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F

from minklocpp.data.batch import Batch
from minklocpp.data.datasets import quantize
from minklocpp.sparse import SparseTensor, StridedConv3d, SubmanifoldConv3d, TransposedConv3d
from minklocpp.tasks.export import surface_cloud
from tinyrun import run_script, tiny_overrides


def _cloud_batch(b: int = 4, step: float = 0.02) -> tuple[torch.Tensor, torch.Tensor]:
    coords = []
    for i in range(b):
        v = quantize(surface_cloud(1024, i), step)
        coords.append(np.c_[np.full((v.shape[0], 1), i, np.int32), v])
    coords = torch.from_numpy(np.concatenate(coords))
    return coords, torch.ones(coords.shape[0], 1)


def test_sparse_convs_under_bf16_autocast_accumulate_in_fp32() -> None:
    torch.manual_seed(0)
    coords, _ = _cloud_batch()
    x = SparseTensor.from_batch(coords, torch.randn(coords.shape[0], 16), 4)
    layers = [
        SubmanifoldConv3d(16, 32, 3),
        StridedConv3d(32, 32),
        SubmanifoldConv3d(32, 32, 3),
        SubmanifoldConv3d(32, 16, 1),
        TransposedConv3d(16, 8),
    ]

    def run(autocast: bool) -> torch.Tensor:
        t = x
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=autocast):
            for m in layers:
                t = m(t)
        return t.F

    ref, low = run(False), run(True)
    assert low.dtype == torch.float32  # products in bf16, sums in fp32
    rel = float((low - ref).detach().norm() / ref.detach().norm())
    assert 0 < rel < 2e-2  # bf16 products: ~3 significant digits, not bit-equal to fp32
    ref.square().sum().backward()
    grads_ref = [m.weight.grad.clone() for m in layers]
    for m in layers:
        m.weight.grad = None
    low.square().sum().backward()
    for m, g in zip(layers, grads_ref):
        assert m.weight.grad.dtype == torch.float32 and torch.isfinite(m.weight.grad).all()
        assert F.cosine_similarity(m.weight.grad.flatten(), g.flatten(), dim=0) > 0.99


def test_bf16_autocast_training_step_of_the_model() -> None:
    import hydra
    from hydra import compose, initialize_config_dir

    from tinydata import CONF

    with initialize_config_dir(version_base="1.3", config_dir=str(CONF)):
        cfg = compose("train", overrides=["data=oxford", "data.root=/x"])
    torch.manual_seed(0)
    net = hydra.utils.instantiate(cfg.model).train()
    loss_fn = hydra.utils.instantiate(cfg.loss)
    coords, feats = _cloud_batch()
    images = torch.randn(4, 3, 48, 64)
    positives = torch.tensor([[0, 1, 0, 0], [1, 0, 0, 0], [0, 0, 0, 1], [0, 0, 1, 0]], dtype=torch.bool)
    batch = Batch(
        coords,
        feats,
        images,
        torch.zeros(4, 2, dtype=torch.float64),
        torch.arange(4),
        positives,
        ~positives & ~torch.eye(4, dtype=torch.bool),
    )
    opt = torch.optim.SGD(net.parameters(), lr=1e-3)
    before = {k: v.clone() for k, v in net.state_dict().items()}
    with torch.autocast("cpu", dtype=torch.bfloat16):
        out = net(batch)
        total = loss_fn(out.as_dict(), batch.positives_mask, batch.negatives_mask).total
    assert torch.isfinite(total)
    total.backward()
    grads = [p.grad for p in net.parameters() if p.requires_grad]
    assert grads and all(g is None or (g.dtype == torch.float32 and torch.isfinite(g).all()) for g in grads)
    assert sum(int(g is not None and g.abs().sum() > 0) for g in grads) > len(grads) // 2
    opt.step()
    changed = [k for k, v in net.state_dict().items() if v.dtype.is_floating_point and not torch.equal(v, before[k])]
    assert any(k.startswith("cloud.") for k in changed) and any(k.startswith("image.") for k in changed)


def test_train_fast_dev_run_with_bf16_mixed(tiny_pnv, tmp_path) -> None:
    proc = run_script(
        "train.py",
        tiny_overrides(tiny_pnv, tmp_path, tmp_path / "run") + ["debug=fast_dev_run", "trainer.precision=bf16-mixed"],
    )
    assert proc.returncode == 0, proc.stderr[-4000:]
    assert "descriptor    AR@1" in proc.stdout
