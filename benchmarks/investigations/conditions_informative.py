"""Are the synthetic town's conditions informative? Night images and rain on the LiDAR, measured (issue 32).

    python benchmarks/investigations/conditions_informative.py [--frames 60]

Three measurements on the standard town (the default generator config; only its plan and a few renders and
scans, no dataset on disk is needed):

1. Light by image band: mean luminance of the bottom rows (the road 3-6 m ahead: the near field) and of the
   rows at the horizon (the far field), per condition, over frames of the overcast traversal in the test squares.
2. Appearance alone: the same frames rendered under each condition at the same pose, retrieved against the
   overcast renders with the training-free image descriptors (HOG, tiny image): Recall@1 with a match within
   5 m of the query counted correct. Geometry is identical, so only the light and weather can make it fail.
3. Rain on the LiDAR: returns lost and spurious near returns (within 4 m of the scanner's path) among the
   non-ground returns of evaluation submaps of the rain traversal, dry against wet (same scene and noise draws).

It also prints, from the committed runs (``docs/results``), each model's Recall@1 (25 m) of every traversal
against the overcast database, when those folders are there.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from minklocpp.baselines import HOG, TinyImage
from minklocpp.data.benchmark.pnv import in_regions
from minklocpp.data.synthetic import SyntheticTownGenerator

REPO = Path(__file__).resolve().parents[2]
CONDITIONS = ("overcast", "day", "dusk", "dawn", "night", "night_headlights", "rain", "night_rain", "snow")


def frames_in_test_squares(gen: SyntheticTownGenerator, run: int, count: int) -> np.ndarray:
    """Indices of ``count`` camera frames of traversal ``run`` spread over the test squares."""
    plan = gen.plan()[run]
    xy, _ = plan.trajectory.pose(plan.image_s)
    ne = np.stack([xy[:, 1] + gen.town.origin_northing, xy[:, 0] + gen.town.origin_easting], axis=1)
    inside = np.flatnonzero(in_regions(ne, gen.regions()["test_regions"]))
    return inside[np.linspace(0, inside.size - 1, count).astype(int)]


def light_bands(images: np.ndarray, horizon: float) -> tuple[float, float]:
    """(near, far) mean luminance in [0, 1]: the bottom quarter of the rows, and the 12 rows above the horizon."""
    lum = images.astype(np.float64).mean(axis=-1) / 255.0
    h = lum.shape[1]
    hz = int(horizon * h)
    return float(lum[:, 3 * h // 4 :].mean()), float(lum[:, hz - 12 : hz].mean())


def recall_at_1(db: np.ndarray, queries: np.ndarray, positions: np.ndarray, radius: float = 5.0) -> float:
    """% of queries whose nearest database descriptor (L2) was taken within ``radius`` m of the query."""
    d = ((queries[:, None, :] - db[None]) ** 2).sum(-1)
    best = d.argmin(axis=1)
    return 100.0 * float((np.linalg.norm(positions[best] - positions, axis=1) <= radius).mean())


def rain_on_lidar(gen: SyntheticTownGenerator, run: int, condition: str, count: int = 5) -> dict:
    """Lost and spurious non-ground returns of ``count`` evaluation submaps of ``run`` under ``condition``."""
    plan = gen.plan()[run]
    h = gen.lidar.sensor_height_m
    lost, spurious = [], []
    for s in plan.eval_s[:: max(1, plan.eval_s.size // count)][:count]:
        dry, wet = gen.raw_submap(run, s, "overcast"), gen.raw_submap(run, s, condition)
        ng_dry, ng_wet = dry[:, 2] > gen.ground_height_m, wet[:, 2] > gen.ground_height_m
        near = (np.hypot(wet[:, 1], wet[:, 2] - h) < 4.0) & ng_wet
        near_dry = (np.hypot(dry[:, 1], dry[:, 2] - h) < 4.0) & ng_dry
        spurious.append((near.sum() - near_dry.sum()) / ng_wet.sum())
        lost.append(1.0 - (ng_wet.sum() - near.sum()) / (ng_dry.sum() - near_dry.sum()))
    return {"lost": 100.0 * float(np.mean(lost)), "spurious": 100.0 * float(np.mean(spurious))}


def committed_recall() -> list[str]:
    """Per committed run of the standard town: Recall@1 (25 m) of each traversal against the overcast one."""
    lines = []
    for folder in ("docs/results/modality", "docs/results/baselines"):
        for res in sorted((REPO / folder).glob("*/results.json")):
            doc = json.loads(res.read_text())
            if doc.get("dataset") != "synthetic":
                continue
            head = doc.get("primary", "fused")
            pair = (doc.get(head) or {}).get("pair_ar1")
            if not pair or len(pair) < 5:
                continue
            row = ", ".join(
                f"{n} {v:.0f}" for n, v in zip(("day", "overcast", "night", "rain", "snow"), pair[1]) if v is not None
            )
            name = (doc.get("baseline") or {}).get("name") or head
            lines.append(f"  {res.parent.name:<32} {name:<12} {row}")
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=60)
    args = ap.parse_args()
    gen = SyntheticTownGenerator(workers=0)
    run = 1  # the overcast traversal of the standard town
    frames = frames_in_test_squares(gen, run, args.frames)
    plan = gen.plan()[run]
    xy, _ = plan.trajectory.pose(plan.image_s[frames])
    renders = {c: np.stack([gen.render_image(run, int(k), c) for k in frames]) for c in CONDITIONS}
    descriptors = {
        name: {c: np.stack([d.describe(im) for im in renders[c]]) for c in CONDITIONS}
        for name, d in (("HOG", HOG(cell=4, bins=9)), ("tiny image", TinyImage(24, 32)))
    }
    print(f"{len(frames)} frames of the overcast traversal in the test squares, rendered under each condition")
    print(f"{'condition':<18}{'near lum':>9}{'far lum':>9}{'HOG R@1':>9}{'tiny R@1':>10}")
    for c in CONDITIONS:
        near, far = light_bands(renders[c], gen.camera.horizon)
        r_hog = recall_at_1(descriptors["HOG"]["overcast"], descriptors["HOG"][c], xy)
        r_tiny = recall_at_1(descriptors["tiny image"]["overcast"], descriptors["tiny image"][c], xy)
        print(f"{c:<18}{near:9.3f}{far:9.3f}{r_hog:9.1f}{r_tiny:10.1f}")
    print("\nLiDAR, non-ground returns of 5 evaluation submaps of the rain traversal against overcast (%):")
    for c in ("rain", "night_rain", "snow"):
        r = rain_on_lidar(gen, 3, c)
        print(f"  {c:<12} lost {r['lost']:5.1f}   spurious near returns {r['spurious']:5.1f}")
    lines = committed_recall()
    if lines:
        print("\nCommitted runs of the standard town: Recall@1 (25 m) of each traversal against the overcast database:")
        print("\n".join(lines))


if __name__ == "__main__":
    main()
