"""Descriptor latency per element, eager PyTorch vs. the exported graphs (ONNX Runtime and TorchScript),
side by side in one run, at the CPU default size (1024 points at voxel 0.02, 48x64 images) and at the
paper size (4096 points at 0.01, 240x320), for the cloud branch (raw points in, kernel maps included)
and the fused model. The calls of the runtimes alternate, so load from other processes hits them
alike; each runtime's largest descriptor difference from eager over the clouds is reported beside.
Clouds are submaps of the synthetic benchmark if it is generated (data/synthetic), else surface
clouds; weights are random (latency does not depend on them). Prints one JSON object.

    OMP_NUM_THREADS=1 python benchmarks/export_latency.py [--threads 1] [--repeats 30]
"""

from __future__ import annotations

import argparse
import glob
import io
import json
import os
import statistics
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import torch

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))

SIZES = {
    "default": {"overrides": ["preset=cpu"], "max_points": 1024, "quantization_step": 0.02, "image_size": (48, 64)},
    "paper": {"overrides": ["preset=paper"], "max_points": 4096, "quantization_step": 0.01, "image_size": (240, 320)},
}


def _net(overrides: list[str]) -> torch.nn.Module:
    import hydra
    from hydra import compose, initialize_config_dir

    with initialize_config_dir(version_base="1.3", config_dir=str(REPO / "conf")):
        cfg = compose("train", overrides=overrides + ["data=oxford", "data.root=/x"])
    torch.manual_seed(0)
    return hydra.utils.instantiate(cfg.model).eval()


def _clouds(n: int, count: int) -> tuple[list[np.ndarray], str]:
    from minklocpp.data.datasets import keep_points
    from minklocpp.data.formats import read_cloud_bin
    from minklocpp.tasks.export import surface_cloud

    files = sorted(glob.glob(str(REPO / "data/synthetic/oxford/*/pointcloud_20m/*.bin")))
    if files:
        pick = files[:: max(1, len(files) // count)][:count]
        rng = np.random.default_rng(0)
        return [
            keep_points(read_cloud_bin(f, 4096), n, rng).astype(np.float32) for f in pick
        ], "synthetic benchmark submaps"
    return [surface_cloud(n, seed=i) for i in range(count)], "surface clouds (data/synthetic not generated)"


def measure(size: str, threads: int, repeats: int) -> dict:
    import onnxruntime as ort

    from minklocpp.models.export import export_graphs, to_onnx, to_torchscript
    from minklocpp.tasks.export import eager_descriptors

    spec = SIZES[size]
    net = _net(spec["overrides"])
    step = spec["quantization_step"]
    clouds, source = _clouds(spec["max_points"], 8)
    image = torch.randn(1, 3, *spec["image_size"])
    graphs = export_graphs(net, step)
    options = ort.SessionOptions()
    options.intra_op_num_threads, options.inter_op_num_threads = threads, 1
    out: dict = {
        "points": spec["max_points"],
        "quantization_step": step,
        "image_hw": list(spec["image_size"]),
        "clouds": source,
    }
    for name in ("cloud", "fused"):
        example = (torch.from_numpy(clouds[0]),) if name == "cloud" else (torch.from_numpy(clouds[0]), image)
        session = ort.InferenceSession(
            to_onnx(graphs[name], name, example), options, providers=["CPUExecutionProvider"]
        )
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            script = torch.jit.load(io.BytesIO(to_torchscript(graphs[name], example)))
        img = image if name == "fused" else None
        key = "cloud" if name == "cloud" else "fused"
        runs = {
            "eager_ms": lambda c: eager_descriptors(net, c, img, step)[key],
            "onnxruntime_ms": lambda c: session.run(
                None, {"points": c} if img is None else {"points": c, "image": img.numpy()}
            ),
            "torchscript_ms": lambda c: (
                script(torch.from_numpy(c)) if img is None else script(torch.from_numpy(c), img)
            ),
        }
        times: dict[str, list[float]] = {k: [] for k in runs}
        with torch.no_grad():
            for i in range(repeats + 3):
                for k, fn in runs.items():  # alternate: the same load for every runtime
                    t0 = time.perf_counter()
                    fn(clouds[i % len(clouds)])
                    if i >= 3:
                        times[k].append((time.perf_counter() - t0) * 1000)
        med = {k: round(statistics.median(v), 2) for k, v in times.items()}
        with torch.no_grad():  # the descriptor each runtime gives for every cloud, against eager's
            diffs: dict[str, list[float]] = {"onnxruntime": [], "torchscript": []}
            for c in clouds:
                ref = runs["eager_ms"](c)
                for k, d in diffs.items():
                    got = runs[f"{k}_ms"](c)
                    got = torch.as_tensor(got[0] if isinstance(got, (list, tuple)) else got)
                    d.append(float((got.reshape(ref.shape) - ref).abs().max()))
            med.update({f"{k}_max_abs_diff": float(f"{max(d):.2g}") for k, d in diffs.items()})
        med["onnxruntime_vs_eager"] = round(med["onnxruntime_ms"] / med["eager_ms"], 3)
        med["torchscript_vs_eager"] = round(med["torchscript_ms"] / med["eager_ms"], 3)
        out[name] = med
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", nargs="+", default=list(SIZES))
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--repeats", type=int, default=30)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    load_before = os.getloadavg()
    results = {size: measure(size, args.threads, args.repeats) for size in args.sizes}
    print(
        json.dumps(
            {
                "benchmark": "export_latency",
                "threads": args.threads,
                "repeats": args.repeats,
                "per": "element (batch 1), median ms",
                "load_average_1min": {"before": round(load_before[0], 2), "after": round(os.getloadavg()[0], 2)},
                "cpus": os.cpu_count(),
                "torch": torch.__version__,
                **results,
            }
        )
    )


if __name__ == "__main__":
    main()
