"""The prepared GPU check (``make gpu-check``): on a CUDA machine, in under 8 minutes, run the ``gpu``-marked
tests (pure-torch sparse conv on CUDA vs CPU and vs spconv CUDA, a training step in fp32 / bf16 / fp16,
DDP over NCCL on the GPUs present), then time at paper scale (32 clouds x 4096 points at voxel 0.01,
240x320 images) the cloud branch forward+backward with the torch backend and with spconv, the image
branch, and a training step (forward, loss, backward, Adam) in fp32 and bf16 at batch 32 and at the
paper's batch of 160, and print one JSON object with the peak GPU memory of each. Without CUDA it prints
``skipped: no CUDA`` (and a JSON line saying so) and exits 0.

It runs from the source tree without the virtualenv (``python benchmarks/gpu.py``), on any PyTorch >= 2.4
with Lightning, torchmetrics, TensorBoard and onnxruntime installed. hydra-core, omegaconf, antlr4,
pytorch-metric-learning, faiss-cpu, pytest and scipy (which pytorch-metric-learning imports) are imported if
present, else installed offline with
``pip install --no-index --find-links <wheels> --target .gpu_deps`` from ``--wheels`` /
``$MINKLOCPP_WHEELS`` / ``./wheels`` (``make gpu-wheels`` downloads them for Python 3.12 here); spconv's
comparison is skipped when spconv cannot be imported.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import re
import statistics
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DEPS = REPO / ".gpu_deps"
# import name -> distribution name
NEEDED = {
    "hydra": "hydra-core",
    "omegaconf": "omegaconf",
    "antlr4": "antlr4-python3-runtime",
    "pytorch_metric_learning": "pytorch-metric-learning",
    "faiss": "faiss-cpu",
    "pytest": "pytest",
    "iniconfig": "iniconfig",
    "pluggy": "pluggy",
    "pygments": "pygments",
    "packaging": "packaging",
    "scipy": "scipy",
}
BUDGET_S = 8 * 60


def _missing() -> list[str]:
    out = []
    for mod, dist in NEEDED.items():
        try:
            importlib.import_module(mod)
        except ImportError:
            out.append(dist)
    return out


def ensure_dependencies(wheels: Path | None) -> dict:
    """Make the suite importable from the source tree; install missing packages offline from ``wheels``."""
    for p in (str(DEPS), str(REPO / "src")):
        if p not in sys.path:
            sys.path.insert(0, p)
    missing = _missing()
    info = {"installed_from_wheels": []}
    if missing:
        if wheels is None or not wheels.is_dir():
            raise SystemExit(
                f"gpu check: missing {missing} and no wheel folder "
                "(--wheels, $MINKLOCPP_WHEELS or ./wheels; make gpu-wheels)"
            )
        cmd = [
            sys.executable,
            "-m",
            "pip",
            "install",
            "--no-index",
            "--find-links",
            str(wheels),
            "--target",
            str(DEPS),
            "--no-deps",
            "--quiet",
            *missing,
        ]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            raise SystemExit(f"gpu check: offline install of {missing} failed:\n{proc.stderr[-2000:]}")
        importlib.invalidate_caches()
        info["installed_from_wheels"] = missing
        still = _missing()
        if still:
            raise SystemExit(f"gpu check: still missing after the offline install: {still}")
    return info


def run_tests(timeout: float) -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO / "src"), str(DEPS), str(REPO / "tests"), env.get("PYTHONPATH", "")])
    cmd = [
        sys.executable,
        "-m",
        "pytest",
        "-m",
        "gpu",
        "-q",
        "-p",
        "no:cacheprovider",
        "tests/test_gpu.py",
        "tests/sparse/test_sparse_conv_exact.py",
    ]
    t0 = time.time()
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=REPO, env=env)
    except subprocess.TimeoutExpired:
        return {"status": "timeout", "seconds": round(time.time() - t0, 1)}
    last = (proc.stdout.strip().splitlines() or [""])[-1]
    counts = {k: int(v) for v, k in re.findall(r"(\d+) (passed|failed|skipped|error|errors)", last)}
    out = {
        "status": "passed" if proc.returncode == 0 else "failed",
        "summary": last,
        **counts,
        "seconds": round(time.time() - t0, 1),
    }
    if proc.returncode != 0:
        out["output_tail"] = proc.stdout[-3000:]
    return out


def _timed(fn, repeats: int = 5, warmup: int = 2) -> tuple[float, float]:
    """(median ms, peak GPU MB) of ``fn``."""
    import torch

    for _ in range(warmup):
        fn()
    torch.cuda.synchronize()
    torch.cuda.reset_peak_memory_stats()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        torch.cuda.synchronize()
        times.append((time.perf_counter() - t0) * 1000)
    return round(statistics.median(times), 1), round(torch.cuda.max_memory_allocated() / 2**20, 1)


def timings(deadline: float) -> dict:
    import numpy as np
    import torch
    from hydra import compose, initialize_config_dir
    import hydra

    from minklocpp.data.batch import Batch
    from minklocpp.data.datasets import quantize
    from minklocpp.tasks.export import surface_cloud

    def build(overrides: list[str]):
        with initialize_config_dir(version_base="1.3", config_dir=str(REPO / "conf")):
            cfg = compose("train", overrides=["preset=paper", "data=oxford", "data.root=/x", *overrides])
        torch.manual_seed(0)
        return hydra.utils.instantiate(cfg.model).cuda().train(), hydra.utils.instantiate(cfg.loss)

    def batch(b: int) -> Batch:
        coords = []
        for i in range(b):
            v = quantize(surface_cloud(4096, i), 0.01)
            coords.append(np.c_[np.full((v.shape[0], 1), i, np.int32), v])
        coords = torch.from_numpy(np.concatenate(coords))
        pos = torch.zeros(b, b, dtype=torch.bool)
        idx = torch.arange(0, b - 1, 2)
        pos[idx, idx + 1] = pos[idx + 1, idx] = True
        return Batch(
            coords,
            torch.ones(coords.shape[0], 1),
            torch.randn(b, 3, 240, 320),
            torch.zeros(b, 2, dtype=torch.float64),
            torch.arange(b),
            pos,
            ~pos & ~torch.eye(b, dtype=torch.bool),
        ).to("cuda")

    out: dict = {}
    b32 = batch(32)
    out["voxels_per_cloud"] = round(b32.coords.shape[0] / 32, 1)
    net, loss_fn = build([])
    backends = {"torch": net}
    try:
        importlib.import_module("spconv.pytorch")
        backends["spconv"] = build(["sparse_backend=spconv"])[0]
    except ImportError as e:
        out["spconv"] = f"skipped: spconv not importable ({e})"
    for name, model in backends.items():

        def cloud_fb(m=model) -> None:
            m.cloud(b32.coords, b32.feats, 32).square().sum().backward()

        ms, mb = _timed(cloud_fb)
        out[f"cloud_branch_fwd_bwd_32x4096_{name}"] = {"ms": ms, "peak_gpu_mb": mb}
        model.zero_grad(set_to_none=True)
    if "spconv" in backends:
        out["cloud_branch_torch_vs_spconv"] = round(
            out["cloud_branch_fwd_bwd_32x4096_torch"]["ms"] / out["cloud_branch_fwd_bwd_32x4096_spconv"]["ms"], 3
        )
        del backends["spconv"]
    ms, mb = _timed(lambda: net.image(b32.images).square().sum().backward())
    out["image_branch_fwd_bwd_32x240x320"] = {"ms": ms, "peak_gpu_mb": mb}
    net.zero_grad(set_to_none=True)

    opt = torch.optim.Adam(net.parameters(), lr=1e-4)
    for b, data in ((32, b32), (160, None)):
        if time.time() > deadline:
            out[f"train_step_batch{b}"] = "skipped: time budget"
            continue
        data = data if data is not None else batch(160)
        for precision, dtype in (("fp32", None), ("bf16", torch.bfloat16)):

            def step() -> None:
                opt.zero_grad(set_to_none=True)
                with torch.autocast("cuda", dtype=dtype or torch.float32, enabled=dtype is not None):
                    total = loss_fn(net(data).as_dict(), data.positives_mask, data.negatives_mask).total
                total.backward()
                opt.step()

            try:
                ms, mb = _timed(step, repeats=3, warmup=1)
                out[f"train_step_batch{b}_{precision}"] = {
                    "ms": ms,
                    "samples_per_s": round(b / ms * 1000, 1),
                    "peak_gpu_mb": mb,
                }
            except torch.cuda.OutOfMemoryError:
                out[f"train_step_batch{b}_{precision}"] = "out of GPU memory"
                torch.cuda.empty_cache()
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--wheels", type=Path, default=Path(os.environ.get("MINKLOCPP_WHEELS", REPO / "wheels")))
    ap.add_argument("--skip-tests", action="store_true")
    args = ap.parse_args()
    start = time.time()
    try:
        import torch
    except ImportError:
        print("skipped: no PyTorch")
        print(json.dumps({"benchmark": "gpu", "skipped": "no PyTorch"}))
        return 0
    if not torch.cuda.is_available():
        print("skipped: no CUDA")
        print(json.dumps({"benchmark": "gpu", "skipped": "no CUDA", "torch": torch.__version__}))
        return 0
    result = {
        "benchmark": "gpu",
        "device": torch.cuda.get_device_name(0),
        "gpus": torch.cuda.device_count(),
        "torch": torch.__version__,
        "cuda": torch.version.cuda,
        "python": sys.version.split()[0],
    }
    result.update(ensure_dependencies(args.wheels))
    if not args.skip_tests:
        result["tests"] = run_tests(timeout=BUDGET_S * 0.5)
    result["timings"] = timings(deadline=start + BUDGET_S * 0.85)
    result["peak_gpu_memory_mb"] = max(
        [v["peak_gpu_mb"] for v in result["timings"].values() if isinstance(v, dict)] or [0]
    )
    result["wall_s"] = round(time.time() - start, 1)
    print(json.dumps(result))
    return 0 if result.get("tests", {}).get("status", "passed") == "passed" else 1


if __name__ == "__main__":
    sys.exit(main())
