"""Exportable copies of a trained network: the cloud branch, the image branch and the fused model as
modules of graph ops only, for ``torch.onnx.export`` and ``torch.jit.trace``.

    graphs = export_graphs(net, quantization_step=0.01)  # cloud, cloud_voxels, image, fused, fused_voxels
    onnx_bytes = to_onnx(graphs["cloud"], (points,), ["points"], ["cloud"])

Each graph describes one element (batch size 1) and accepts any number of points:

* ``cloud``: (N, 3) float32 points in the submap frame -> (1, D) descriptor. Quantisation
  (``floor(p / step)``, MinkowskiEngine's ``sparse_quantize``), de-duplication and every kernel map are
  inside the graph.
* ``cloud_voxels``: (M, 3) int64 quantised voxel coordinates (duplicates allowed) -> (1, D).
* ``image``: (1, 3, H, W) float32 ImageNet-normalised image -> (1, D).
* ``fused``: points and image -> (fused, cloud, image) descriptors; ``fused_voxels``: voxels and image.

Subsampling to ``max_points`` and the image resize stay outside (they are the query pipeline's, see
the export manifest). A graph is a deep copy of the network in eval mode with
:class:`minklocpp.sparse.graph.GraphBackend` in every sparse convolution; the eager network is not
touched. Outputs equal the eager network's to float rounding (tests/models/test_export.py).
"""

from __future__ import annotations

import copy
import io
import warnings

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from minklocpp.models.encoders import CloudEncoder, ImageEncoder
from minklocpp.models.minklocpp import MinkLocPP
from minklocpp.models.pooling import NetVLAD
from minklocpp.sparse.backends import SparseBackend
from minklocpp.sparse.graph import GraphBackend, GraphTensor

ONNX_OPSET = 18


def _graph_copy(module: nn.Module) -> nn.Module:
    """A deep copy in eval mode, every sparse-conv backend replaced by :class:`GraphBackend`."""
    module = copy.deepcopy(module).eval()
    for m in module.modules():
        if isinstance(getattr(m, "backend", None), SparseBackend):
            m.backend = GraphBackend()
    for p in module.parameters():
        p.requires_grad_(False)
    return module


def _netvlad_one(pool: NetVLAD, feats: torch.Tensor) -> torch.Tensor:
    """NetVLAD of one element in eval mode (no padding rows), as ``NetVLAD.forward`` computes it."""
    x = feats.unsqueeze(0)  # (1, N, C)
    assign = torch.softmax(pool.bn1(feats @ pool.cluster_weights), dim=-1).unsqueeze(0)  # (1, N, K)
    a = assign.sum(dim=1, keepdim=True) * pool.cluster_weights2
    vlad = (assign.transpose(1, 2) @ x).transpose(1, 2) - a
    vlad = F.normalize(vlad, p=2, dim=1).reshape(1, pool.feature_size * pool.cluster_size)
    vlad = pool.bn2(F.normalize(vlad, p=2, dim=1) @ pool.hidden1_weights)
    return pool.gating(vlad) if pool.gating is not None else vlad


class CloudGraph(nn.Module):
    """One cloud -> (1, D): (N, 3) float points if ``quantization_step`` is set, else (M, 3) int voxels."""

    def __init__(self, encoder: CloudEncoder, quantization_step: float | None) -> None:
        super().__init__()
        if not isinstance(encoder, CloudEncoder):
            raise TypeError(f"export: the cloud branch must be a CloudEncoder, got {type(encoder).__name__}")
        self.encoder = _graph_copy(encoder)
        self.quantization_step = None if quantization_step is None else float(quantization_step)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if self.quantization_step is not None:
            x = torch.floor(x.to(torch.float32) / self.quantization_step)
        y = self.encoder.backbone(GraphTensor.from_voxels(x.to(torch.int64)))
        if isinstance(self.encoder.pooling, NetVLAD):
            return self.encoder.finish(_netvlad_one(self.encoder.pooling, y.F))
        return self.encoder.finish(self.encoder.pooling(y.F, y.batch_index, 1))


class ImageGraph(nn.Module):
    """(1, 3, H, W) normalised image -> (1, D)."""

    def __init__(self, encoder: ImageEncoder) -> None:
        super().__init__()
        if not isinstance(encoder, ImageEncoder):
            raise TypeError(f"export: the image branch must be an ImageEncoder, got {type(encoder).__name__}")
        self.encoder = _graph_copy(encoder)

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        if isinstance(self.encoder.pooling, NetVLAD):
            if self.encoder.channels_last:
                image = image.contiguous(memory_format=torch.channels_last)
            fmap = self.encoder.conv1x1(self.encoder.backbone(image))
            return self.encoder.finish(_netvlad_one(self.encoder.pooling, fmap[0].flatten(1).t()))
        return self.encoder(image)


class FusedGraph(nn.Module):
    """(N, 3) points (or (M, 3) voxels if ``quantization_step`` is None), (1, 3, H, W) image ->
    (fused, cloud, image) descriptors, each (1, D)."""

    def __init__(self, net: MinkLocPP, quantization_step: float | None) -> None:
        super().__init__()
        if net.fusion is None:
            raise ValueError("export: a fused graph needs a two-branch model")
        self.cloud = CloudGraph(net.cloud, quantization_step)
        self.image = ImageGraph(net.image)
        self.fusion = _graph_copy(net.fusion)

    def forward(self, points: torch.Tensor, image: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        cloud, img = self.cloud(points), self.image(image)
        return self.fusion(cloud, img), cloud, img


def export_graphs(net: MinkLocPP, quantization_step: float | None) -> dict[str, nn.Module]:
    """The exportable graphs of ``net`` (those it has): ``cloud`` and ``fused`` from raw points (quantised
    by ``floor(p / quantization_step)`` in the graph; left out if ``quantization_step`` is None, e.g. for
    a pipeline with another quantiser), ``cloud_voxels`` and ``fused_voxels`` from quantised voxels, ``image``."""
    graphs: dict[str, nn.Module] = {}
    if net.cloud is not None:
        if quantization_step is not None:
            graphs["cloud"] = CloudGraph(net.cloud, quantization_step)
        graphs["cloud_voxels"] = CloudGraph(net.cloud, None)
    if net.image is not None:
        graphs["image"] = ImageGraph(net.image)
    if net.fusion is not None:
        if quantization_step is not None:
            graphs["fused"] = FusedGraph(net, quantization_step)
        graphs["fused_voxels"] = FusedGraph(net, None)
    return {k: g.eval() for k, g in graphs.items()}


# the inputs and outputs of every graph, and which input axes are dynamic
SIGNATURES: dict[str, tuple[list[str], list[str]]] = {
    "cloud": (["points"], ["cloud_descriptor"]),
    "cloud_voxels": (["voxels"], ["cloud_descriptor"]),
    "image": (["image"], ["image_descriptor"]),
    "fused": (["points", "image"], ["fused_descriptor", "cloud_descriptor", "image_descriptor"]),
    "fused_voxels": (["voxels", "image"], ["fused_descriptor", "cloud_descriptor", "image_descriptor"]),
}
_DYNAMIC = {"points": {0: "num_points"}, "voxels": {0: "num_voxels"}, "image": {2: "height", 3: "width"}}


def to_onnx(graph: nn.Module, name: str, example: tuple[torch.Tensor, ...]) -> bytes:
    """The ONNX model (opset :data:`ONNX_OPSET`) of one graph of :func:`export_graphs`, traced on ``example``."""
    inputs, outputs = SIGNATURES[name]
    graph.eval()  # the exporter restores the mode it found, for every submodule
    buf = io.BytesIO()
    _export(graph, example, buf, inputs, outputs)
    return buf.getvalue()


def _export(
    graph: nn.Module, example: tuple[torch.Tensor, ...], buf: io.BytesIO, inputs: list[str], outputs: list[str]
) -> None:
    with warnings.catch_warnings():
        # the tracer warns about Python values it freezes (kernel sizes, the batch size of 1): all
        # constant by construction; the number of points stays dynamic (checked by the tests)
        warnings.filterwarnings("ignore", category=torch.jit.TracerWarning)
        warnings.filterwarnings("ignore", message=".*legacy TorchScript-based ONNX export.*")
        torch.onnx.export(
            graph,
            example,
            buf,
            dynamo=False,
            opset_version=ONNX_OPSET,
            input_names=inputs,
            output_names=outputs,
            dynamic_axes={k: v for k, v in _DYNAMIC.items() if k in inputs},
        )


def to_torchscript(graph: nn.Module, example: tuple[torch.Tensor, ...]) -> bytes:
    """The traced TorchScript module of one graph (load with ``torch.jit.load``: a trusted artefact only)."""
    graph.eval()
    buf = io.BytesIO()
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", category=torch.jit.TracerWarning)
        traced = torch.jit.trace(graph, example, check_trace=False)
    torch.jit.save(traced, buf)
    return buf.getvalue()


def surface_cloud(num_points: int, seed: int) -> np.ndarray:
    """(N, 3) float32 points on a ground plane and a few box walls in [-1, 1] (what submaps look like:
    surfaces, so kernel maps have neighbours), for checking an export."""
    rng = np.random.default_rng(seed)
    n_ground = num_points // 3
    ground = np.c_[rng.uniform(-1, 1, (n_ground, 2)), rng.normal(-0.8, 0.005, n_ground)]
    walls = []
    per_box = (num_points - n_ground) // 4
    for _ in range(4):
        lo, size = rng.uniform(-0.9, 0.3, 3), rng.uniform(0.2, 0.6, 3)
        axis = rng.integers(0, 3, per_box)
        p = lo + rng.uniform(0, 1, (per_box, 3)) * size
        side = rng.integers(0, 2, per_box)
        p[np.arange(per_box), axis] = lo[axis] + side * size[axis]
        walls.append(p)
    pts = np.concatenate([ground, *walls, rng.uniform(-1, 1, (num_points - n_ground - 4 * per_box, 3))])
    return np.clip(pts, -1, 1).astype(np.float32)
