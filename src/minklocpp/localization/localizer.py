"""Localise a LiDAR submap and/or a camera image against a place index (the Python API behind
``src/index.py`` and ``src/localize.py``).

    from minklocpp.localization import Localizer
    loc = Localizer.load("logs/index/synthetic_test")       # the index and the model that built it
    result = loc.localize(cloud="query.bin", image="query.png", k=5)
    result.used        # "fused", or "cloud" / "image" when only that sensor was given
    result.matches[0]  # Match(rank=1, position=(northing, easting), run=..., rel_path=..., distance=...)
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from minklocpp.checkpoints import load_network
from minklocpp.data.formats import (
    DataFormatError,
    check_submap,
    read_cloud_bin,
    read_image,
    read_ply_xyz,
)
from minklocpp.data.input_pipeline import InputPipeline
from minklocpp.evaluation.robustness import fallback_descriptor
from minklocpp.localization.exported import ExportedModel, default_export_dir
from minklocpp.localization.index import IndexMismatchError, PlaceIndex
from minklocpp.localization.probe import probe_mismatch


def model_fingerprint(net: torch.nn.Module) -> str:
    """sha256 of the network's parameters and buffers (names, shapes, bytes): equal iff the same model."""
    h = hashlib.sha256()
    for name, t in sorted(net.state_dict().items()):
        h.update(name.encode())
        h.update(str(tuple(t.shape)).encode())
        h.update(t.detach().cpu().contiguous().numpy().tobytes())
    return h.hexdigest()


# the localiser's name for the input pipeline it feeds queries through (one type: minklocpp.data.input_pipeline)
QueryPipeline = InputPipeline


def read_query_cloud(path: str | os.PathLike) -> np.ndarray:
    """A query submap: PointNetVLAD ``.bin`` (float64 N x 3), ``.npy`` (N x 3) or ``.ply``, in [-1, 1]."""
    path = Path(path)
    if not path.is_file():
        raise DataFormatError(f"{path}: cloud file not found")
    if path.suffix == ".npy":
        try:
            pts = np.load(path, allow_pickle=False)
        except ValueError as e:
            raise DataFormatError(f"{path}: not a numpy array file ({e})") from e
    elif path.suffix == ".ply":
        pts = read_ply_xyz(path)[:, :3].astype(np.float64)
    else:
        pts = read_cloud_bin(path, num_points=None)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise DataFormatError(f"{path}: expected an (N, 3) cloud, got shape {pts.shape}")
    return check_submap(pts, path)


# a PointNetVLAD submap is centred and scaled into [-1, 1]: the mean distance of its points from their
# centroid lies well inside these bounds (used when an index does not record its database's spread)
DEFAULT_SPREAD = (0.05, 1.8)


def cloud_spread(points: np.ndarray) -> float:
    """Mean distance of the (N, 3) points from their centroid (0.5 for a PointNetVLAD-normalised submap)."""
    return float(np.linalg.norm(points - points.mean(axis=0), axis=1).mean())


@dataclass(frozen=True)
class QueryCheck:
    """What a query submap must look like for the model: what it was trained and indexed on.

    Attributes:
        num_points: points per submap in the training / database data (None: not recorded, not checked).
        spread: (low, high) bounds of :func:`cloud_spread` accepted (a margin around the database's).
    """

    num_points: int | None = None
    spread: tuple[float, float] = DEFAULT_SPREAD

    @classmethod
    def from_meta(cls, meta: dict) -> "QueryCheck":
        """From an index's ``meta.json`` (``meta["cloud"]``, written by ``src/index.py``)."""
        c = meta.get("cloud") or {}
        lo, hi = c.get("spread_min"), c.get("spread_max")
        spread = (0.5 * float(lo), 2.0 * float(hi)) if lo is not None and hi is not None else DEFAULT_SPREAD
        return cls(int(c["num_points"]) if c.get("num_points") else None, spread)

    def __call__(self, points: np.ndarray, where: object) -> np.ndarray:
        """``points`` if the count and spread are those of the training data; else DataFormatError
        naming ``where`` (a float32 file read as float64 halves the count and shrinks the cloud to ~0)."""
        n = int(points.shape[0])
        spread = cloud_spread(points)
        hint = ""
        if self.num_points and n * 2 == self.num_points:
            hint = "; half the expected count: is it a float32 file? PointNetVLAD .bin files are float64"
        elif self.num_points and n == self.num_points * 2:
            hint = "; twice the expected count: were float64 values read as float32?"
        elif spread < self.spread[0]:
            hint = "; is it float32 data read as float64, or a cloud not normalised to the [-1, 1] submap frame?"
        trained = (
            f"the model was trained and indexed on {self.num_points}-point submaps with a spread (mean distance from "
            f"the centroid) of {self.spread[0]:.3g}..{self.spread[1]:.3g}"
        )
        if self.num_points and not self.num_points / 1.5 <= n <= self.num_points * 1.5:
            raise DataFormatError(f"{where}: {n} points (spread {spread:.3g}); {trained}{hint}")
        if not self.spread[0] <= spread <= self.spread[1]:
            raise DataFormatError(
                f"{where}: spread {spread:.3g} of {n} points is outside {self.spread[0]:.3g}..{self.spread[1]:.3g}; "
                f"{trained}{hint}"
            )
        return points


def index_cloud_stats(paths: list[str | os.PathLike], num_points: int | None, limit: int = 256) -> dict:
    """``meta["cloud"]`` of a place index: the stored point count and the range of :func:`cloud_spread`
    over up to ``limit`` database submaps evenly spaced in ``paths``."""
    if not paths:
        return {"num_points": num_points}
    pick = np.unique(np.linspace(0, len(paths) - 1, min(limit, len(paths))).round().astype(int))
    spreads = [cloud_spread(read_cloud_bin(paths[i], num_points)) for i in pick]
    return {
        "num_points": num_points,
        "spread_min": float(min(spreads)),
        "spread_max": float(max(spreads)),
        "spread_sampled": len(spreads),
    }


@dataclass(frozen=True)
class Match:
    rank: int
    position: tuple[float, float]
    run: str
    rel_path: str
    distance: float


@dataclass(frozen=True)
class Localization:
    """The answer for one query: which descriptor was used and the top matches."""

    used: str
    matches: list[Match]

    @property
    def position(self) -> tuple[float, float]:
        """The estimated position: that of the best match."""
        return self.matches[0].position


@torch.no_grad()
def model_outputs(
    net: torch.nn.Module | ExportedModel,
    pipeline: InputPipeline,
    cloud: np.ndarray | None,
    image: np.ndarray | None,
    device: torch.device | str = "cpu",
) -> dict[str, np.ndarray]:
    """name -> (D,) float32 descriptors of one query (a cloud, an image or both) through ``pipeline``: the
    eager network, or an export's voxel and image graphs fed with the same voxels and image."""
    if isinstance(net, ExportedModel):
        batch = pipeline.batch(cloud, image, "cpu")
        voxels = None if batch.coords is None else batch.coords[:, 1:].numpy()
        return net.describe(voxels=voxels, image=None if batch.images is None else batch.images.numpy())
    out = net(pipeline.batch(cloud, image, device)).as_dict()
    return {k: v[0].float().cpu().numpy() for k, v in out.items() if v is not None}


def export_probe_error(net: ExportedModel, pipeline: InputPipeline, probe: dict | None) -> str | None:
    """Why the export ``net`` is not the model whose probe descriptors an index recorded (None: it is)."""
    if not probe:
        return (
            "the index records no probe descriptors (it was built by an earlier version), "
            "so an export cannot be checked against it"
        )
    describers = {"voxel and image graphs": lambda c, i: model_outputs(net, pipeline, c, i)}
    if "cloud" in net.sessions:  # the raw-point graphs (quantisation inside), fed the points the pipeline keeps

        def raw(c: np.ndarray | None, i: np.ndarray | None) -> dict[str, np.ndarray]:
            batch = pipeline.batch(None, i, "cpu")
            return net.describe(
                points=None if c is None else c.astype(np.float32),
                image=None if batch.images is None else batch.images.numpy(),
            )

        describers["raw-point graphs"] = raw
    return probe_mismatch(probe, describers)


class NonFiniteDescriptorError(ValueError):
    """The model gave a NaN or inf descriptor for a query."""


class Localizer:
    """A trained network, the input pipeline of its place index and that index, built by that same network."""

    def __init__(
        self,
        net: torch.nn.Module | ExportedModel,
        index: PlaceIndex,
        pipeline: InputPipeline,
        device: str | torch.device = "cpu",
        model_name: str | None = None,
    ) -> None:
        """``net``: the network, or its ONNX export (:class:`ExportedModel`, run with ONNX Runtime on the CPU).
        ``model_name``: how messages name the model (default: the export folder, else "the network").

        An export is accepted only if its graphs reproduce the descriptors the index's model gave for the
        index's probe query (:mod:`minklocpp.localization.probe`); its manifest's fingerprint is not trusted."""
        exported = isinstance(net, ExportedModel)
        if model_name is None:
            model_name = f"the export {net.directory}" if exported and net.directory is not None else "the network"
        self.model_name = model_name
        fp = net.fingerprint if exported else model_fingerprint(net)
        if index.meta.get("model_fingerprint") != fp:
            raise IndexMismatchError(
                "the index was built by another model "
                f"(fingerprint {str(index.meta.get('model_fingerprint'))[:12]}…, "
                f"this model {fp[:12]}…); rebuild it with src/index.py"
            )
        dims = net.descriptor_dims
        for name, d in index.meta["dims"].items():
            if dims.get(name) != d:
                raise IndexMismatchError(
                    f"'{name}' descriptors: size {d} in the index, {dims.get(name)} from the model"
                )
        if exported:
            why = export_probe_error(net, pipeline, index.meta.get("probe"))
            if why is not None:
                raise IndexMismatchError(
                    f"{model_name} is not the model that built the index: {why}; export the checkpoint "
                    f"{index.meta.get('checkpoint')} with src/export.py, or rebuild the index with src/index.py"
                )
        self.net, self.index, self.pipeline, self.device = (
            net if exported else net.eval().to(device),
            index,
            pipeline,
            device,
        )
        self.query_check = QueryCheck.from_meta(index.meta)

    @classmethod
    def load(
        cls,
        index_dir: str | os.PathLike,
        ckpt_path: str | os.PathLike | None = None,
        device: str = "cpu",
        runtime: str = "torch",
        export_dir: str | os.PathLike | None = None,
    ) -> "Localizer":
        """The index in ``index_dir`` and the checkpoint it was built from (or ``ckpt_path``).

        ``runtime="onnx"``: run the ONNX export of that checkpoint with ONNX Runtime instead (``export_dir``,
        default ``<run>/export/onnx`` written by ``src/export.py``; the checkpoint itself is not read)."""
        index = PlaceIndex.load(index_dir)
        ckpt = Path(ckpt_path or index.meta.get("checkpoint") or "")
        if runtime == "onnx":
            folder = Path(export_dir or default_export_dir(ckpt, "onnx"))
            net, name = ExportedModel.load(folder), f"the ONNX export {folder}"
        elif runtime != "torch":
            raise ValueError(f"runtime={runtime!r}: choose 'torch' or 'onnx'")
        elif not ckpt.is_file():
            raise FileNotFoundError(
                f"{index_dir}: the checkpoint {ckpt} that built this index is not there; pass ckpt_path"
            )
        else:
            (net, _), name = load_network(ckpt), f"the checkpoint {ckpt}"
        return cls(net, index, index.pipeline, device, name)

    @torch.no_grad()
    def describe(self, cloud: np.ndarray | None = None, image: np.ndarray | None = None) -> tuple[str, np.ndarray]:
        """(descriptor name used, (D,) descriptor) for the given sensor data."""
        if cloud is None and image is None:
            raise ValueError("localize needs a cloud, an image, or both")
        used = fallback_descriptor("fused", cloud is not None, image is not None, set(self.index.indexes))
        if used is None or used not in self.index.indexes:
            given = "cloud" if cloud is not None else "image"
            raise ValueError(
                f"this model and index cannot localise from the {given} alone (index descriptors: "
                f"{sorted(self.index.indexes)})"
            )
        if "fused" not in self.index.indexes:  # a single-modality model
            used = next(iter(self.index.indexes))
            if (used == "cloud" and cloud is None) or (used == "image" and image is None):
                raise ValueError(f"this is a {used}-only model: give a {used}")
        desc = model_outputs(self.net, self.pipeline, cloud, image, self.device)[used]
        if not np.isfinite(desc).all():
            raise NonFiniteDescriptorError(
                f"{self.model_name} gave a non-finite '{used}' descriptor (NaN or inf) for this query; "
                "no match is reported (is the model diverged, or the query broken?)"
            )
        return used, desc

    def localize(
        self,
        cloud: np.ndarray | str | os.PathLike | None = None,
        image: np.ndarray | str | os.PathLike | None = None,
        k: int = 5,
        check_input: bool = True,
    ) -> Localization:
        """Top-``k`` database places for a query (arrays, or file paths).

        ``check_input``: refuse (DataFormatError) a cloud whose point count or spread is not that of the
        submaps the model was trained and indexed on (:class:`QueryCheck`), e.g. a float32 file."""
        where = cloud if isinstance(cloud, (str, os.PathLike)) else "query cloud"
        if isinstance(cloud, (str, os.PathLike)):
            cloud = read_query_cloud(cloud)
        if cloud is not None:
            cloud = np.asarray(cloud, dtype=np.float64)
            if cloud.ndim != 2 or cloud.shape[1] != 3:
                raise DataFormatError(f"{where}: expected an (N, 3) cloud, got shape {cloud.shape}")
            check_submap(cloud, where)
            if check_input:
                self.query_check(cloud, where)
        if isinstance(image, (str, os.PathLike)):
            image = read_image(image)
        used, desc = self.describe(cloud, image)
        dist, ids = self.index.search(used, desc[None], k)
        matches = [
            Match(
                r + 1,
                (float(self.index.positions[i][0]), float(self.index.positions[i][1])),
                str(self.index.runs[i]),
                str(self.index.rel_paths[i]),
                float(dist[0, r]),
            )
            for r, i in enumerate(ids[0])
            if i >= 0
        ]
        return Localization(used, matches)
