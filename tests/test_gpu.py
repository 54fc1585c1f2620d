"""CUDA paths (``gpu`` marker; skipped without CUDA, run by ``make gpu-check`` / benchmarks/gpu.py):
the pure-torch sparse convolutions on CUDA against CPU and against spconv's CUDA kernels, a training
step of the whole model in fp32, bf16 and fp16 autocast, and a DDP fast_dev_run over NCCL on every GPU."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from minklocpp.data.batch import Batch
from minklocpp.data.datasets import quantize
from minklocpp.sparse import SparseTensor, StridedConv3d, SubmanifoldConv3d, TorchBackend, TransposedConv3d
from minklocpp.tasks.export import surface_cloud

pytestmark = [pytest.mark.gpu, pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")]


def _layers(backend) -> list[torch.nn.Module]:
    torch.manual_seed(1)
    return [
        SubmanifoldConv3d(1, 16, 5, backend),
        StridedConv3d(16, 16, backend),
        SubmanifoldConv3d(16, 32, 3, backend),
        SubmanifoldConv3d(32, 32, 1, backend),
        TransposedConv3d(32, 8, backend),
    ]


def _clouds(b: int, n: int, step: float = 0.01) -> torch.Tensor:
    coords = []
    for i in range(b):
        v = quantize(surface_cloud(n, i), step)
        coords.append(np.c_[np.full((v.shape[0], 1), i, np.int32), v])
    return torch.from_numpy(np.concatenate(coords))


def _run(layers, coords: torch.Tensor, device: str, dtype: torch.dtype):
    feats = torch.ones(coords.shape[0], 1, dtype=dtype, device=device, requires_grad=True)
    y = SparseTensor.from_batch(coords.to(device), feats)
    for m in layers:
        y = m.to(device=device, dtype=dtype)(y)
    weights = torch.linspace(-1, 1, y.F.numel(), dtype=dtype, device=device).view_as(y.F)
    (y.F * weights).sum().backward()
    return y.C.cpu(), y.F.detach().cpu(), [m.weight.grad.cpu() for m in layers]


def test_torch_backend_on_cuda_equals_cpu_on_clouds() -> None:
    coords = _clouds(4, 2048)
    c0, y0, g0 = _run(_layers(TorchBackend()), coords, "cpu", torch.float64)
    c1, y1, g1 = _run(_layers(TorchBackend()), coords, "cuda", torch.float64)
    assert torch.equal(c0, c1)
    assert torch.allclose(y0, y1, atol=1e-9, rtol=1e-9)
    assert all(torch.allclose(a, b, atol=1e-8, rtol=1e-8) for a, b in zip(g0, g1))


def test_torch_backend_equals_spconv_on_cuda() -> None:
    pytest.importorskip("spconv.pytorch", reason="spconv is not installed")
    from minklocpp.sparse import SpconvBackend

    coords = _clouds(4, 2048)
    c0, y0, g0 = _run(_layers(TorchBackend()), coords, "cuda", torch.float32)
    c1, y1, g1 = _run(_layers(SpconvBackend()), coords, "cuda", torch.float32)
    assert torch.equal(c0, c1)
    assert (y0 - y1).abs().max() <= 1e-4 * max(1.0, float(y0.abs().max()))
    for a, b in zip(g0, g1):  # fp32 weight gradients of a sum: compare relative to their scale
        assert (a - b).abs().max() <= 1e-3 * max(1.0, float(a.abs().max()))


@pytest.mark.parametrize("dtype", [None, torch.bfloat16, torch.float16])
def test_training_step_on_cuda(dtype) -> None:
    import hydra
    from hydra import compose, initialize_config_dir

    from tinydata import CONF

    with initialize_config_dir(version_base="1.3", config_dir=str(CONF)):
        cfg = compose("train", overrides=["data=oxford", "data.root=/x"])
    torch.manual_seed(0)
    net = hydra.utils.instantiate(cfg.model).cuda().train()
    loss_fn = hydra.utils.instantiate(cfg.loss)
    coords = _clouds(4, 1024, 0.02)
    pos = torch.tensor([[0, 1, 0, 0], [1, 0, 0, 0], [0, 0, 0, 1], [0, 0, 1, 0]], dtype=torch.bool)
    batch = Batch(
        coords,
        torch.ones(coords.shape[0], 1),
        torch.randn(4, 3, 48, 64),
        torch.zeros(4, 2, dtype=torch.float64),
        torch.arange(4),
        pos,
        ~pos & ~torch.eye(4, dtype=torch.bool),
    ).to("cuda")
    scaler = torch.amp.GradScaler("cuda", enabled=dtype is torch.float16)
    with torch.autocast("cuda", dtype=dtype or torch.float32, enabled=dtype is not None):
        total = loss_fn(net(batch).as_dict(), batch.positives_mask, batch.negatives_mask).total
    assert torch.isfinite(total)
    scaler.scale(total).backward()
    grads = [p.grad for p in net.parameters() if p.grad is not None]
    assert grads and all(torch.isfinite(g).all() for g in grads)


def test_ddp_fast_dev_run_over_nccl(tiny_pnv, tmp_path) -> None:
    from tinyrun import run_script, tiny_overrides

    n = torch.cuda.device_count()
    overrides = tiny_overrides(tiny_pnv, tmp_path, tmp_path / "run") + [
        "debug=fast_dev_run",
        "trainer=ddp",
        "trainer.accelerator=gpu",
        f"trainer.devices={n}",
    ]
    proc = run_script("train.py", overrides, timeout=420)
    assert proc.returncode == 0, proc.stderr[-4000:]
    assert "distributed_backend=nccl" in proc.stdout + proc.stderr  # Lightning's start-up line
