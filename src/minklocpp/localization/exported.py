"""A network exported by ``src/export.py``, run with ONNX Runtime: the deployment side of the export.

    model = ExportedModel.load("logs/train/runs/<run>/export/onnx")
    out = model.describe(points=cloud, image=rgb)     # {"fused": (D,), "cloud": (D,), "image": (D,)}

The folder holds one ``.onnx`` file per graph (``cloud``: raw points -> descriptor, ``cloud_voxels``:
quantised voxels -> descriptor, ``image``, ``fused`` and ``fused_voxels``) and ``manifest.json``: the input
pipeline, the descriptor sizes, the fingerprint of the network and the SHA-256 of every file, checked before a file is
opened. The manifest is signed by nothing, so a place index does not trust its fingerprint: the localiser
runs the graphs on the index's probe query and compares them with the descriptors the index's model gave
(:mod:`minklocpp.localization.probe`).

Trust: an ONNX file is a graph of standard operators that ONNX Runtime interprets; it cannot run Python.
A TorchScript export (``format=torchscript``) is code: ``torch.jit.load`` runs what it contains, so this
module never loads one, and a TorchScript file should be loaded only if you exported it yourself.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from minklocpp.data.formats import DataFormatError
from minklocpp.data.input_pipeline import InputPipeline
from minklocpp.run_dir import RunDir

MANIFEST = "manifest.json"
# 2: input_pipeline is InputPipeline.to_dict() (versioned), the deployment notes under input_format;
# 1: input_pipeline held both, nested (points / voxels / image); still read
MANIFEST_VERSION = 2
READS_VERSIONS = (1, 2)
# the key of the manifest that holds the input pipeline (minklocpp.data.input_pipeline)
PIPELINE_KEY = "input_pipeline"


def default_export_dir(ckpt: str | os.PathLike, fmt: str) -> Path:
    """``<run>/export/<format>`` for a checkpoint in ``<run>/checkpoints/``, else ``<ckpt folder>/export/<format>``."""
    ckpt = Path(ckpt)
    run = ckpt.parent.parent if ckpt.parent.name == RunDir.CHECKPOINTS else ckpt.parent
    return run / "export" / fmt


def sha256_bytes(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


# what every reader of an export needs from its manifest (src/export.py writes them all)
MANIFEST_KEYS = ("format", "graphs", "descriptor_dims", "model_fingerprint", PIPELINE_KEY)


def read_manifest(directory: str | os.PathLike) -> dict:
    """The ``manifest.json`` of an export folder (DataFormatError if absent, unreadable or of another version)."""
    path = Path(directory) / MANIFEST
    if not path.is_file():
        raise DataFormatError(f"{directory}: not an export folder (no {MANIFEST}); write one with src/export.py")
    try:
        manifest = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise DataFormatError(f"{path}: unreadable ({e})") from e
    if not isinstance(manifest, dict) or manifest.get("manifest_version") not in READS_VERSIONS:
        raise DataFormatError(
            f"{path}: manifest version {manifest.get('manifest_version') if isinstance(manifest, dict) else '?'}, "
            f"this version reads {' and '.join(map(str, READS_VERSIONS))}"
        )
    missing = [k for k in MANIFEST_KEYS if k not in manifest]
    if missing:
        raise DataFormatError(
            f"{path}: no {', '.join(repr(k) for k in missing)} (a manifest of src/export.py has "
            f"{', '.join(MANIFEST_KEYS)}); export the checkpoint again"
        )
    graphs = manifest["graphs"]
    bad = (
        [str(n) for n, e in graphs.items() if not isinstance(e, dict) or not {"file", "sha256"} <= set(e)]
        if isinstance(graphs, dict)
        else None
    )
    if bad is None or bad:
        raise DataFormatError(
            f"{path}: 'graphs' must map each graph name to its 'file' and 'sha256'"
            + (f" ({', '.join(bad)} lacks them)" if bad else f", got {type(graphs).__name__}")
        )
    InputPipeline.from_dict(manifest[PIPELINE_KEY], f"{path}: {PIPELINE_KEY}")  # a ValueError naming the key
    return manifest


@dataclass
class ExportedModel:
    """ONNX Runtime sessions of an export folder and its manifest.

    Attributes:
        manifest: the parsed ``manifest.json``.
        sessions: graph name -> ``onnxruntime.InferenceSession``.
        directory: the export folder it was loaded from (None: built in memory).
    """

    manifest: dict
    sessions: dict
    directory: Path | None = None

    @classmethod
    def load(cls, directory: str | os.PathLike, threads: int | None = None) -> "ExportedModel":
        """Open every ONNX graph of ``directory`` after checking its SHA-256 against the manifest.

        ``threads``: ONNX Runtime intra-op threads (None: ONNX Runtime's default)."""
        import onnxruntime as ort

        directory = Path(directory)
        manifest = read_manifest(directory)
        if manifest.get("format") != "onnx":
            raise DataFormatError(
                f"{directory}: a {manifest.get('format')} export; ONNX Runtime runs format=onnx exports only"
            )
        options = ort.SessionOptions()
        if threads is not None:
            options.intra_op_num_threads = int(threads)
            options.inter_op_num_threads = 1
        sessions = {}
        for name, entry in manifest["graphs"].items():
            path = directory / entry["file"]
            if path.parent != directory or not path.is_file():
                raise DataFormatError(
                    f"{directory}: the manifest names {entry['file']}, which is not a file of this folder"
                )
            data = path.read_bytes()
            if sha256_bytes(data) != entry["sha256"]:
                raise DataFormatError(f"{path}: SHA-256 differs from the manifest (changed after export?)")
            try:
                sessions[name] = ort.InferenceSession(data, options, providers=["CPUExecutionProvider"])
            except Exception as e:  # noqa: BLE001 - onnxruntime raises its own classes for a file it cannot read
                why = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
                raise DataFormatError(
                    f"{path}: ONNX Runtime cannot load this graph ({why[:300]}); export the checkpoint again"
                ) from e
        return cls(manifest, sessions, directory)

    @property
    def fingerprint(self) -> str:
        """The :func:`minklocpp.localization.localizer.model_fingerprint` the manifest declares (unsigned: a
        place index checks what the graphs compute instead, :mod:`minklocpp.localization.probe`)."""
        return self.manifest["model_fingerprint"]

    @property
    def input_pipeline(self) -> InputPipeline:
        """The input pipeline the graphs expect (the manifest's, checked when it was read)."""
        where = self.directory / MANIFEST if self.directory is not None else MANIFEST
        return InputPipeline.from_dict(self.manifest[PIPELINE_KEY], f"{where}: {PIPELINE_KEY}")

    @property
    def descriptor_dims(self) -> dict[str, int]:
        return {k: int(v) for k, v in self.manifest["descriptor_dims"].items()}

    def describe(
        self, points: np.ndarray | None = None, image: np.ndarray | None = None, voxels: np.ndarray | None = None
    ) -> dict[str, np.ndarray]:
        """Descriptors of one element, from ``points`` (N, 3) in the submap frame, already subsampled as
        the manifest's pipeline says (quantised inside the graph), or from ``voxels`` (M, 3) int, the
        quantised points; and ``image`` (3, H, W) or (1, 3, H, W) float32, resized and normalised.

        Returns name -> (D,) float32 for the descriptors these inputs give (fused needs both)."""
        if points is not None and voxels is not None:
            raise ValueError("give points or voxels, not both")
        feeds, suffix = {}, ""
        if points is not None:
            points = np.ascontiguousarray(points, dtype=np.float32)
            if points.ndim != 2 or points.shape[1] != 3 or points.shape[0] == 0:
                raise ValueError(f"points must be a non-empty (N, 3) array, got shape {points.shape}")
            if "cloud" not in self.sessions and "cloud_voxels" in self.sessions:
                raise ValueError(
                    f"this export quantises outside the graph ({self.input_pipeline.quantizer}): give voxels"
                )
            feeds["points"] = points
        if voxels is not None:
            voxels = np.ascontiguousarray(voxels, dtype=np.int64)
            if voxels.ndim != 2 or voxels.shape[1] != 3 or voxels.shape[0] == 0:
                raise ValueError(f"voxels must be a non-empty (M, 3) array, got shape {voxels.shape}")
            feeds["voxels"], suffix = voxels, "_voxels"
        cloud_key = "voxels" if voxels is not None else "points"
        if image is not None:
            image = np.ascontiguousarray(image, dtype=np.float32)
            feeds["image"] = image[None] if image.ndim == 3 else image
        if cloud_key in feeds and "image" in feeds and "fused" + suffix in self.sessions:
            fused, cloud, img = self.sessions["fused" + suffix].run(None, feeds)
            return {"fused": fused[0], "cloud": cloud[0], "image": img[0]}
        out = {}
        if cloud_key in feeds and "cloud" + suffix in self.sessions:
            out["cloud"] = self.sessions["cloud" + suffix].run(None, {cloud_key: feeds[cloud_key]})[0][0]
        if "image" in feeds and "image" in self.sessions:
            out["image"] = self.sessions["image"].run(None, {"image": feeds["image"]})[0][0]
        return out
