"""Small pictures of dataset elements for galleries and the projector's sprite: the camera frame of a submap
(the closest image in time, as evaluation uses it) and a bird's-eye view of the submap itself.

Everything is read from the files the dataset holds (``PreparedFiles``); nothing needs a model.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
from PIL import Image

from minklocpp.data.benchmark.base import PreparedFiles
from minklocpp.data.datasets import Element, ImageLookup
from minklocpp.data.formats import DataFormatError, read_cloud_bin, read_image, read_lidar2image_index

log = logging.getLogger(__name__)

BACKGROUND = (24, 24, 32)
# bird's-eye colours from low to high points (blue, green, yellow)
_HEIGHT_STOPS = np.array([[40, 90, 210], [60, 200, 120], [250, 225, 60]], dtype=np.float64)


def bird_eye_view(points: np.ndarray, size: int) -> np.ndarray:
    """(size, size, 3) uint8 top-down view of a (P, 3) submap in the PointNetVLAD frame ([-1, 1], x forward,
    y left, z up): forward is up, left is left; a cell shows its highest point, coloured blue (low) to
    yellow (high) over the submap's height range; empty cells are dark."""
    pts = np.asarray(points, dtype=np.float64)
    out = np.empty((size, size, 3), dtype=np.uint8)
    out[:] = BACKGROUND
    if pts.ndim != 2 or pts.shape[1] < 3 or not len(pts):
        return out
    scale = max(1.0, float(np.abs(pts[:, :2]).max()))  # [-1, 1], or a metric submap scaled to fit
    row = np.clip(((1 - pts[:, 0] / scale) / 2 * size).astype(np.int64), 0, size - 1)
    col = np.clip(((1 - pts[:, 1] / scale) / 2 * size).astype(np.int64), 0, size - 1)
    z = pts[:, 2]
    top = np.full(size * size, -np.inf)
    np.maximum.at(top, row * size + col, z)
    hit = np.isfinite(top)
    lo, hi = float(z.min()), float(z.max())
    t = (top[hit] - lo) / (hi - lo) if hi > lo else np.full(int(hit.sum()), 0.5)
    pos = t * (len(_HEIGHT_STOPS) - 1)
    colours = np.stack([np.interp(pos, np.arange(len(_HEIGHT_STOPS)), _HEIGHT_STOPS[:, c]) for c in range(3)], axis=1)
    flat = out.reshape(-1, 3)
    flat[hit] = colours.astype(np.uint8)
    return out


def fit_image(image: np.ndarray, height: int, width: int) -> np.ndarray:
    """(height, width, 3) uint8: ``image`` scaled to fit, centred on the dark background (aspect kept)."""
    h, w = image.shape[:2]
    s = min(height / h, width / w)
    nh, nw = max(1, round(h * s)), max(1, round(w * s))
    small = np.asarray(Image.fromarray(image).resize((nw, nh), Image.BILINEAR))
    out = np.empty((height, width, 3), dtype=np.uint8)
    out[:] = BACKGROUND
    y, x = (height - nh) // 2, (width - nw) // 2
    out[y : y + nh, x : x + nw] = small
    return out


class ElementThumbnails:
    """Camera frames and bird's-eye views of elements, by the submap's relative path (cached).

    Args:
        cloud_root: the folder the ``rel_path`` entries are relative to.
        images: the image lookup of the dataset, or None (no camera: only bird's-eye views).
        num_points: points per submap file (None: any count).
    """

    def __init__(
        self, cloud_root: str | Path, images: ImageLookup | None, num_points: int | None = None, max_cached: int = 4096
    ) -> None:
        self.cloud_root = Path(cloud_root)
        self.images = images
        self.num_points = num_points
        self.max_cached = int(max_cached)
        self._frames: dict[str, np.ndarray | None] = {}
        self._clouds: dict[str, np.ndarray | None] = {}

    @classmethod
    def from_files(cls, files: PreparedFiles, num_points: int | None = None) -> "ElementThumbnails":
        """From a benchmark's prepared files (images when it has an image root and a lidar->image index)."""
        images = None
        if files.image_root and files.lidar2image and Path(files.lidar2image).is_file():
            images = ImageLookup(files.image_root, files.image_pattern, read_lidar2image_index(files.lidar2image))
        return cls(files.cloud_root, images, num_points)

    @property
    def has_camera(self) -> bool:
        return self.images is not None

    def _remember(self, store: dict, key: str, value: np.ndarray | None) -> np.ndarray | None:
        if len(store) < self.max_cached:
            store[key] = value
        return value

    def frame(self, rel_path: str) -> np.ndarray | None:
        """The full-size (H, W, 3) uint8 camera frame of a submap (the closest in time), or None."""
        if self.images is None:
            return None
        if rel_path in self._frames:
            return self._frames[rel_path]
        try:
            cands = self.images.candidates(Element(rel_path, (0.0, 0.0)))
            img = read_image(cands[0])
        except (DataFormatError, ValueError) as e:
            log.warning("no camera frame for %s: %s", rel_path, e)
            img = None
        return self._remember(self._frames, rel_path, img)

    def cloud(self, rel_path: str) -> np.ndarray | None:
        """The (P, 3) submap, or None when it cannot be read."""
        if rel_path in self._clouds:
            return self._clouds[rel_path]
        try:
            pts = read_cloud_bin(self.cloud_root / rel_path, self.num_points)
        except DataFormatError as e:
            log.warning("no submap for %s: %s", rel_path, e)
            pts = None
        return self._remember(self._clouds, rel_path, pts)

    def camera(self, rel_path: str, height: int, width: int) -> np.ndarray | None:
        """(height, width, 3) uint8 camera frame of a submap, or None (no camera, or unreadable)."""
        img = self.frame(rel_path)
        return None if img is None else fit_image(img, height, width)

    def bev(self, rel_path: str, size: int) -> np.ndarray | None:
        """(size, size, 3) uint8 bird's-eye view of a submap, or None when it cannot be read."""
        pts = self.cloud(rel_path)
        return None if pts is None else bird_eye_view(pts, size)

    def sprite_cell(self, rel_path: str, size: int) -> np.ndarray:
        """(size, size, 3) uint8 picture for the projector: the camera frame if there is one, else the
        bird's-eye view (a dark square when neither can be read)."""
        pic = self.camera(rel_path, size, size)
        if pic is None:
            pic = self.bev(rel_path, size)
        if pic is None:
            pic = np.empty((size, size, 3), dtype=np.uint8)
            pic[:] = BACKGROUND
        return pic
