"""A tiny dataset in the PointNetVLAD layout, written by hand (no generator), and repository paths."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from minklocpp.data.formats import Locations, write_cloud_bin, write_image, write_locations_csv

REPO = Path(__file__).resolve().parents[1]
CONF = REPO / "conf"
N0, E0 = 5735000.0, 620000.0
# squares on the tiny route (northing N0 .. N0 + 230 m): the validation one is wider than 50 m, so
# its tuples have negatives
TEST_REGIONS = [[N0 + 185.0, E0, 30.0]]
VAL_REGIONS = [[N0 + 70.0, E0, 40.0]]


def write_tiny_pnv(
    root: Path,
    runs: int = 3,
    places: int = 24,
    spacing: float = 10.0,
    num_points: int = 64,
    seed: int = 0,
    image_hw: tuple[int, int] = (24, 32),
    images_per_submap: int = 3,
) -> dict:
    """A minimal benchmark in the exact PointNetVLAD layout.

    Each run drives the same straight route (northing grows ``spacing`` m per training submap);
    evaluation submaps are every 2 * spacing m. Clouds are random points in [-1, 1] that depend on the
    place (so places are distinguishable); images likewise. Returns the layout facts the tests check.
    """
    rng = np.random.default_rng(seed)
    base_n, base_e = 5735000.0, 620000.0
    place_clouds = rng.uniform(-1, 1, size=(places, num_points, 3))
    place_colours = rng.integers(0, 256, size=(places, 3))
    info = {"runs": [], "root": root, "image_root": root / "images"}
    for r in range(runs):
        run = f"2014-0{r + 1}-1{r}-10-00-00"
        info["runs"].append(run)
        t0 = 1_400_000_000_000_000 + r * 10_000_000_000
        layouts = (
            ("pointcloud_20m_10overlap", "pointcloud_locations_20m_10overlap.csv", 1),
            ("pointcloud_20m", "pointcloud_locations_20m.csv", 2),
        )
        for folder, csv, step in layouts:
            idx = np.arange(0, places, step)
            ts = t0 + idx * 1_000_000 + (0 if step == 1 else 500_000)
            north = base_n + idx * spacing + rng.normal(0, 0.5, idx.size)
            east = base_e + rng.normal(0, 0.5, idx.size)
            write_locations_csv(root / "oxford" / run / csv, Locations(ts.astype(np.int64), north, east))
            for i, t in zip(idx, ts):
                pts = np.clip(place_clouds[i] + rng.normal(0, 0.01, (num_points, 3)), -1, 1)
                write_cloud_bin(root / "oxford" / run / folder / f"{int(t)}.bin", pts)
        # images every 1/images_per_submap s along the run
        for j in range(places * images_per_submap):
            place = min(j // images_per_submap, places - 1)
            t = t0 + j * (1_000_000 // images_per_submap) + 7
            img = np.clip(place_colours[place] + rng.normal(0, 10, (*image_hw, 3)), 0, 255).astype(np.uint8)
            write_image(info["image_root"] / run / f"{t}.png", img)
    info["num_points"] = num_points
    info["places"] = places
    info["spacing"] = spacing
    return info


def augmented_datamodule(benchmark, **loader):  # noqa: ANN001, ANN201
    """A set-up data module over ``benchmark`` with every augmentation of the authors' recipe on (point subset,
    jitter, removal, translation, block removal, batch rotation and flip, colour jitter, random erasing) and tiny
    sizes; ``loader`` overrides its arguments (``cache_mb``, ``num_workers``)."""
    from minklocpp.data.datamodule import PlaceRecognitionDataModule
    from minklocpp.data.transforms import (
        ComposeCloud,
        ImageTransform,
        JitterPoints,
        RandomFlip,
        RandomRotationZ,
        RandomTranslation,
        RemoveRandomBlock,
        RemoveRandomPoints,
    )

    cloud = ComposeCloud(
        {
            "jitter": JitterPoints(0.001, 0.002),
            "remove_points": RemoveRandomPoints(0.0, 0.1),
            "translate": RandomTranslation(0.01),
            "remove_block": RemoveRandomBlock(p=0.4),
        }
    )
    batch = ComposeCloud({"rotate": RandomRotationZ(5.0), "flip": RandomFlip(0.25, 0.25)})
    args = dict(
        num_points=64,
        max_points=48,
        quantization_step=0.05,
        batch_size=8,
        val_batch_size=8,
        eval_batch_size=8,
        cloud_augment=cloud,
        batch_augment=batch,
        val_batch_augment=batch,
        train_image_transform=ImageTransform(size=(12, 16), color_jitter=[0.2, 0.2, 0.2, 0.1], erasing_p=0.5),
        eval_image_transform=ImageTransform(size=(12, 16)),
        train_image_window_s=1.0,
        cache_mb=64,
    )
    dm = PlaceRecognitionDataModule(benchmark, **{**args, **loader})
    dm.prepare_data()
    dm.setup()
    return dm
