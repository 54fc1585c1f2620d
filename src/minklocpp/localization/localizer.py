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

from minklocpp.data.batch import Batch
from minklocpp.data.datasets import keep_points, quantize
from minklocpp.data.formats import (
    DataFormatError,
    check_submap,
    read_cloud_bin,
    read_image,
    read_ply_xyz,
)
from minklocpp.data.transforms import ImageTransform
from minklocpp.evaluation.robustness import fallback_descriptor
from minklocpp.localization.index import IndexMismatchError, PlaceIndex


def model_fingerprint(net: torch.nn.Module) -> str:
    """sha256 of the network's parameters and buffers (names, shapes, bytes): equal iff the same model."""
    h = hashlib.sha256()
    for name, t in sorted(net.state_dict().items()):
        h.update(name.encode())
        h.update(str(tuple(t.shape)).encode())
        h.update(t.detach().cpu().contiguous().numpy().tobytes())
    return h.hexdigest()


@dataclass(frozen=True)
class QueryPipeline:
    """Raw sensor data -> a model batch, exactly as the evaluation loader does it."""

    quantization_step: float
    max_points: int | None
    image_size: tuple[int, int] | None
    seed: int = 0

    def batch(self, cloud: np.ndarray | None, image: np.ndarray | None, device: torch.device | str = "cpu") -> Batch:
        coords = feats = images = None
        if cloud is not None:
            pts = keep_points(cloud, self.max_points, np.random.default_rng([self.seed, 0, 0, 0x5EED]))
            vox = quantize(pts.astype(np.float32), self.quantization_step)
            coords = torch.from_numpy(np.c_[np.zeros((vox.shape[0], 1), np.int32), vox])
            feats = torch.ones((coords.shape[0], 1))
        if image is not None:
            images = ImageTransform(size=self.image_size)(image)[None]
        return Batch(coords, feats, images, torch.zeros(1, 2, dtype=torch.float64), torch.zeros(1, dtype=torch.long)).to(device)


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


class Localizer:
    """A trained network, its query pipeline and a place index built by that same network."""

    def __init__(self, net: torch.nn.Module, index: PlaceIndex, pipeline: QueryPipeline, device: str | torch.device = "cpu") -> None:
        fp = model_fingerprint(net)
        if index.meta.get("model_fingerprint") != fp:
            raise IndexMismatchError(
                f"the index was built by another model (fingerprint {str(index.meta.get('model_fingerprint'))[:12]}…, "
                f"this model {fp[:12]}…); rebuild it with src/index.py"
            )
        dims = net.descriptor_dims
        for name, d in index.meta["dims"].items():
            if dims.get(name) != d:
                raise IndexMismatchError(f"'{name}' descriptors: size {d} in the index, {dims.get(name)} from the model")
        self.net, self.index, self.pipeline, self.device = net.eval().to(device), index, pipeline, device

    @classmethod
    def load(cls, index_dir: str | os.PathLike, ckpt_path: str | os.PathLike | None = None, device: str = "cpu") -> "Localizer":
        """The index in ``index_dir`` and the checkpoint it was built from (or ``ckpt_path``)."""
        from minklocpp.tasks.evaluate import load_checkpoint_module

        index = PlaceIndex.load(index_dir)
        ckpt = Path(ckpt_path or index.meta.get("checkpoint") or "")
        if not ckpt.is_file():
            raise FileNotFoundError(f"{index_dir}: the checkpoint {ckpt} that built this index is not there; pass ckpt_path")
        module, _ = load_checkpoint_module(ckpt, torch.nn.Identity(), None, "")
        p = index.meta["pipeline"]
        size = tuple(p["image_size"]) if p.get("image_size") else None
        return cls(module.net, index, QueryPipeline(p["quantization_step"], p["max_points"], size, p.get("seed", 0)), device)

    @torch.no_grad()
    def describe(self, cloud: np.ndarray | None = None, image: np.ndarray | None = None) -> tuple[str, np.ndarray]:
        """(descriptor name used, (D,) descriptor) for the given sensor data."""
        if cloud is None and image is None:
            raise ValueError("localize needs a cloud, an image, or both")
        used = fallback_descriptor("fused", cloud is not None, image is not None, set(self.index.indexes))
        if used is None or used not in self.index.indexes:
            given = "cloud" if cloud is not None else "image"
            raise ValueError(f"this model and index cannot localise from the {given} alone (index descriptors: {sorted(self.index.indexes)})")
        if "fused" not in self.index.indexes:  # a single-modality model
            used = next(iter(self.index.indexes))
            if (used == "cloud" and cloud is None) or (used == "image" and image is None):
                raise ValueError(f"this is a {used}-only model: give a {used}")
        out = self.net(self.pipeline.batch(cloud, image, self.device)).as_dict()
        return used, out[used][0].float().cpu().numpy()

    def localize(self, cloud: np.ndarray | str | os.PathLike | None = None, image: np.ndarray | str | os.PathLike | None = None, k: int = 5) -> Localization:
        """Top-``k`` database places for a query (arrays, or file paths)."""
        if isinstance(cloud, (str, os.PathLike)):
            cloud = read_query_cloud(cloud)
        if isinstance(image, (str, os.PathLike)):
            image = read_image(image)
        used, desc = self.describe(cloud, image)
        dist, ids = self.index.search(used, desc[None], k)
        matches = [Match(r + 1, (float(self.index.positions[i][0]), float(self.index.positions[i][1])), str(self.index.runs[i]), str(self.index.rel_paths[i]), float(dist[0, r]))
                   for r, i in enumerate(ids[0]) if i >= 0]
        return Localization(used, matches)
