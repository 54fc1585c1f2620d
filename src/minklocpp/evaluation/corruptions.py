"""Degraded sensor inputs for robustness evaluation (applied to queries only; the database stays clean).

Each corruption acts on the raw loaded data of one element, before the model's transforms:
a cloud is (N, 3) float in the PointNetVLAD [-1, 1] frame (metres / ~20), an image is (H, W, 3) uint8.
A corruption may remove a modality altogether (``None``); the evaluation then answers with the
remaining one (see :mod:`minklocpp.evaluation.robustness`). Randomness comes from the generator passed
in, seeded per element, so every corruption is reproducible.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from PIL import Image, ImageFilter

Cloud = np.ndarray | None
Picture = np.ndarray | None


class Corruption:
    """Base: identity on both modalities; subclasses override one or both."""

    name: str = "clean"

    def cloud(self, pts: np.ndarray, rng: np.random.Generator) -> Cloud:
        return pts

    def image(self, img: np.ndarray, rng: np.random.Generator) -> Picture:
        return img

    def __call__(self, pts: Cloud, img: Picture, rng: np.random.Generator) -> tuple[Cloud, Picture]:
        return (self.cloud(pts, rng) if pts is not None else None, self.image(img, rng) if img is not None else None)

    def describe(self) -> str:
        fields = {k: v for k, v in vars(self).items() if not k.startswith("_")}
        return self.name + (" (" + ", ".join(f"{k}={v}" for k, v in fields.items()) + ")" if fields else "")


@dataclass
class ImageMissing(Corruption):
    """The camera delivers nothing."""

    name = "image_missing"

    def image(self, img: np.ndarray, rng: np.random.Generator) -> Picture:
        return None


@dataclass
class ImageBlack(Corruption):
    """The camera delivers an all-black frame (e.g. a covered lens)."""

    name = "image_black"

    def image(self, img: np.ndarray, rng: np.random.Generator) -> Picture:
        return np.zeros_like(img)


@dataclass
class ImageDark(Corruption):
    """Night-like: intensities scaled by ``factor`` then gamma ``gamma`` (> 1 darkens mid-tones),
    plus sensor noise of std ``noise`` (in 0..255 units) amplified as in a high-gain exposure."""

    factor: float = 0.25
    gamma: float = 1.5
    noise: float = 4.0
    name = "image_dark"

    def image(self, img: np.ndarray, rng: np.random.Generator) -> Picture:
        x = (img.astype(np.float64) / 255.0) ** self.gamma * self.factor * 255.0
        x = x + rng.normal(0.0, self.noise, x.shape)
        return np.clip(np.rint(x), 0, 255).astype(np.uint8)


@dataclass
class ImageNoise(Corruption):
    """Additive Gaussian noise of std ``sigma`` (0..255 units)."""

    sigma: float = 25.0
    name = "image_noise"

    def image(self, img: np.ndarray, rng: np.random.Generator) -> Picture:
        return np.clip(np.rint(img.astype(np.float64) + rng.normal(0.0, self.sigma, img.shape)), 0, 255).astype(
            np.uint8
        )


@dataclass
class ImageBlur(Corruption):
    """Gaussian blur of radius ``radius`` pixels (defocus, rain on the lens)."""

    radius: float = 2.0
    name = "image_blur"

    def image(self, img: np.ndarray, rng: np.random.Generator) -> Picture:
        return np.asarray(Image.fromarray(img).filter(ImageFilter.GaussianBlur(self.radius)), dtype=np.uint8)


@dataclass
class CloudMissing(Corruption):
    """The LiDAR delivers nothing."""

    name = "cloud_missing"

    def cloud(self, pts: np.ndarray, rng: np.random.Generator) -> Cloud:
        return None


@dataclass
class PointDropout(Corruption):
    """A random fraction ``rate`` of the points is lost (the rest is kept as is)."""

    rate: float = 0.5
    name = "point_dropout"

    def __post_init__(self) -> None:
        if not 0.0 <= self.rate < 1.0:
            raise ValueError(f"eval.corruptions: point_dropout rate must lie in [0, 1), got {self.rate}")

    def cloud(self, pts: np.ndarray, rng: np.random.Generator) -> Cloud:
        keep = max(int(round(pts.shape[0] * (1.0 - self.rate))), 1)
        return pts[np.sort(rng.choice(pts.shape[0], keep, replace=False))]


@dataclass
class PointNoise(Corruption):
    """Gaussian noise of std ``sigma`` on every coordinate, clipped to [-1, 1] (in that frame 0.01 is ~20 cm)."""

    sigma: float = 0.01
    name = "point_noise"

    def cloud(self, pts: np.ndarray, rng: np.random.Generator) -> Cloud:
        return np.clip(pts + rng.normal(0.0, self.sigma, pts.shape), -1.0, 1.0)


@dataclass
class OccludingBlock(Corruption):
    """A fronto-parallel cuboid hides part of the scene: the points inside a random square of the XY
    plane covering ``area`` of the cloud's XY bounding box are removed over the full height (the
    geometry of the authors' RemoveRandomBlock augmentation, but the points are gone, not moved)."""

    area: float = 0.2
    name = "occluding_block"

    def __post_init__(self) -> None:
        if not 0.0 < self.area < 1.0:
            raise ValueError(f"eval.corruptions: occluding_block area must lie in (0, 1), got {self.area}")

    def cloud(self, pts: np.ndarray, rng: np.random.Generator) -> Cloud:
        lo, hi = pts[:, :2].min(axis=0), pts[:, :2].max(axis=0)
        span = hi - lo
        side = np.sqrt(self.area) * span  # a square in the normalised box: area * bounding-box area
        x0, y0 = lo + rng.random(2) * (span - side)
        inside = (pts[:, 0] >= x0) & (pts[:, 0] <= x0 + side[0]) & (pts[:, 1] >= y0) & (pts[:, 1] <= y0 + side[1])
        return pts[~inside] if (~inside).any() else pts[:1]


@dataclass
class YawRotation(Corruption):
    """The query cloud turned about the vertical axis through its centroid (the origin of the normalised frame)
    by ``angle_deg``, counter-clockwise seen from above; ``angle_deg`` None draws the yaw uniformly in [0, 360)
    per query from its seeded generator (LoGG3D-Net's ``--eval_random_rotation``). The image is left as it is.
    A rigid turn: points are not clipped (a corner of the [-1, 1] box goes out to ~1.41)."""

    angle_deg: float | None = 180.0
    name = "yaw_rotation"

    def cloud(self, pts: np.ndarray, rng: np.random.Generator) -> Cloud:
        """(N, 3) -> (N, 3), x and y turned, z as it was."""
        angle = np.deg2rad(rng.uniform(0.0, 360.0) if self.angle_deg is None else float(self.angle_deg))
        c, s = np.cos(angle), np.sin(angle)
        out = np.array(pts, dtype=np.float64, copy=True)
        out[:, 0] = c * pts[:, 0] - s * pts[:, 1]
        out[:, 1] = s * pts[:, 0] + c * pts[:, 1]
        return out
