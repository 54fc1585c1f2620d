"""The input pipeline: how raw sensor data becomes what a network is fed, one type with one versioned schema.

A checkpoint stores it (``CheckpointMeta.input_config``, so evaluation feeds the model as it was trained), a
place index (``meta.json``: ``pipeline``) and an export's ``manifest.json`` (``input_pipeline``) record it, and
the localiser feeds queries through it (:meth:`InputPipeline.batch`, as the evaluation loader does). Each of
them writes :meth:`InputPipeline.to_dict` and reads :meth:`InputPipeline.from_dict`, which checks the schema
(a ``ValueError`` naming the key and the file) and still reads the unversioned dicts written before it: a
checkpoint's ``{max_points, quantization_step, quantizer, image_size}``, an index's (the same and ``seed``) and
the nested ``points`` / ``image`` block of an export manifest of version 1.

    pipeline = InputPipeline.from_dict(json.load(f)["pipeline"], "index/meta.json: pipeline")
    batch = pipeline.batch(cloud, image)      # (N, 3) float64 points, (H, W, 3) uint8 RGB -> a one-element Batch
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass, fields
from functools import cached_property
from typing import Any

import numpy as np
import torch

from minklocpp.data.batch import Batch
from minklocpp.data.datasets import keep_points, quantize
from minklocpp.data.quantize import quantizer_from_spec, spec_of
from minklocpp.data.transforms import IMAGENET_MEAN, IMAGENET_STD, ImageTransform

SCHEMA_VERSION = 1
VERSION_KEY = "version"
# the keys of data.loader (and of the data module's arguments) each fact is read from
LOADER_PATHS = {
    "quantization_step": "quantization_step",
    "max_points": "max_points",
    "image_size": "eval_image_transform.size",
    "seed": "seed",
    "quantizer": "quantizer",
    "num_points": "num_points",
    "use_cloud": "use_cloud",
    "use_image": "use_image",
}
# the facts that define what the model sees: a checkpoint's values replace the evaluation config's
MODEL_FACTS = ("max_points", "quantization_step", "quantizer", "image_size")
_LEGACY_FLAT = {"max_points", "quantization_step", "quantizer", "image_size", "seed"}


class PipelineFieldError(ValueError):
    """One fact of an input pipeline is invalid; ``key`` names it (a field of :class:`InputPipeline`)."""

    def __init__(self, key: str, problem: str) -> None:
        super().__init__(f"{key}: {problem}")
        self.key, self.problem = key, problem


def _int_or_none(key: str, v: Any, low: int) -> int | None:
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or int(v) < low:
        raise PipelineFieldError(key, f"must be an integer >= {low} or null, got {v!r}")
    return int(v)


def _bool_or_none(key: str, v: Any) -> bool | None:
    if v is not None and not isinstance(v, (bool, np.bool_)):
        raise PipelineFieldError(key, f"must be true, false or null, got {v!r}")
    return None if v is None else bool(v)


def _triple(key: str, v: Any, want: tuple[float, ...]) -> tuple[float, ...]:
    if not isinstance(v, (list, tuple)) or len(v) != 3 or not all(isinstance(x, (int, float)) for x in v):
        raise PipelineFieldError(key, f"must be three numbers (R, G, B), got {v!r}")
    if not all(math.isclose(float(x), w, rel_tol=0, abs_tol=1e-9) for x, w in zip(v, want)):
        raise PipelineFieldError(key, f"is {list(v)}; this version normalises images with ImageNet's {list(want)} only")
    return tuple(float(x) for x in v)


@dataclass(frozen=True)
class InputPipeline:
    """Raw sensor data -> a model batch, exactly as the evaluation loader does it.

    Attributes:
        quantization_step: voxel size of the default cube quantiser, in the [-1, 1] submap frame.
        max_points: points kept per submap (a random subset in their original order), None: all.
        image_size: (H, W) images are resized to (antialiased), None: the stored size.
        seed: the seed of the subsampling of ``max_points`` (the evaluation loader's ``seed``).
        quantizer: the spec of a :mod:`minklocpp.data.quantize` quantiser used instead of the cube (``_target_``
            and plain parameters; an already built quantiser is turned into its spec), None: the cube.
        num_points: points per stored submap in the data the model was trained on (None: not recorded).
        use_cloud, use_image: which inputs the model takes (None: not recorded).
        image_mean, image_std: the per-channel normalisation after /255 (ImageNet's: the only one implemented).
    """

    quantization_step: float
    max_points: int | None = None
    image_size: tuple[int, int] | None = None
    seed: int = 0
    quantizer: Any = None
    num_points: int | None = None
    use_cloud: bool | None = None
    use_image: bool | None = None
    image_mean: tuple[float, ...] = IMAGENET_MEAN
    image_std: tuple[float, ...] = IMAGENET_STD

    def __post_init__(self) -> None:
        """Checks every fact (PipelineFieldError naming it) and normalises it to plain values."""
        step = self.quantization_step
        if isinstance(step, bool) or not isinstance(step, (int, float)) or not math.isfinite(step) or not step > 0:
            raise PipelineFieldError("quantization_step", f"must be a number > 0, got {step!r}")
        size = self.image_size
        if size is not None and (
            not isinstance(size, (list, tuple))
            or len(size) != 2
            or any(isinstance(x, bool) or not isinstance(x, (int, np.integer)) or x < 1 for x in size)
        ):
            raise PipelineFieldError("image_size", f"must be [H, W] (two integers >= 1) or null, got {size!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)):
            raise PipelineFieldError("seed", f"must be an integer, got {self.seed!r}")
        try:
            spec = spec_of(quantizer_from_spec(self.quantizer))  # only the suite's quantisers are built
        except (TypeError, ValueError) as e:  # their messages start with the config key: name the field once
            raise PipelineFieldError(
                "quantizer", re.sub(r"^(data\.loader\.)?quantizer:?\s*", "", " ".join(str(e).split()))
            ) from e
        values = {
            "quantization_step": float(step),
            "image_size": None if size is None else (int(size[0]), int(size[1])),
            "seed": int(self.seed),
            "quantizer": spec,
            "max_points": _int_or_none("max_points", self.max_points, 1),
            "num_points": _int_or_none("num_points", self.num_points, 1),
            "use_cloud": _bool_or_none("use_cloud", self.use_cloud),
            "use_image": _bool_or_none("use_image", self.use_image),
            "image_mean": _triple("image_mean", self.image_mean, IMAGENET_MEAN),
            "image_std": _triple("image_std", self.image_std, IMAGENET_STD),
        }
        for k, v in values.items():
            object.__setattr__(self, k, v)

    # ------------------------------------------------------------------ the schema
    def to_dict(self) -> dict[str, Any]:
        """The versioned plain form every file stores (JSON- and weights-only-checkpoint-safe)."""
        out: dict[str, Any] = {VERSION_KEY: SCHEMA_VERSION}
        for f in fields(self):
            v = getattr(self, f.name)
            out[f.name] = list(v) if isinstance(v, tuple) else (dict(v) if isinstance(v, dict) else v)
        return out

    @classmethod
    def from_dict(cls, data: Any, source: str) -> "InputPipeline":
        """The pipeline a file stores; ``source`` names where (``"<file>: <key>"``). A ValueError naming the
        key and ``source`` for a dict of another version, with a missing or unknown key, or an invalid value."""
        if not isinstance(data, Mapping):
            raise ValueError(f"{source}: the input pipeline must be a mapping, got {type(data).__name__}")
        data = {str(k): v for k, v in data.items()}
        if VERSION_KEY in data:
            version = data.pop(VERSION_KEY)
            if version != SCHEMA_VERSION:
                raise ValueError(
                    f"{source}.{VERSION_KEY}: input pipeline version {version!r}; this version reads "
                    f"{SCHEMA_VERSION} (and the unversioned pipelines written before it)"
                )
            names = [f.name for f in fields(cls)]
            missing, unknown = [k for k in names if k not in data], sorted(set(data) - set(names))
            if missing or unknown:
                what = [f"no {', '.join(missing)}"] * bool(missing) + [f"unknown keys {', '.join(unknown)}"] * bool(
                    unknown
                )
                raise ValueError(
                    f"{source}: {'; '.join(what)} (an input pipeline of version {SCHEMA_VERSION} has "
                    f"{', '.join(names)})"
                )
        else:
            data = _legacy(data, source)
        if "quantization_step" not in data:
            raise ValueError(f"{source}: no quantization_step (every input pipeline records it)")
        try:
            return cls(**data)
        except PipelineFieldError as e:
            raise ValueError(f"{source}.{e.key}: {e.problem}") from e

    # ------------------------------------------------------------------ the data loader's side
    @classmethod
    def from_loader(cls, get: Callable[[str], Any], source: str = "data.loader") -> "InputPipeline":
        """The evaluation-time pipeline of a data loader config: ``get(path)`` is the (resolved, plain) value of
        each path of :data:`LOADER_PATHS` under it (``eval_image_transform.size``, ...). Errors name the key."""
        values = {name: get(path) for name, path in LOADER_PATHS.items()}
        if values["quantization_step"] is None:
            raise ValueError(f"{source}.quantization_step: not set")
        try:  # an unset fact takes its default, as the data module's argument does
            return cls(**{name: v for name, v in values.items() if v is not None})
        except PipelineFieldError as e:
            raise ValueError(f"{source}.{LOADER_PATHS[e.key]}: {e.problem}") from e

    @classmethod
    def of_datamodule(cls, dm: Any) -> "InputPipeline":
        """The pipeline of a set-up :class:`minklocpp.data.datamodule.PlaceRecognitionDataModule`."""
        size = dm.eval_image_transform.size
        return cls(
            dm.quantization_step, dm.max_points, size, dm.seed, dm.quantizer, dm.num_points, dm.use_cloud, dm.use_image
        )

    def loader_values(self) -> dict[str, Any]:
        """data.loader path -> value of the facts that define what the model sees (:data:`MODEL_FACTS`)."""
        plain = self.to_dict()
        return {LOADER_PATHS[k]: plain[k] for k in MODEL_FACTS}

    # ------------------------------------------------------------------ raw data -> the network's input
    @cached_property
    def quantizer_fn(self) -> Callable[[np.ndarray], np.ndarray] | None:
        """The built quantiser of ``quantizer`` (None: the cube of ``quantization_step``)."""
        return quantizer_from_spec(self.quantizer)

    def voxels(self, points: np.ndarray) -> np.ndarray:
        """(N, 3) points -> (V, 3) int32 unique voxel coordinates, as the evaluation loader quantises them."""
        points = np.asarray(points, dtype=np.float32)
        fn = self.quantizer_fn
        return fn(points) if fn is not None else quantize(points, self.quantization_step)

    def keep(self, cloud: np.ndarray) -> np.ndarray:
        """The ``max_points`` of the (N, 3) ``cloud`` a query keeps (all when N <= max_points)."""
        return keep_points(cloud, self.max_points, np.random.default_rng([self.seed, 0, 0, 0x5EED]))

    def image(self, image: np.ndarray) -> torch.Tensor:
        """(H, W, 3) uint8 RGB -> (3, H', W') float32, resized to ``image_size`` and normalised."""
        return ImageTransform(size=self.image_size)(image)

    def batch(self, cloud: np.ndarray | None, image: np.ndarray | None, device: torch.device | str = "cpu") -> Batch:
        """A one-element :class:`Batch` of a query: (N, 3) points in the submap frame and/or an (H, W, 3) image."""
        coords = feats = images = None
        if cloud is not None:
            vox = self.voxels(self.keep(cloud))
            coords = torch.from_numpy(np.c_[np.zeros((vox.shape[0], 1), np.int32), vox])
            feats = torch.ones((coords.shape[0], 1))
        if image is not None:
            images = self.image(image)[None]
        return Batch(
            coords, feats, images, torch.zeros(1, 2, dtype=torch.float64), torch.zeros(1, dtype=torch.long)
        ).to(device)


def _legacy(data: dict, source: str) -> dict:
    """The fields of an unversioned pipeline: flat (a checkpoint's or place index's) or an export manifest's
    nested ``points`` / ``image`` (version 1; its prose keys are ignored)."""
    if "points" in data or "image" in data:
        points, image = data.get("points") or {}, data.get("image") or {}
        if not isinstance(points, Mapping) or not isinstance(image, Mapping):
            raise ValueError(f"{source}: 'points' and 'image' must be mappings (an export manifest of version 1)")
        out = {k: points[k] for k in ("max_points", "quantization_step", "quantizer") if k in points}
        out.update(
            {
                new: image[old]
                for old, new in (("size", "image_size"), ("mean", "image_mean"), ("std", "image_std"))
                if old in image
            }
        )
        return out
    unknown = sorted(set(data) - _LEGACY_FLAT)
    if unknown:
        raise ValueError(
            f"{source}: unknown keys {', '.join(unknown)} in an unversioned input pipeline "
            f"(it has {', '.join(sorted(_LEGACY_FLAT))})"
        )
    return dict(data)
