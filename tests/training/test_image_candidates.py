"""The image an element loads is the one the full candidate list gave: ``ImageLookup.candidates(limit=)`` builds
paths for the first candidates only, against an oracle that builds all of them (the code before the limit), for
every element of every loader, epoch after epoch, with the training draw among the closest in a time window."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from minklocpp.data.datamodule import PlaceRecognitionDataModule
from minklocpp.data.datasets import Element, ImageLookup, PlaceDataset, _rng, element_key
from minklocpp.data.transforms import ImageTransform


def _all_candidates(lookup: ImageLookup, element: Element, window_s: float | None) -> list[Path]:
    """Oracle: every image of the element by hand, closest first, filtered by the window."""
    stamp = int(Path(element.rel_path).stem)
    run = Path(element.rel_path).parent.parent.name
    ts = list(lookup.index[stamp])
    keep = [ts[0]] + [t for t in ts[1:] if window_s is None or abs(int(t) - stamp) <= window_s * 1e6]
    return [lookup.image_root / lookup.pattern.format(run=run, timestamp=t) for t in keep]


def _oracle_path(ds: PlaceDataset, i: int, epoch: int) -> Path:
    """The image element ``i`` loads in ``epoch``, drawn from the full candidate list with the dataset's own stream."""
    rng = _rng(ds.seed, epoch if ds.train else 0, element_key(ds.elements[i].rel_path), 0x5EED)
    if ds.use_cloud:
        ds.load_cloud(i, rng)  # the point subset draws from the stream first
    cands = _all_candidates(ds.images, ds.elements[i], ds.image_window_s if ds.image_choices > 1 else None)
    k = min(ds.image_choices, len(cands))
    return cands[int(rng.integers(0, k))] if k > 1 else cands[0]


@pytest.mark.parametrize("window_s", [None, 1.0])
def test_limited_candidates_are_the_first_of_all(tiny_benchmark, window_s):
    dm = PlaceRecognitionDataModule(tiny_benchmark, num_points=64, max_points=48, cache_mb=0)
    dm.prepare_data()
    dm.setup()
    lookup = dm._images
    elements = [Element(t.rel_scan_filepath, (0.0, 0.0)) for t in dm.train_tuples.values()]
    lengths = set()
    for e in elements:
        full = _all_candidates(lookup, e, window_s)
        lengths.add(len(full))
        assert lookup.candidates(e, window_s) == full
        for limit in (1, 2, 3, 20, 1000):
            assert lookup.candidates(e, window_s, limit=limit) == full[:limit]
    assert max(lengths) > 3  # the limits above cut some lists


@pytest.mark.parametrize("choices", [1, 3, 20])
def test_every_loader_loads_the_images_of_the_full_list(tiny_benchmark, choices):
    dm = PlaceRecognitionDataModule(
        tiny_benchmark,
        num_points=64,
        max_points=48,
        cache_mb=0,
        train_image_choices=choices,
        train_image_window_s=1.0,
        train_image_transform=ImageTransform(size=(12, 16)),
    )
    dm.prepare_data()
    dm.setup()
    drawn = set()
    for epoch in range(2):
        dm._epoch = lambda epoch=epoch: epoch
        datasets = [dm.train_dataloader().dataset, dm.val_tuple_dataloader().dataset, dm.eval_dataloader("val").dataset]
        for ds in datasets:
            for i in range(len(ds)):
                rng = _rng(ds.seed, epoch if ds.train else 0, element_key(ds.elements[i].rel_path), 0x5EED)
                if ds.use_cloud:
                    ds.load_cloud(i, rng)
                got = ds.image_path(i, rng)
                assert got == _oracle_path(ds, i, epoch)
                drawn.add((ds.train, i, got))
    train_paths = {p for train, _, p in drawn if train}
    assert choices == 1 or len(train_paths) > len(dm.train_tuples)  # some elements drew another image than the closest
    assert np.all([p.is_file() for _, _, p in drawn])
