"""What an element is fed: point subsets keyed by the submap's identity; training images drawn
within a time window of the submap."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from minklocpp.data.datasets import Element, ImageLookup, PlaceDataset, element_key


def _cloud_files(root: Path, n: int = 6, points: int = 64) -> list[Element]:
    rng = np.random.default_rng(0)
    out = []
    for i in range(n):
        rel = f"oxford/run{i % 2}/pointcloud_20m/{1_000_000 + i}.bin"
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        rng.uniform(-1, 1, (points, 3)).astype(np.float64).tofile(root / rel)
        out.append(Element(rel, (float(i), 0.0)))
    return out


def test_point_subset_depends_on_the_submap_only(tmp_path):
    elements = _cloud_files(tmp_path)

    def clouds(els):
        ds = PlaceDataset(els, str(tmp_path), None, use_image=False, num_points=64, max_points=16, seed=3)
        return {els[i].rel_path: ds[i]["cloud"] for i in range(len(els))}

    full = clouds(elements)
    for other in (elements[::-1], elements[2:4], [elements[5]]):  # another order, a subset, alone
        for rel, pts in clouds(other).items():
            np.testing.assert_array_equal(pts, full[rel])
    # and the subset really is a subset (16 of the 64 points), different between submaps
    assert all(c.shape == (16, 3) for c in full.values())
    assert element_key(elements[0].rel_path) != element_key(elements[1].rel_path)
    assert element_key("a/b/c.bin") == element_key("a\\b\\c.bin")


def test_training_images_within_the_time_window():
    ts = 10_000_000
    # closest first: 0.1 s, 0.3 s, 0.5 s, 0.9 s, 2.0 s away
    index = {ts: [ts + 100_000, ts - 300_000, ts + 500_000, ts - 900_000, ts + 2_000_000]}
    lookup = ImageLookup("/img", "{run}/{timestamp}.png", index)
    e = Element(f"oxford/r/pointcloud_20m/{ts}.bin", (0.0, 0.0))
    assert [p.stem for p in lookup.candidates(e, 0.6)] == [str(ts + 100_000), str(ts - 300_000), str(ts + 500_000)]
    assert len(lookup.candidates(e)) == 5
    # the closest image is kept whatever its distance
    far = ImageLookup("/img", "{run}/{timestamp}.png", {ts: [ts + 3_000_000, ts + 4_000_000]})
    assert [p.stem for p in far.candidates(e, 0.5)] == [str(ts + 3_000_000)]


def test_window_must_be_non_negative(tiny_benchmark):
    from minklocpp.data.datamodule import PlaceRecognitionDataModule

    # the constructor names its argument; the task prefixes the config key (tests/test_config_checks.py)
    with pytest.raises(ValueError, match="^train_image_window_s must be >= 0"):
        PlaceRecognitionDataModule(tiny_benchmark, train_image_window_s=-1.0)
