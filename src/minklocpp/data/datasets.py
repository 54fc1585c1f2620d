"""Datasets of (LiDAR submap, camera image) elements and the collate function that builds a :class:`Batch`."""

from __future__ import annotations

import logging
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
import torch
from torch.utils.data import Dataset

from minklocpp.data.batch import Batch
from minklocpp.data.formats import (
    DataFormatError,
    check_submap,
    read_cloud_bin,
    read_image,
)
from minklocpp.data.preprocess import row_keys
from minklocpp.data.transforms import ComposeCloud, ImageTransform
from minklocpp.data.tuples import TrainingTuple

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Element:
    """One dataset element: a submap file and where it was taken."""

    rel_path: str
    position: tuple[float, float]

    @property
    def run(self) -> str:
        """The run folder: ``<location>/<run>/<folder>/<timestamp>.bin``."""
        return Path(self.rel_path).parent.parent.name

    @property
    def timestamp(self) -> int:
        return int(Path(self.rel_path).stem)


class ImageLookup:
    """Image files of a LiDAR element, via the lidar->image index (closest in time first).

    Args:
        image_root: base folder.
        pattern: path pattern relative to ``image_root`` with fields ``run``, ``timestamp``.
        index: lidar timestamp -> image timestamps ordered by |dt|.
    """

    def __init__(self, image_root: str, pattern: str, index: dict[int, list[int]]) -> None:
        self.image_root = Path(image_root)
        self.pattern = pattern
        self.index = index

    def candidates(self, element: Element, window_s: float | None = None, limit: int | None = None) -> list[Path]:
        """Image files of ``element``, closest in time first; with ``window_s``, only those taken within
        ± ``window_s`` seconds of the submap's timestamp (the closest always, whatever its distance); with
        ``limit``, the first ``limit`` of them (paths are built for those alone: a third of the time of loading
        a cached evaluation element went into the 20 paths of which it uses one).
        Timestamps are in microseconds (Oxford, the synthetic benchmark)."""
        stamp = element.timestamp
        ts = self.index.get(stamp)
        if not ts:
            raise DataFormatError(f"lidar2image index: no images for lidar timestamp {stamp} ({element.rel_path})")
        if window_s is not None:
            ts = [ts[0]] + [t for t in ts[1:] if abs(int(t) - stamp) <= window_s * 1e6]
        if limit is not None:
            ts = ts[: max(int(limit), 1)]
        run = element.run
        return [self.image_root / self.pattern.format(run=run, timestamp=t) for t in ts]


def element_key(rel_path: str) -> int:
    """A stable 32-bit key of a submap (its relative path): every random choice made for an element at
    evaluation (its point subset) depends on the submap alone, not on its set, position or batch."""
    return zlib.crc32(rel_path.replace("\\", "/").encode("utf-8"))


def _rng(*key: int) -> np.random.Generator:
    return np.random.default_rng([int(k) & 0xFFFFFFFF for k in key])


def corruption_rng(seed: int, key: int) -> np.random.Generator:
    """The stream a corruption of one evaluation element draws from (robustness evaluation): keyed by the
    seed and the element's :func:`element_key` alone, so ``eval.py`` and ``baseline.py`` degrade a query alike
    (the same random yaw, the same dropped points' draw)."""
    return _rng(seed, key, 0xC0AA)


class ElementCache:
    """What loading an element computes that does not change between epochs, kept in memory: the
    checked cloud of a submap file (before its random point subset and augmentation) and the decoded,
    resized uint8 image of an image file (before colour jitter, erasing and normalisation). Everything
    random is drawn after it, from the same generator as without the cache, so a cached element equals
    an uncached one exactly. Entries are added until ``max_mb`` are held, then no more (the data module
    keeps one cache across epochs; each DataLoader worker process fills its own copy).

    Args:
        max_mb: memory budget in MB (0 caches nothing).
    """

    def __init__(self, max_mb: float = 512.0) -> None:
        self.max_bytes = int(float(max_mb) * 2**20)
        self.bytes = 0
        self.clouds: dict[str, np.ndarray] = {}
        self.images: dict[tuple[str, tuple[int, int] | None], torch.Tensor] = {}
        self.hits = self.misses = 0

    def _room(self, nbytes: int) -> bool:
        if self.bytes + nbytes > self.max_bytes:
            return False
        self.bytes += nbytes
        return True

    def cloud(self, key: str, load) -> np.ndarray:  # noqa: ANN001 - a callable () -> (N, 3) array
        """The cloud stored under ``key``, else ``load()`` (stored read-only while the budget lasts)."""
        pts = self.clouds.get(key)
        if pts is not None:
            self.hits += 1
            return pts
        self.misses += 1
        pts = load()
        if self._room(pts.nbytes):
            pts.flags.writeable = False  # shared between epochs: transforms must copy, never write in place
            self.clouds[key] = pts
        return pts

    def image(self, key: tuple[str, tuple[int, int] | None], load) -> torch.Tensor:  # noqa: ANN001 - () -> uint8 tensor
        """The prepared image stored under ``key`` (path, size), else ``load()`` (stored while the budget lasts)."""
        x = self.images.get(key)
        if x is not None:
            self.hits += 1
            return x
        self.misses += 1
        x = load().contiguous()
        if self._room(x.numel() * x.element_size()):
            self.images[key] = x
        return x


class PlaceDataset(Dataset):
    """Loads element ``i``: its cloud (float32 (P, 3)) and/or image (float32 (3, H, W)).

    Args:
        elements: the elements, indexed by id.
        cloud_root: folder the ``rel_path`` entries are relative to.
        images: image lookup, or None when images are not used.
        use_cloud, use_image: which modalities to load.
        num_points: points per .bin file (4096 in PointNetVLAD); None accepts any count.
        max_points: keep a random subset of this many points (speed knob); None keeps all.
        cloud_transform: per-element cloud augmentation (training only), or None.
        image_transform: image transform (augmenting in training).
        image_choices: pick uniformly among this many closest images (training: the authors use
            all 20); 1 takes the closest (evaluation).
        image_window_s: and only among those taken within ± this many seconds of the submap (None:
            no limit). The authors' 20 frames at Oxford's 16 Hz span ± 0.6 s.
        train: True draws fresh randomness every epoch; False is the same every call.
        skip_bad: return None for an unreadable element (counted by the collate function)
            instead of raising the error naming its file.
        corruption, corrupt: degrade the raw data of the elements where ``corrupt`` (bool (N,)) is
            True (robustness evaluation); a modality it removes is flagged ``has_cloud`` / ``has_image`` False.
        cache: an :class:`ElementCache` kept across epochs (files are read and images resized once), or
            None. Not used while a corruption is set (it degrades the raw data).
    """

    def __init__(
        self,
        elements: Sequence[Element],
        cloud_root: str,
        images: ImageLookup | None,
        use_cloud: bool = True,
        use_image: bool = True,
        num_points: int | None = 4096,
        max_points: int | None = None,
        cloud_transform: ComposeCloud | None = None,
        image_transform: ImageTransform | None = None,
        image_choices: int = 1,
        image_window_s: float | None = None,
        train: bool = False,
        seed: int = 0,
        skip_bad: bool = False,
        corruption=None,  # noqa: ANN001 - a minklocpp.evaluation.corruptions.Corruption
        corrupt: np.ndarray | None = None,
        cache: ElementCache | None = None,
    ) -> None:
        if use_image and images is None:
            raise ValueError("use_image is set but the benchmark has no images (image_root)")
        if not (use_cloud or use_image):
            raise ValueError("at least one of use_cloud / use_image must be set")
        self.elements = list(elements)
        self.cloud_root = Path(cloud_root)
        self.images = images
        self.use_cloud, self.use_image = use_cloud, use_image
        self.num_points, self.max_points = num_points, max_points
        self.cloud_transform = cloud_transform
        self.image_transform = image_transform or ImageTransform()
        self.image_choices = max(int(image_choices), 1)
        self.image_window_s = None if image_window_s is None else float(image_window_s)
        self.train, self.seed, self.skip_bad = train, int(seed), skip_bad
        self.corruption = corruption
        self.corrupt = (
            np.ones(len(self.elements), dtype=bool) if corrupt is None and corruption is not None else corrupt
        )
        # per-element random streams are keyed by the submap's identity (its relative path), so a submap
        # gets the same point subset in every set, at every position, in every batch
        self.keys = np.asarray([element_key(e.rel_path) for e in self.elements], dtype=np.int64)
        self.epoch = 0
        self.cache = cache

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def __len__(self) -> int:
        return len(self.elements)

    def _cached(self) -> bool:
        return self.cache is not None and self.corruption is None

    def load_cloud(self, i: int, rng: np.random.Generator) -> np.ndarray:
        """(P, 3) float64 in [-1, 1]; raises DataFormatError naming the file."""
        rel = self.elements[i].rel_path
        path = self.cloud_root / rel

        def read() -> np.ndarray:
            return check_submap(read_cloud_bin(path, self.num_points), path)

        pts = self.cache.cloud(rel, read) if self._cached() else read()
        return keep_points(pts, self.max_points, rng)

    def image_path(self, i: int, rng: np.random.Generator) -> Path:
        """The image file of element ``i``: drawn among the closest (training) or the closest."""
        window = self.image_window_s if self.image_choices > 1 else None
        cands = self.images.candidates(self.elements[i], window, limit=self.image_choices)
        k = min(self.image_choices, len(cands))
        return cands[int(rng.integers(0, k))] if k > 1 else cands[0]

    def load_image(self, i: int, rng: np.random.Generator) -> np.ndarray:
        return read_image(self.image_path(i, rng))

    def __getitem__(self, i: int) -> dict | None:
        key = int(self.keys[i])
        rng = _rng(self.seed, self.epoch if self.train else 0, key, 0x5EED)
        try:
            sample: dict = {"id": i, "position": self.elements[i].position}
            pts = self.load_cloud(i, rng) if self.use_cloud else None
            if self.use_image and self._cached():
                path, tf = self.image_path(i, rng), self.image_transform
                img = self.cache.image((str(path), tf.size), lambda: tf.prepare(read_image(path)))
            else:
                img = self.load_image(i, rng) if self.use_image else None
            if self.corruption is not None and self.corrupt[i]:
                pts_c, img_c = self.corruption(pts, img, corruption_rng(self.seed, key))
                if self.use_cloud:
                    sample["has_cloud"] = pts_c is not None
                    pts = pts_c if pts_c is not None else np.zeros((0, 3))
                if self.use_image:
                    sample["has_image"] = img_c is not None
                    img = img_c if img_c is not None else np.zeros_like(img)
            if self.use_cloud:
                if self.train and self.cloud_transform is not None:
                    pts = self.cloud_transform(pts, rng)
                sample["cloud"] = pts.astype(np.float32)
            if self.use_image:
                rng_image = rng if self.train else None
                sample["image"] = (
                    self.image_transform.finish(img, rng_image)
                    if self._cached()
                    else self.image_transform(img, rng_image)
                )
            return sample
        except DataFormatError as e:
            if self.skip_bad:
                log.warning("skipping element %d: %s", i, e)
                return None
            raise


def keep_points(points: np.ndarray, max_points: int | None, rng: np.random.Generator) -> np.ndarray:
    """A random subset of ``max_points`` of the (N, 3) ``points`` in their original order (all if None or N <= max)."""
    if max_points is None or points.shape[0] <= max_points:
        return points
    return points[np.sort(rng.choice(points.shape[0], max_points, replace=False))]


def quantize(points: np.ndarray, step: float) -> np.ndarray:
    """Sparse quantisation as MinkowskiEngine's ``sparse_quantize``: floor(p / step), unique voxels.

    Returns:
        (V, 3) int32 unique voxel coordinates (sorted).
    """
    q = np.floor(points / step).astype(np.int64)
    keys = row_keys(q) if q.shape[0] else None
    if keys is None:
        return np.unique(q, axis=0).astype(np.int32)
    _, first = np.unique(keys, return_index=True)
    return q[first].astype(np.int32)


class Collate:
    """Samples -> :class:`Batch`: quantise clouds, stack images, build the pair masks.

    Args:
        quantization_step: voxel size in the [-1, 1] frame (0.01 gives ~200 voxels per axis).
        tuples: the training/validation tuples (for the positive / negative masks), or None.
        batch_transform: the per-batch cloud augmentation (one draw for the whole batch), or None.
        seed: base seed; ``epoch`` is set by the data module.
        quantizer: a callable (N, 3) points -> (V, 3) int32 cells used instead of the cube of
            ``quantization_step`` (:mod:`minklocpp.data.quantize`), or None.
    """

    def __init__(
        self,
        quantization_step: float = 0.01,
        tuples: dict[int, TrainingTuple] | None = None,
        batch_transform: ComposeCloud | None = None,
        seed: int = 0,
        quantizer=None,  # noqa: ANN001 - a minklocpp.data.quantize quantiser
    ) -> None:
        if not quantization_step > 0:
            raise ValueError(f"quantization_step must be > 0, got {quantization_step}")
        self.step = float(quantization_step)
        self.tuples = tuples
        self.batch_transform = batch_transform if batch_transform is not None and len(batch_transform) else None
        self.seed = int(seed)
        self.quantizer = quantizer
        self.epoch = 0

    def masks(self, ids: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        """(B, B) positives and negatives masks from the tuples."""
        pos = np.stack([np.isin(ids, self.tuples[int(i)].positives) for i in ids])
        non_neg = np.stack([np.isin(ids, self.tuples[int(i)].non_negatives) for i in ids])
        return torch.from_numpy(pos), torch.from_numpy(~non_neg)

    def __call__(self, samples: list[dict | None]) -> Batch:
        good = [s for s in samples if s is not None]
        skipped = len(samples) - len(good)
        if not good:
            raise DataFormatError(f"all {len(samples)} elements of a batch failed to load")
        ids = np.asarray([s["id"] for s in good], dtype=np.int64)
        coords = feats = images = None
        if "cloud" in good[0]:
            clouds = [s["cloud"] for s in good]
            if self.batch_transform is not None:
                rng = _rng(self.seed, self.epoch, *ids[:8].tolist(), 0xBA7C)
                stacked = self.batch_transform(np.concatenate(clouds), rng)
                clouds = np.split(stacked, np.cumsum([c.shape[0] for c in clouds])[:-1])
            vox = [self.quantizer(c) if self.quantizer is not None else quantize(c, self.step) for c in clouds]
            coords = torch.from_numpy(
                np.concatenate([np.c_[np.full((v.shape[0], 1), b, np.int32), v] for b, v in enumerate(vox)])
            )
            feats = torch.ones((coords.shape[0], 1), dtype=torch.float32)
        if "image" in good[0]:
            images = torch.stack([s["image"] for s in good])
        pos_mask = neg_mask = None
        if self.tuples is not None:
            pos_mask, neg_mask = self.masks(ids)
        return Batch(
            coords=coords,
            feats=feats,
            images=images,
            positions=torch.as_tensor(np.asarray([s["position"] for s in good], dtype=np.float64)),
            ids=torch.from_numpy(ids),
            positives_mask=pos_mask,
            negatives_mask=neg_mask,
            has_cloud=torch.tensor([bool(s.get("has_cloud", True)) for s in good]) if coords is not None else None,
            has_image=torch.tensor([bool(s.get("has_image", True)) for s in good]) if images is not None else None,
            num_skipped=skipped,
        )
