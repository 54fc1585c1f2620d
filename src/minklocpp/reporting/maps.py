"""Failure maps: every query of an evaluation set at its position (from the protocol's layout), coloured by
how often its top-1 is a true neighbour over the database runs it is evaluated against (green: always, red:
never), and each false top-1 drawn as a red line to where the wrong match was taken; one panel per head.

Built from :mod:`minklocpp.reporting.retrievals` (descriptors and positions only: ``descriptors.npz`` of any
run); the TensorBoard callback logs it at test, ``report.py --map`` writes it as PNG.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from minklocpp.data.layout import EvalLayout
from minklocpp.io import atomic_write
from minklocpp.reporting.retrievals import Retrievals, macro_ar1

if TYPE_CHECKING:
    from matplotlib.figure import Figure

PANEL_PX = (520, 560)
"""(width, height) in pixels of one head's panel (figures are drawn at 100 dpi, never cropped)."""
WRONG_LINE = "#e11e1e"
"""Colour of the line from a query to its false top-1."""
QUERIES_GID, WRONG_GID, DATABASE_GID = "queries", "wrong_matches", "database"


def query_success(retrievals: Retrievals) -> tuple[np.ndarray, np.ndarray]:
    """(queries (Q,) element ids, share (Q,) in [0, 1] of their evaluated pairs with a true top-1)."""
    queries, inverse = np.unique(retrievals.query, return_inverse=True)
    hits = np.bincount(inverse, weights=retrievals.top1.astype(np.float64), minlength=len(queries))
    return queries, hits / np.bincount(inverse, minlength=len(queries))


def failure_map(layout: EvalLayout, retrievals: Mapping[str, Retrievals], title: str = "") -> Figure:
    """One panel per head (x: easting, y: northing, metres): database elements grey, queries coloured by
    their top-1 success share, a red line from each query to each of its false top-1 matches."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection

    heads = list(retrievals)
    if not heads:
        raise ValueError("no head to draw (retrievals is empty)")
    w, h = PANEL_PX
    fig, axes = plt.subplots(
        1, len(heads), figsize=(w * len(heads) / 100, h / 100), dpi=100, squeeze=False, layout="constrained"
    )
    cmap = plt.get_cmap("RdYlGn")
    db = ~layout.is_query
    origin = layout.position.min(axis=0) if len(layout) else np.zeros(2)
    xy = (layout.position - origin)[:, ::-1]  # (N, 2) [easting, northing] from the south-west corner
    points = None
    for ax, head in zip(axes[0], heads):
        r = retrievals[head]
        ax.scatter(xy[db, 0], xy[db, 1], s=4, color="0.75", zorder=1, gid=DATABASE_GID, label="database")
        wrong = ~r.top1
        segs = np.stack([xy[r.query[wrong]], xy[r.neighbours[wrong, 0]]], axis=1)  # (W, 2, 2) query -> match
        ax.add_collection(
            LineCollection(
                segs,
                colors=WRONG_LINE,
                linewidths=0.8,
                alpha=0.6,
                zorder=2,
                gid=WRONG_GID,
                label="false top-1 -> where it was taken",
            )
        )
        queries, share = query_success(r)
        points = ax.scatter(
            xy[queries, 0],
            xy[queries, 1],
            c=share,
            cmap=cmap,
            vmin=0.0,
            vmax=1.0,
            s=10,
            edgecolors="none",
            zorder=3,
            gid=QUERIES_GID,
        )
        ax.set_title(f"{head}: AR@1 {macro_ar1(layout, r):.1f}; {int(wrong.sum())} of {len(r)} top-1 false", fontsize=9)
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel("easting [m]")
        ax.set_ylabel("northing [m]")
        ax.grid(alpha=0.25)
        ax.legend(fontsize=7, loc="upper right")
    if title:
        fig.suptitle(title, fontsize=10)
    if points is not None:
        fig.colorbar(points, ax=list(axes[0]), shrink=0.7, pad=0.01, label="share of database runs with a true top-1")
    return fig


def figure_rgb(fig: Figure) -> np.ndarray:
    """(H, W, 3) uint8 pixels of a figure as PNG files and TensorBoard get them (no cropping)."""
    fig.canvas.draw()
    return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()


def write_map(path: Path, layout: EvalLayout, retrievals: Mapping[str, Retrievals], title: str = "") -> Path:
    """Draw :func:`failure_map` into the PNG file ``path``."""
    import matplotlib.pyplot as plt

    fig = failure_map(layout, retrievals, title)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, lambda f: fig.savefig(f, format="png", dpi=100))
    plt.close(fig)
    return path
