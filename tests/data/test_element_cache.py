"""The element cache (files read and images resized once, across epochs) changes no batch: with the
authors' augmentations on (point subset, jitter, removal, translation, block removal, batch rotation
and flip, colour jitter, random erasing), every batch of every loader, epoch after epoch, equals the
uncached path's exactly; a cached epoch reads no file; cached arrays cannot be written in place."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

import minklocpp.data.datasets as datasets
from minklocpp.data.datamodule import PlaceRecognitionDataModule
from minklocpp.data.datasets import ElementCache
from tinydata import augmented_datamodule


def _epoch_batches(dm: PlaceRecognitionDataModule, epoch: int) -> list:
    dm._epoch = lambda: epoch  # the data module reads the epoch from its trainer; here there is none
    loaders = [dm.train_dataloader(), *dm.val_dataloader()]
    return [b for loader in loaders for b in loader]


def _assert_same(a, b) -> None:  # noqa: ANN001
    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, torch.Tensor):
            assert x.dtype == y.dtype and torch.equal(x, y), f.name
        else:
            assert x == y, f.name


def test_cached_batches_equal_uncached_ones_with_augmentation(tiny_benchmark, monkeypatch):
    oracle = augmented_datamodule(tiny_benchmark, cache_mb=0)
    cached = augmented_datamodule(tiny_benchmark, cache_mb=64)
    assert oracle.element_cache is None
    reads = {"clouds": 0, "images": 0}
    read_cloud, read_image = datasets.read_cloud_bin, datasets.read_image

    def counting_cloud(*a, **k):  # noqa: ANN002, ANN003, ANN202
        reads["clouds"] += 1
        return read_cloud(*a, **k)

    def counting_image(*a, **k):  # noqa: ANN002, ANN003, ANN202
        reads["images"] += 1
        return read_image(*a, **k)

    monkeypatch.setattr(datasets, "read_cloud_bin", counting_cloud)
    monkeypatch.setattr(datasets, "read_image", counting_image)
    for epoch in range(2):
        want = _epoch_batches(oracle, epoch)
        before = dict(reads)
        got = _epoch_batches(cached, epoch)
        assert len(got) == len(want) > 2
        for a, b in zip(got, want):
            _assert_same(a, b)
        loaded = sum(b.batch_size for b in got)
        if epoch:
            # nearly every element was loaded in epoch 0 (the pair sampler may leave a few out): later epochs
            # read few clouds; images drawn for the first time are read
            assert reads["clouds"] - before["clouds"] < 0.05 * loaded
            assert reads["images"] - before["images"] < 0.5 * loaded
        else:
            assert reads["clouds"] - before["clouds"] > 0.5 * loaded
    # and the epochs differ (the augmentation is really drawn per epoch)
    e0, e1 = _epoch_batches(oracle, 0)[0], _epoch_batches(oracle, 1)[0]
    assert not (
        torch.equal(e0.images, e1.images) and e0.coords.shape == e1.coords.shape and torch.equal(e0.coords, e1.coords)
    )
    c = cached.element_cache
    assert c.clouds and c.images and c.hits > c.misses


def test_cached_clouds_are_read_only(tiny_benchmark):
    dm = augmented_datamodule(tiny_benchmark, cache_mb=64)
    _epoch_batches(dm, 0)
    pts = next(iter(dm.element_cache.clouds.values()))
    with pytest.raises(ValueError, match="read-only"):
        pts[0, 0] = 0.0


def test_the_budget_stops_adding_and_changes_nothing(tiny_benchmark):
    cache = ElementCache(max_mb=0.01)  # 10 kB: two 64-point clouds (1.5 kB each) and a few images fit, not all
    dm = augmented_datamodule(tiny_benchmark, cache_mb=64)
    dm.element_cache = cache
    oracle = augmented_datamodule(tiny_benchmark, cache_mb=0)
    for epoch in range(2):
        for a, b in zip(_epoch_batches(dm, epoch), _epoch_batches(oracle, epoch)):
            _assert_same(a, b)
    assert 0 < cache.bytes <= cache.max_bytes
    assert 0 < len(cache.clouds) < len(dm.train_tuples)


def test_corrupted_elements_bypass_the_cache(tmp_path):
    rel = "oxford/run0/pointcloud_20m/1000000.bin"
    (tmp_path / rel).parent.mkdir(parents=True)
    np.random.default_rng(0).uniform(-1, 1, (64, 3)).tofile(tmp_path / rel)
    cache = ElementCache()
    ds = datasets.PlaceDataset(
        [datasets.Element(rel, (0.0, 0.0))],
        str(tmp_path),
        None,
        use_image=False,
        num_points=64,
        cache=cache,
        corruption=lambda pts, img, rng: (pts * 0.5, img),
    )
    assert np.allclose(ds[0]["cloud"], 0.5 * np.fromfile(tmp_path / rel).reshape(-1, 3))
    assert not cache.clouds
    ds.corruption = None
    ds[0]
    assert list(cache.clouds) == [rel]
