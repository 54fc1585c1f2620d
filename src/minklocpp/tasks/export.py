"""Export a trained network for deployment: ONNX (run with ONNX Runtime) or TorchScript.

Writes the graphs of :mod:`minklocpp.models.export` (the cloud branch from raw points and from quantised
voxels, kernel maps included; the image branch; the fused model) and ``manifest.json``, each file
atomically, into ``<run>/export/<format>/`` (or ``out``). Before anything is written every graph is run
on clouds of several sizes and compared with the eager network; an export further than ``tolerance``
from it is refused, and so is one where the network or a graph gives NaN or inf (a diverged checkpoint).
The files go into a folder beside ``out``, which is swapped in once complete, and only over an export the
suite wrote there (:func:`minklocpp.io.write_artefact_folder`; any other folder is refused before the export runs).
"""

from __future__ import annotations

import logging
import math
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from omegaconf import DictConfig

from minklocpp.data.batch import Batch
from minklocpp.data.input_pipeline import InputPipeline
from minklocpp.io import atomic_write_bytes, atomic_write_json, check_output_folder, write_artefact_folder
from minklocpp.localization.exported import MANIFEST, MANIFEST_VERSION, PIPELINE_KEY, default_export_dir, sha256_bytes
from minklocpp.localization.localizer import model_fingerprint
from minklocpp.models.export import ONNX_OPSET, SIGNATURES, export_graphs, to_onnx, to_torchscript
from minklocpp.models.export import surface_cloud  # noqa: F401  (the check clouds; imported from here too)

log = logging.getLogger(__name__)

FORMATS = {"onnx": ".onnx", "torchscript": ".pt"}
# the artefact kind of an export folder (its minklocpp_artefact.json)
EXPORT_KIND = "export"
TRUST = {
    "onnx": "ONNX files are operator graphs that ONNX Runtime interprets; they cannot run Python code.",
    "torchscript": "TorchScript files are code: torch.jit.load runs what they contain. Load only files you exported "
    "yourself (trusted artefacts); the suite itself never loads a TorchScript file it did not just write.",
}


def eager_descriptors(
    net: torch.nn.Module, points: np.ndarray | None, image: torch.Tensor | None, pipeline: InputPipeline
) -> dict[str, torch.Tensor]:
    """The eager network's descriptors of one element, its points quantised by ``pipeline`` as the evaluation
    loader does (no subsampling): name -> (1, D)."""
    coords = feats = None
    if points is not None:
        vox = pipeline.voxels(points)
        coords = torch.from_numpy(np.c_[np.zeros((vox.shape[0], 1), np.int32), vox])
        feats = torch.ones(coords.shape[0], 1)
    with torch.no_grad():
        out = net(Batch(coords, feats, image, torch.zeros(1, 2, dtype=torch.float64), torch.zeros(1, dtype=torch.long)))
    return {k: v for k, v in out.as_dict().items() if v is not None}


def _inputs(name: str, points: np.ndarray, image: torch.Tensor, pipeline: InputPipeline) -> tuple[torch.Tensor, ...]:
    if name.endswith("_voxels"):  # duplicates kept when the cube quantiser makes them: the graph merges them
        fn = pipeline.quantizer_fn
        v = fn(points) if fn is not None else np.floor(points / np.float32(pipeline.quantization_step))
        cloud = torch.from_numpy(np.asarray(v).astype(np.int64))
    else:
        cloud = torch.from_numpy(points)
    return {"image": (image,), "cloud": (cloud,), "cloud_voxels": (cloud,)}.get(name, (cloud, image))


def _runner(fmt: str, name: str, data: bytes):
    """A callable running the just-exported ``data`` (our own bytes, never a file from elsewhere)."""
    if fmt == "onnx":
        import onnxruntime as ort

        session = ort.InferenceSession(data, providers=["CPUExecutionProvider"])
        inputs = SIGNATURES[name][0]
        return lambda *xs: [torch.from_numpy(o) for o in session.run(None, {k: x.numpy() for k, x in zip(inputs, xs)})]
    import io

    module = torch.jit.load(io.BytesIO(data))

    def run(*xs: torch.Tensor) -> list[torch.Tensor]:
        with torch.no_grad():
            out = module(*xs)
        return list(out) if isinstance(out, tuple) else [out]

    return run


def _reference(name: str, eager: dict[str, torch.Tensor]) -> list[torch.Tensor]:
    if name.startswith("fused"):
        return [eager.get("fused"), eager.get("cloud"), eager.get("image")]
    return [eager.get("image")] if name == "image" else [eager.get("cloud")]


def input_format(pipeline: InputPipeline) -> dict[str, Any]:
    """The manifest's ``input_format``: how a deployment feeds the graphs, in words, beside the pipeline's facts."""
    cube = pipeline.quantizer is None
    return {
        "points": {
            "dtype": "float32",
            "shape": ["N", 3],
            "frame": "the training submaps' frame (PointNetVLAD: centred, scaled into [-1, 1])",
            "subsample": "if N > max_points, keep a random subset of max_points points in their original order "
            "(minklocpp.data.datasets.keep_points; the evaluation loader seeds it per submap); then feed them",
            "quantize": (
                "inside the graphs cloud / fused: floor(p / quantization_step) in float32, duplicate voxels merged, "
                "feature 1 per voxel"
            )
            if cube
            else "by the pipeline's quantizer (minklocpp.data.quantize), outside the graph: "
            "use cloud_voxels / fused_voxels",
        },
        "voxels": {
            "dtype": "int64",
            "shape": ["M", 3],
            "what": "the quantised points (floor(p / quantization_step), or the quantizer's cells); duplicates allowed",
        },
        "image": {
            "dtype": "float32",
            "shape": [1, 3, "H", "W"],
            "steps": "RGB uint8 (H, W, 3) -> resize to image_size with antialias (torchvision) -> /255 -> "
            "(x - image_mean) / image_std per channel -> (1, 3, H, W)",
        },
        "batch": "one element per call (outputs are (1, D))",
    }


class NonFiniteExportError(RuntimeError):
    """The network, or a graph exported from it, gives NaN or inf on the check clouds."""


def max_abs_difference(got: list[torch.Tensor], ref: list[torch.Tensor | None]) -> float:
    """max |g - r| over paired outputs; NaN-aware: ``inf`` if any difference is NaN or inf (Python's
    ``max(0.0, nan)`` is 0.0, so a plain running maximum would let a NaN pass as 0)."""
    worst = 0.0
    for g, r in zip(got, ref):
        if r is None:
            continue
        d = (g.double() - r.double()).abs()
        if not bool(torch.isfinite(d).all()):
            return math.inf
        worst = max(worst, float(d.max()))
    return worst


def export_network(
    net: torch.nn.Module,
    pipeline: InputPipeline | dict,
    out_dir: str | Path,
    fmt: str = "onnx",
    *,
    checkpoint: str | None = None,
    primary: str | None = None,
    check_points: tuple[int, ...] | None = None,
    tolerance: float = 1e-4,
) -> Path:
    """Export ``net`` (a MinkLocPP in any mode; it is not changed) with its input pipeline (an
    :class:`InputPipeline`, or a checkpoint's stored ``input_config``) into ``out_dir``; returns the manifest path.

    ``out_dir`` must be new, empty or an export the suite wrote (checked before the export runs); the
    graphs and the manifest are written beside it and swapped in whole (:func:`minklocpp.io.write_artefact_folder`).

    ``check_points``: cloud sizes the export is compared with the eager network on (default: max_points,
    a quarter of it and 100 points)."""
    if fmt not in FORMATS:
        raise ValueError(f"format={fmt}: choose one of {sorted(FORMATS)}")
    check_output_folder(out_dir, EXPORT_KIND, "out")
    if not isinstance(pipeline, InputPipeline):
        pipeline = InputPipeline.from_dict(pipeline, f"{checkpoint}: input_config" if checkpoint else "input_config")
    step = pipeline.quantization_step
    was_training = net.training
    net.eval()
    try:
        graphs = export_graphs(net, step if pipeline.quantizer is None else None)  # raw-point graphs: the cube only
        n_ref = int(pipeline.max_points or 4096)
        sizes = check_points or (n_ref, max(n_ref // 4, 2), 100)
        h, w = pipeline.image_size or (240, 320)
        gen = torch.Generator().manual_seed(0)
        images = [torch.randn(1, 3, h, w, generator=gen) for _ in sizes]
        clouds = [surface_cloud(n, seed=i) for i, n in enumerate(sizes)]
        eager = [
            eager_descriptors(
                net, c if net.cloud is not None else None, im if net.image is not None else None, pipeline
            )
            for c, im in zip(clouds, images)
        ]
        source = checkpoint or "this network"
        for n, ref in zip(sizes, eager):  # a diverged (NaN / inf) network has nothing to export
            for head, v in ref.items():
                if not bool(torch.isfinite(v).all()):
                    raise NonFiniteExportError(
                        f"export: {source}: the network's '{head}' descriptor of a {n}-point check cloud is "
                        f"not finite (NaN or inf); nothing was exported (did its training diverge?)"
                    )
        files: dict[str, bytes] = {}
        checks: dict[str, float] = {}
        for name, graph in graphs.items():
            example = _inputs(name, clouds[0], images[0], pipeline)
            t0 = time.perf_counter()
            data = to_onnx(graph, name, example) if fmt == "onnx" else to_torchscript(graph, example)
            run = _runner(fmt, name, data)
            worst = 0.0
            for n, cloud, image, ref in zip(sizes, clouds, images, eager):
                got = run(*_inputs(name, cloud, image, pipeline))
                for out, g in zip(SIGNATURES[name][1], got):
                    if not bool(torch.isfinite(g).all()):
                        raise NonFiniteExportError(
                            f"export: {source}: the {fmt} graph '{name}' emits non-finite values (NaN or inf) "
                            f"in '{out}' on a {n}-point check cloud; nothing was exported"
                        )
                worst = max(worst, max_abs_difference(got, _reference(name, ref)))
            if not worst <= tolerance:
                raise RuntimeError(
                    f"export: the {fmt} graph '{name}' differs from the eager network by {worst:.3g} (> {tolerance})"
                )
            log.info(
                "%s graph %s: %d bytes in %.1f s, max |exported - eager| = %.2g",
                fmt,
                name,
                len(data),
                time.perf_counter() - t0,
                worst,
            )
            files[name], checks[name] = data, worst
    finally:
        net.train(was_training)

    entries = {}
    for name, data in files.items():
        file = name + FORMATS[fmt]
        inputs, outputs = SIGNATURES[name]
        entries[name] = {
            "file": file,
            "sha256": sha256_bytes(data),
            "bytes": len(data),
            "inputs": inputs,
            "outputs": outputs,
        }
    import onnxruntime

    manifest = {
        "manifest_version": MANIFEST_VERSION,
        "format": fmt,
        "trust": TRUST[fmt],
        "created": time.strftime("%Y-%m-%dT%H:%M:%S"),
        "checkpoint": checkpoint,
        "model_fingerprint": model_fingerprint(net),
        "descriptor_dims": dict(net.descriptor_dims),
        "primary": primary,
        "graphs": entries,
        PIPELINE_KEY: pipeline.to_dict(),
        "input_format": input_format(pipeline),
        "check": {"tolerance": tolerance, "num_points": list(sizes), "max_abs_diff": checks},
        "versions": {"torch": torch.__version__, "onnxruntime": onnxruntime.__version__, "onnx_opset": ONNX_OPSET},
    }

    def fill(folder: Path) -> None:
        for name, data in files.items():
            atomic_write_bytes(folder / entries[name]["file"], data)
        atomic_write_json(folder / MANIFEST, manifest)

    return write_artefact_folder(out_dir, EXPORT_KIND, fmt, fill, option="out") / MANIFEST


def export(cfg: DictConfig) -> Path:
    """``python src/export.py ckpt_path=<run | checkpoint> format=onnx|torchscript [out=<dir>]``."""
    from minklocpp.checkpoints import load_network
    from minklocpp.tasks.common import selected_checkpoint, setup_runtime
    from minklocpp.tasks.launch import Launch

    launch = Launch.start(cfg).check()
    ckpt = selected_checkpoint(str(cfg.ckpt_path), cfg.paths.log_dir, "train")
    setup_runtime(cfg)
    net, meta = load_network(ckpt)
    if not meta.input_config:
        raise ValueError(f"ckpt_path: {ckpt} stores no input pipeline; re-train or evaluate it with this version first")
    pipeline = InputPipeline.from_dict(meta.input_config, f"ckpt_path: {ckpt}: input_config")
    out = Path(cfg.out) if cfg.get("out") else default_export_dir(ckpt, str(cfg.format))
    check_output_folder(out, EXPORT_KIND, "out")
    launch.record()
    manifest = export_network(
        net,
        pipeline,
        out,
        str(cfg.format),
        checkpoint=str(ckpt.resolve()),
        primary=meta.primary,
        tolerance=float(cfg.tolerance),
    )
    print(
        f"{cfg.format} export of {ckpt} ({', '.join(f'{k}: {d}-d' for k, d in net.descriptor_dims.items())}) "
        f"written to {out.resolve()}"
        f"{'' if cfg.format == 'onnx' else ' (TorchScript: a trusted artefact, it runs code when loaded)'}"
    )
    return manifest
