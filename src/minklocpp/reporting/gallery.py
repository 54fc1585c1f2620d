"""Retrieval galleries: one picture per query with its camera frame and a bird's-eye view of its submap, then
its top-5 per head (fused, cloud, image), each framed green (a true neighbour) or red (a false match), with
the descriptor distance, the distance on the ground and the run it came from.

Drawn with PIL on a fixed grid (:class:`GalleryGeometry`), so every tile's box is known in pixels; the
TensorBoard callback (:mod:`minklocpp.training.views`) logs the pictures and ``report.py --gallery`` writes
them as PNG files, both from :mod:`minklocpp.reporting.retrievals` and the dataset's files.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from minklocpp.data.layout import EvalLayout
from minklocpp.io import atomic_write
from minklocpp.reporting.retrievals import Retrievals, gallery_queries, gallery_row, top1_wrong
from minklocpp.reporting.thumbnails import BACKGROUND, ElementThumbnails

TRUE = (30, 170, 60)
"""Frame colour of a retrieved true neighbour."""
FALSE = (225, 30, 30)
"""Frame colour of a false match."""
QUERY = (70, 110, 230)
"""Frame colour of the query."""
PAGE = (245, 245, 245)
INK = (20, 20, 20)
NO_DATA = (70, 70, 80)


@dataclass(frozen=True)
class GalleryGeometry:
    """Sizes in pixels. A tile is a ``border``-wide frame around the camera frame (if the dataset has
    images), the bird's-eye view below it and two caption lines."""

    tile_width: int = 112
    camera_height: int = 78
    bev: int = 78
    caption: int = 26
    border: int = 4
    gap: int = 6
    header: int = 22
    label: int = 66

    def tile_height(self, camera: bool) -> int:
        return 2 * self.border + (self.camera_height if camera else 0) + self.bev + self.caption

    def size(self, heads: int, k: int, camera: bool) -> tuple[int, int]:
        """(width, height) of a panel with ``heads`` rows of ``k`` retrieved tiles."""
        width = self.gap + self.tile_width + self.gap + self.label + k * (self.tile_width + self.gap)
        height = self.header + self.gap + heads * (self.tile_height(camera) + self.gap)
        return width, height


@dataclass
class GalleryPanel:
    """One query's picture and what is where in it.

    Attributes:
        image: (H, W, 3) uint8.
        query: its element id (layout row); database_run: the run its top-k come from.
        boxes: (head, rank) -> (x0, y0, x1, y1) pixel box of the retrieved tile (rank 0 = top-1), and
            ("query", 0) for the query's tile.
        correct: (head, rank) -> whether that retrieved element is a true neighbour.
    """

    image: np.ndarray
    query: int
    database_run: int
    boxes: dict[tuple[str, int], tuple[int, int, int, int]] = field(default_factory=dict)
    correct: dict[tuple[str, int], bool] = field(default_factory=dict)


def _font(size: int) -> ImageFont.ImageFont:
    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow without FreeType: the fixed bitmap font
        return ImageFont.load_default()


def _tile(
    canvas: Image.Image,
    draw: ImageDraw.ImageDraw,
    geo: GalleryGeometry,
    x: int,
    y: int,
    colour: tuple,
    thumbs: ElementThumbnails,
    rel_path: str | None,
    lines: Sequence[str],
    font: ImageFont.ImageFont,
) -> tuple[int, int, int, int]:
    camera = thumbs.has_camera
    w, h = geo.tile_width, geo.tile_height(camera)
    draw.rectangle((x, y, x + w - 1, y + h - 1), fill=colour)
    inner = w - 2 * geo.border
    cy = y + geo.border
    if camera:
        pic = thumbs.camera(rel_path, geo.camera_height, inner) if rel_path else None
        if pic is None:
            draw.rectangle((x + geo.border, cy, x + geo.border + inner - 1, cy + geo.camera_height - 1), fill=NO_DATA)
            draw.text((x + geo.border + 4, cy + 4), "no image", fill=PAGE, font=font)
        else:
            canvas.paste(Image.fromarray(pic), (x + geo.border, cy))
        cy += geo.camera_height
    draw.rectangle((x + geo.border, cy, x + geo.border + inner - 1, cy + geo.bev - 1), fill=BACKGROUND)
    bev = thumbs.bev(rel_path, geo.bev) if rel_path else None
    if bev is None:
        draw.text((x + geo.border + 4, cy + 4), "no submap", fill=PAGE, font=font)
    else:
        canvas.paste(Image.fromarray(bev), (x + geo.border + (inner - geo.bev) // 2, cy))
    cy += geo.bev
    draw.rectangle((x + geo.border, cy, x + geo.border + inner - 1, cy + geo.caption - 1), fill=PAGE)
    for i, line in enumerate(lines[:2]):
        draw.text((x + geo.border + 2, cy + 1 + 12 * i), line, fill=INK, font=font)
    return x, y, x + w - 1, y + h - 1


def render_query(
    layout: EvalLayout,
    retrievals: Mapping[str, Retrievals],
    query: int,
    thumbs: ElementThumbnails,
    title: str = "",
    geometry: GalleryGeometry | None = None,
) -> GalleryPanel:
    """The picture of one query: its tile on the left, then one row per head of its top-k from the database
    run :func:`~minklocpp.reporting.retrievals.gallery_row` picks (the same run for every head)."""
    geo = geometry or GalleryGeometry()
    heads = list(retrievals)
    if not heads:
        raise ValueError("no head to draw (retrievals is empty)")
    first = retrievals[heads[0]]
    k = first.neighbours.shape[1]
    database_run = int(first.database_run[gallery_row(layout, first, query)])
    width, height = geo.size(len(heads), k, thumbs.has_camera)
    canvas = Image.new("RGB", (width, height), PAGE)
    draw = ImageDraw.Draw(canvas)
    font, bold = _font(11), _font(13)
    own = int(layout.run[query])
    head_text = f"{title}  " if title else ""
    draw.text(
        (geo.gap, 4),
        f"{head_text}query {layout.rel_path[query]} (run {own}) -> database of run {database_run}",
        fill=INK,
        font=bold,
    )
    panel = GalleryPanel(np.zeros(0), int(query), database_run)
    top = geo.header + geo.gap
    panel.boxes[("query", 0)] = _tile(
        canvas,
        draw,
        geo,
        geo.gap,
        top,
        QUERY,
        thumbs,
        layout.rel_path[query],
        [f"query, run {own}", f"#{int(layout.local_index[query])}"],
        font,
    )
    x0 = geo.gap + geo.tile_width + geo.gap
    for i, head in enumerate(heads):
        r = retrievals[head]
        rows = r.rows_of(query)
        row = int(rows[r.database_run[rows] == database_run][0])
        y = top + i * (geo.tile_height(thumbs.has_camera) + geo.gap)
        ok = bool(r.top1[row])
        draw.text((x0, y + 4), head, fill=INK, font=bold)
        draw.text((x0, y + 22), "top-1: true" if ok else "top-1: false", fill=TRUE if ok else FALSE, font=font)
        for j in range(k):
            e = int(r.neighbours[row, j])
            x = x0 + geo.label + j * (geo.tile_width + geo.gap)
            if e < 0:  # a database smaller than k
                continue
            hit = bool(r.correct[row, j])
            metres = float(np.linalg.norm(layout.position[e] - layout.position[query]))
            lines = [f"#{j + 1}  d {r.distances[row, j]:.3f}", f"{metres:.0f} m, run {int(layout.run[e])}"]
            panel.boxes[(head, j)] = _tile(
                canvas, draw, geo, x, y, TRUE if hit else FALSE, thumbs, layout.rel_path[e], lines, font
            )
            panel.correct[(head, j)] = hit
    panel.image = np.asarray(canvas, dtype=np.uint8)
    return panel


def choose_queries(
    layout: EvalLayout, retrievals: Mapping[str, Retrievals], n: int, only_wrong: str | None = None
) -> np.ndarray:
    """``n`` queries by identity (:func:`~minklocpp.reporting.retrievals.gallery_queries`); with
    ``only_wrong=<head>``, among those whose gallery top-1 of that head is a false match."""
    if only_wrong is None:
        return gallery_queries(layout, next(iter(retrievals.values())), n)
    if only_wrong not in retrievals:
        raise ValueError(f"only_wrong={only_wrong}: no such head here (have {', '.join(retrievals)})")
    r = retrievals[only_wrong]
    everyone = gallery_queries(layout, r, len(r))
    return everyone[top1_wrong(layout, r, everyone)][: max(int(n), 0)]


def write_gallery(
    folder: Path,
    layout: EvalLayout,
    retrievals: Mapping[str, Retrievals],
    queries: Sequence[int],
    thumbs: ElementThumbnails,
    title: str = "",
) -> list[Path]:
    """``folder/q<NN>_run<r>_<local>.png`` per query (NN: its place in ``queries``); returns the paths."""
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for i, q in enumerate(queries):
        panel = render_query(layout, retrievals, int(q), thumbs, title)
        path = folder / f"q{i:02d}_run{int(layout.run[q])}_{int(layout.local_index[q])}.png"
        img = Image.fromarray(panel.image)
        atomic_write(path, lambda f, img=img: img.save(f, format="PNG"))
        written.append(path)
    return written
