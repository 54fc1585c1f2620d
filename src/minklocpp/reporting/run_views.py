"""The retrieval gallery and the failure map of a finished run, from its ``descriptors.npz`` and ``results.json``
(any run that was tested, old ones too) and, for the gallery's pictures, the images and submaps of its dataset:
``report.py <run> --gallery [--only-wrong] [--n 20] --map``."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from minklocpp.data.layout import DEFAULT_RADIUS, EvalLayout
from minklocpp.heads import HEADS
from minklocpp.reporting.gallery import choose_queries, write_gallery
from minklocpp.reporting.maps import write_map
from minklocpp.reporting.retrievals import compute_retrievals, load_run_descriptors
from minklocpp.reporting.runs import Run
from minklocpp.reporting.thumbnails import ElementThumbnails


@dataclass
class RunDataset:
    """What the pictures need of a run's dataset: its element pictures and its evaluation sets."""

    thumbnails: ElementThumbnails
    layouts: Mapping[str, EvalLayout]


def run_slug(run: Run) -> str:
    """A folder name for the run: its directory name, with its sweep's for a multirun job (``<sweep>_<job>``)."""
    name = run.path.name
    return f"{run.path.parent.name}_{name}" if name.isdigit() else name


def eval_radius(run: Run) -> float:
    """The true-neighbour radius of the run's benchmark (``eval_radius`` anywhere under ``data``), else 25 m."""

    def find(node: object) -> float | None:
        try:
            items = list(node.items()) if hasattr(node, "items") else []
        except Exception:  # noqa: BLE001 - an interpolation that resolves only inside the run's command
            return None
        for k, v in items:
            if k == "eval_radius" and isinstance(v, (int, float)) and not isinstance(v, bool):
                return float(v)
            got = find(v)
            if got is not None:
                return got
        return None

    found = find(run.config.get("data"))
    return DEFAULT_RADIUS if found is None else found


def write_run_views(
    run: Run,
    folder: Path,
    *,
    gallery: bool = False,
    failure_map: bool = False,
    n: int = 8,
    only_wrong: bool = False,
    dataset: RunDataset | None = None,
) -> list[Path]:
    """``<folder>/<slug>/gallery/qNN_run<r>_<i>.png`` (``n`` queries chosen by identity; ``only_wrong``: among
    those whose top-1 of the run's primary descriptor is false) and ``<folder>/<slug>/map.png``.

    Raises:
        FileNotFoundError: the run has no descriptors.npz; ValueError: a gallery without ``dataset``.
    """
    if gallery and dataset is None:
        raise ValueError(f"{run.path}: the gallery needs the images and submaps of the run's dataset")
    rd = load_run_descriptors(run.path, eval_radius(run), dataset.layouts if dataset else None)
    retr = {h: compute_retrievals(rd.layout, rd.descriptors[h]) for h in HEADS if h in rd.descriptors}
    out = folder / run_slug(run)
    written: list[Path] = []
    label = f"{run_slug(run)} ({run.results.get('dataset') or 'dataset'})"
    if gallery:
        primary = run.results.get("primary") if run.results.get("primary") in retr else next(iter(retr))
        queries = choose_queries(rd.layout, retr, n, primary if only_wrong else None)
        written += write_gallery(out / "gallery", rd.layout, retr, queries, dataset.thumbnails, label)
    if failure_map:
        written.append(write_map(out / "map.png", rd.layout, retr, f"{label}: top-1 per query"))
    return written
