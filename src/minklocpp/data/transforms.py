"""Augmentations as in the MinkLoc++ code (``datasets/augmentation.py``, ``aug_mode=1``).

Every transform takes an explicit ``numpy.random.Generator`` so results depend only on the seed,
the epoch and the element (resumed runs see the same augmentations as uninterrupted ones).
Clouds are (N, 3) float arrays in the PointNetVLAD [-1, 1] frame.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Mapping

import numpy as np
import torch
from torchvision.transforms import v2 as T

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)

CloudTransform = Callable[[np.ndarray, np.random.Generator], np.ndarray]


@dataclass
class JitterPoints:
    """Gaussian noise N(0, sigma^2) per coordinate, clipped to +-clip."""

    sigma: float = 0.001
    clip: float = 0.002

    def __call__(self, pts: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        return pts + np.clip(rng.normal(0.0, self.sigma, pts.shape), -self.clip, self.clip)


@dataclass
class RemoveRandomPoints:
    """Set int(N * r) random points to the origin, r ~ U(r_min, r_max). They collapse into the
    origin voxel, as in the original (points are not dropped)."""

    r_min: float = 0.0
    r_max: float = 0.1

    def __call__(self, pts: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        n = int(pts.shape[0] * rng.uniform(self.r_min, self.r_max))
        if n == 0:
            return pts
        pts = pts.copy()
        pts[rng.choice(pts.shape[0], n, replace=False)] = 0.0
        return pts


@dataclass
class RandomTranslation:
    """Translate the whole cloud by max_delta * N(0, I_3)."""

    max_delta: float = 0.01

    def __call__(self, pts: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        return pts + self.max_delta * rng.standard_normal((1, 3))


@dataclass
class RemoveRandomBlock:
    """Fronto-parallel cuboid erasing: with probability p, every point inside a random XY box
    (area U(scale) of the XY bounding box, aspect U(ratio)) over the full Z range is set to the origin."""

    p: float = 0.4
    scale: tuple[float, float] = (0.02, 0.33)
    ratio: tuple[float, float] = (0.3, 3.3)

    def __call__(self, pts: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        if rng.random() >= self.p:
            return pts
        lo, hi = pts[:, :2].min(axis=0), pts[:, :2].max(axis=0)
        span = hi - lo
        area = span[0] * span[1] * rng.uniform(*self.scale)
        aspect = rng.uniform(*self.ratio)
        h, w = np.sqrt(area * aspect), np.sqrt(area / aspect)
        x0 = lo[0] + rng.random() * (span[0] - w)
        y0 = lo[1] + rng.random() * (span[1] - h)
        mask = (pts[:, 0] > x0) & (pts[:, 0] < x0 + w) & (pts[:, 1] > y0) & (pts[:, 1] < y0 + h)
        pts = pts.copy()
        pts[mask] = 0.0
        return pts


@dataclass
class RandomRotationZ:
    """Rotate about z by U(-max_deg, max_deg) (the per-batch transform: one draw for the whole batch)."""

    max_deg: float = 5.0

    def __call__(self, pts: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        a = np.deg2rad(rng.uniform(-self.max_deg, self.max_deg))
        c, s = np.cos(a), np.sin(a)
        R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        return pts @ R.T


@dataclass
class RandomFlip:
    """One draw r: negate x if r <= p_x, else negate y if r <= p_x + p_y, else nothing."""

    p_x: float = 0.25
    p_y: float = 0.25

    def __call__(self, pts: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        r = rng.random()
        if r <= self.p_x:
            return pts * np.array([-1.0, 1.0, 1.0])
        if r <= self.p_x + self.p_y:
            return pts * np.array([1.0, -1.0, 1.0])
        return pts


class ComposeCloud:
    """Apply the transforms of a mapping in order; None entries are switched off (so a Hydra
    override ``data.cloud_augment.remove_block=null`` disables one step)."""

    def __init__(self, transforms: Mapping[str, CloudTransform | None] | None = None) -> None:
        self.transforms = {k: t for k, t in (transforms or {}).items() if t is not None}

    def __call__(self, pts: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        for t in self.transforms.values():
            pts = t(pts, rng)
        return pts

    def __len__(self) -> int:
        return len(self.transforms)


class ImageTransform:
    """uint8 (H, W, 3) -> float32 (3, H, W): optional resize, colour jitter, random erasing
    (before normalisation, as in the original), ImageNet normalisation.

    Randomness comes from a torch generator seeded from ``rng``, so it is reproducible.

    Args:
        size: (H, W) to resize to, or None to keep the stored size.
        color_jitter: (brightness, contrast, saturation, hue) or None.
        erasing_p / erasing_scale: torchvision RandomErasing probability and area range; p=0 disables.
    """

    def __init__(
        self,
        size: tuple[int, int] | list[int] | None = None,
        color_jitter: tuple[float, float, float, float] | list[float] | None = None,
        erasing_p: float = 0.0,
        erasing_scale: tuple[float, float] | list[float] = (0.1, 0.4),
    ) -> None:
        self.size = tuple(size) if size is not None else None
        self.color_jitter = T.ColorJitter(*color_jitter) if color_jitter is not None else None
        self.erasing = T.RandomErasing(p=erasing_p, scale=tuple(erasing_scale), value=0) if erasing_p > 0 else None
        self.normalize = T.Normalize(IMAGENET_MEAN, IMAGENET_STD)

    @property
    def random(self) -> bool:
        return self.color_jitter is not None or self.erasing is not None

    def __call__(self, image: np.ndarray, rng: np.random.Generator | None = None) -> torch.Tensor:
        return self.finish(self.prepare(image), rng)

    def prepare(self, image: np.ndarray) -> torch.Tensor:
        """The deterministic first part: uint8 (H, W, 3) -> uint8 (3, H', W'), resized. It depends on the
        image and ``size`` alone, so its result can be cached between epochs (augmentation comes after)."""
        x = torch.from_numpy(np.ascontiguousarray(image)).permute(2, 0, 1)
        if self.size is not None and tuple(x.shape[1:]) != self.size:
            x = T.functional.resize(x, list(self.size), antialias=True)
        return x

    def finish(self, x: torch.Tensor, rng: np.random.Generator | None = None) -> torch.Tensor:
        """The rest, on the output of :meth:`prepare` (not modified): to float, colour jitter and random
        erasing (training), ImageNet normalisation."""
        x = x.float().div_(255.0)
        if self.random:
            seed = int(rng.integers(0, 2**63 - 1)) if rng is not None else int(torch.randint(0, 2**62, (1,)))
            with torch.random.fork_rng(devices=[]):
                # the CPU generator only: torch.manual_seed also seeds CUDA, which without a GPU queues a lazy
                # call with a captured stack trace (~1 ms per sample, 17 % of the converged data path)
                torch.random.default_generator.manual_seed(seed)
                if self.color_jitter is not None:
                    x = self.color_jitter(x)
                if self.erasing is not None:
                    x = self.erasing(x)
        return self.normalize(x)
