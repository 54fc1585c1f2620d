"""Pre-flight: before the first batch, a fast check over every file training (and its validation
and test loops) will read, so a missing or broken file stops the run at start with the full list
instead of killing it mid-epoch.

Per file, without decoding it: a submap ``.bin`` exists and holds exactly ``num_points x 3`` float64
(``num_points * 24`` bytes; a whole number of points when ``num_points`` is None); an image exists and
its header is readable and says 8-bit RGB (PNG headers are parsed directly, other formats by PIL
without decoding the pixels); every submap has an entry in the lidar->image index.

The data module calls :func:`preflight_datamodule` once in ``setup``. Bad files raise
:class:`PreflightError` listing them, unless ``data.loader.skip_bad=true``: then they are logged and
the loaders skip the elements that fail.
"""

from __future__ import annotations

import logging
import os
import struct
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable

from PIL import Image

from minklocpp.data.formats import DataFormatError

log = logging.getLogger(__name__)

_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_LISTED = 30  # bad files named in the error message (all of them go to the log)


class PreflightError(DataFormatError):
    """Files that training would read are missing or malformed; ``bad`` lists (path, reason)."""

    def __init__(self, message: str, bad: list[tuple[str, str]]) -> None:
        super().__init__(message)
        self.bad = bad


@dataclass
class PreflightResult:
    """What was checked and what was found bad (path, reason), in a stable order."""

    clouds: int = 0
    images: int = 0
    bad: list[tuple[str, str]] = field(default_factory=list)

    def message(self, hint: bool = True) -> str:
        lines = [
            f"pre-flight: {len(self.bad)} of the {self.clouds + self.images} files training reads "
            f"({self.clouds} submaps, {self.images} images) are missing or malformed:"
        ]
        lines += [f"  {p}: {why}" for p, why in self.bad[:_LISTED]]
        if len(self.bad) > _LISTED:
            lines.append(f"  ... and {len(self.bad) - _LISTED} more (all listed in the log)")
        if hint:
            lines.append(
                "Fix or remove them (python src/validate.py checks a dataset in full), or set "
                "data.loader.skip_bad=true to skip them"
            )
        return "\n".join(lines)


def check_cloud_file(path: str, num_points: int | None) -> str | None:
    """Why the submap ``path`` cannot be read as training reads it, or None if it can."""
    try:
        size = os.stat(path).st_size
    except FileNotFoundError:
        return "submap file missing"
    except OSError as e:
        return f"cannot stat ({e.strerror or e})"
    if num_points is not None and size != num_points * 24:
        return f"{size} bytes, expected {num_points * 24} ({num_points} points x 3 float64)"
    if size == 0 or size % 24:
        return f"{size} bytes is not a non-empty whole number of float64 (x, y, z) points"
    return None


def check_image_file(path: str) -> str | None:
    """Why the image ``path`` cannot be read as an 8-bit RGB image, or None if its header says it can."""
    try:
        with open(path, "rb") as f:
            head = f.read(33)
    except FileNotFoundError:
        return "image file missing"
    except OSError as e:
        return f"cannot open ({e.strerror or e})"
    if head.startswith(_PNG_SIGNATURE):
        if len(head) < 33 or head[12:16] != b"IHDR":
            return "truncated PNG header"
        width, height, depth, colour = struct.unpack(">IIBB", head[16:26])
        if width == 0 or height == 0:
            return "PNG of size 0"
        if depth != 8 or colour != 2:
            kind = {0: "grayscale", 3: "palette", 4: "grayscale with alpha", 6: "RGBA"}.get(
                colour, f"colour type {colour}"
            )
            return f"PNG is {kind}, {depth}-bit; expected 8-bit RGB"
        return None
    try:
        with Image.open(path) as im:  # reads the header only
            if im.mode != "RGB":
                return f"image mode is {im.mode}, expected RGB"
    except (OSError, SyntaxError, ValueError) as e:
        return f"unreadable image ({e})"
    return None


def preflight(
    cloud_paths: Iterable[str],
    image_paths: Iterable[str],
    num_points: int | None,
    missing_index: Iterable[tuple[str, str]] = (),
    threads: int = 8,
) -> PreflightResult:
    """Check each distinct file once (in threads: the work is file-system latency)."""
    clouds = sorted(set(map(str, cloud_paths)))
    images = sorted(set(map(str, image_paths)))
    result = PreflightResult(len(clouds), len(images), list(missing_index))
    with ThreadPoolExecutor(max_workers=max(1, threads)) as pool:
        why_clouds = list(pool.map(lambda p: check_cloud_file(p, num_points), clouds, chunksize=256))
        why_images = list(pool.map(check_image_file, images, chunksize=256))
    result.bad += [(p, w) for p, w in zip(clouds, why_clouds) if w] + [(p, w) for p, w in zip(images, why_images) if w]
    return result


def files_to_read(dm: Any, stage: str | None = None) -> tuple[list[str], list[str], list[tuple[str, str]]]:
    """(submaps, images, elements without an index entry) that the loaders of the data module ``dm``
    read: the training and validation tuples (``stage`` None or ``fit``) and every evaluation set.

    A tuple element may draw any of its ``train_image_choices`` closest images, an evaluation element
    reads its closest one.
    """
    root = Path(dm.files.cloud_root)
    elements: list[tuple[str, int]] = []  # (rel_path, images it may read)
    if stage in (None, "fit"):
        for tuples in (dm.train_tuples, dm.val_tuples):
            elements += [(t.rel_scan_filepath, max(int(dm.train_image_choices), 1)) for t in (tuples or {}).values()]
    for layout in dm.layouts.values():
        elements += [(p, 1) for p in layout.rel_path]
    clouds = [str(root / rel) for rel, _ in elements] if dm.use_cloud else []
    images: list[str] = []
    no_index: list[tuple[str, str]] = []
    lookup = dm._images if dm.use_image else None
    if lookup is not None:
        from minklocpp.data.datasets import Element

        choices: dict[str, int] = {}
        for rel, k in elements:
            choices[rel] = max(choices.get(rel, 0), k)
        for rel, k in choices.items():
            try:
                window = getattr(dm, "train_image_window_s", None) if k > 1 else None
                cands = lookup.candidates(Element(rel, (0.0, 0.0)), window)
            except DataFormatError:
                no_index.append((str(root / rel), "no images for this submap in the lidar->image index"))
                continue
            images += [str(p) for p in cands[:k]]
    return clouds, images, no_index


def preflight_datamodule(dm: Any, stage: str | None = None) -> PreflightResult:
    """The pre-flight of a set-up :class:`PlaceRecognitionDataModule`: raise :class:`PreflightError`
    listing every bad file, or (``dm.skip_bad``) log them and go on."""
    clouds, images, no_index = files_to_read(dm, stage)
    result = preflight(clouds, images, dm.num_points, no_index)
    if result.bad:
        if dm.skip_bad:
            log.warning(
                "%s\ndata.loader.skip_bad=true: the elements that fail are skipped and counted",
                result.message(hint=False),
            )
        else:
            for p, why in result.bad[_LISTED:]:
                log.error("pre-flight: %s: %s", p, why)
            raise PreflightError(result.message(), result.bad)
    else:
        log.info("pre-flight: %d submaps and %d images checked", result.clouds, result.images)
    return result
