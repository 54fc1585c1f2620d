"""Training-free image descriptors: a tiny image and a grid of gradient-orientation histograms (HOG)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from PIL import Image

from minklocpp.baselines.base import Baseline


def grey_thumbnail(image: np.ndarray, height: int, width: int) -> np.ndarray:
    """(H, W, 3) uint8 -> (height, width) float64 luminance in [0, 1], area-averaged (PIL box filter)."""
    lum = (np.asarray(image, dtype=np.float32) @ np.array([0.299, 0.587, 0.114], dtype=np.float32)) / 255.0
    return np.asarray(Image.fromarray(lum, mode="F").resize((width, height), Image.Resampling.BOX), dtype=np.float64)


@dataclass
class TinyImage(Baseline):
    """Tiny image (Torralba et al., 2008): the grey image shrunk to ``height`` x ``width``, zero mean and
    unit norm (invariant to brightness and contrast). Retrieval by L2 distance.

    Args:
        height, width: thumbnail size in pixels.
    """

    height: int = 16
    width: int = 16
    modality: str = "image"

    def __post_init__(self) -> None:
        if int(self.height) < 1 or int(self.width) < 1:
            raise ValueError(f"baseline.height / baseline.width must be >= 1, got {self.height} x {self.width}")

    def describe(self, image: np.ndarray) -> np.ndarray:
        """(H, W, 3) uint8 -> (height * width,) float32."""
        t = grey_thumbnail(image, self.height, self.width).ravel()
        t = t - t.mean()
        n = np.linalg.norm(t)
        return (t / n if n > 0 else t).astype(np.float32)


@dataclass
class HOG(Baseline):
    """Histograms of oriented gradients (Dalal & Triggs, 2005) over the grey image resized to
    ``height`` x ``width``: unsigned orientations in ``bins`` bins per ``cell`` x ``cell`` pixel cell,
    weighted by gradient magnitude (bilinear in orientation); each 2 x 2 block of cells L2-Hys
    normalised (clipped at 0.2); the whole vector scaled to unit norm. Retrieval by L2 distance.

    Args:
        height, width: working image size (multiples of ``cell``).
        cell: cell size in pixels.
        bins: orientation bins over [0, 180) degrees.
    """

    height: int = 48
    width: int = 64
    cell: int = 8
    bins: int = 9
    modality: str = "image"

    def __post_init__(self) -> None:
        if int(self.cell) < 1 or int(self.bins) < 1:
            raise ValueError(f"baseline.cell and baseline.bins must be >= 1, got {self.cell}, {self.bins}")
        if (
            self.height % self.cell
            or self.width % self.cell
            or self.height < 2 * self.cell
            or self.width < 2 * self.cell
        ):
            raise ValueError(
                f"baseline.height / width ({self.height} x {self.width}) must be multiples of baseline.cell "
                f"({self.cell}) and at least two cells"
            )

    def describe(self, image: np.ndarray) -> np.ndarray:
        """(H, W, 3) uint8 -> (blocks * 4 * bins,) float32."""
        g = grey_thumbnail(image, self.height, self.width)
        gy, gx = np.gradient(g)
        mag = np.hypot(gx, gy)
        ang = np.mod(np.degrees(np.arctan2(gy, gx)), 180.0) / (180.0 / self.bins)  # [0, bins)
        lo = np.floor(ang).astype(np.int64) % self.bins
        frac = ang - np.floor(ang)
        hi = (lo + 1) % self.bins
        ch, cw = self.height // self.cell, self.width // self.cell
        cell_id = (np.arange(self.height)[:, None] // self.cell) * cw + np.arange(self.width)[None, :] // self.cell
        hist = np.zeros(ch * cw * self.bins)
        np.add.at(hist, (cell_id * self.bins + lo).ravel(), (mag * (1 - frac)).ravel())
        np.add.at(hist, (cell_id * self.bins + hi).ravel(), (mag * frac).ravel())
        hist = hist.reshape(ch, cw, self.bins)
        blocks = np.concatenate(
            [hist[:-1, :-1], hist[1:, :-1], hist[:-1, 1:], hist[1:, 1:]], axis=2
        )  # (ch-1, cw-1, 4*bins)
        blocks = blocks / np.sqrt(np.square(blocks).sum(axis=2, keepdims=True) + 1e-6)
        blocks = np.minimum(blocks, 0.2)
        blocks = blocks / np.sqrt(np.square(blocks).sum(axis=2, keepdims=True) + 1e-6)
        v = blocks.ravel()
        n = np.linalg.norm(v)
        return (v / n if n > 0 else v).astype(np.float32)
