"""The training step's speed-up changes no number: a batch from the element cache gives the loss and the
gradients of the uncached one exactly."""

from __future__ import annotations

import hydra
import torch
from hydra import compose, initialize_config_dir

from minklocpp.data.datamodule import PlaceRecognitionDataModule
from minklocpp.data.transforms import ImageTransform
from minklocpp.training.module import PlaceRecognitionModule
from tinydata import CONF


def _cfg():  # noqa: ANN202
    with initialize_config_dir(version_base="1.3", config_dir=str(CONF)):
        return compose("train", overrides=["data=oxford", "data.root=/x", "model.cloud_dim=16", "model.image_dim=16"])


def _module(cfg) -> PlaceRecognitionModule:  # noqa: ANN001
    torch.manual_seed(0)
    return PlaceRecognitionModule(hydra.utils.instantiate(cfg.model), hydra.utils.instantiate(cfg.loss))


def _dm(benchmark, cache_mb: float) -> PlaceRecognitionDataModule:  # noqa: ANN001
    dm = PlaceRecognitionDataModule(
        benchmark,
        num_points=64,
        max_points=48,
        quantization_step=0.05,
        batch_size=8,
        train_image_transform=ImageTransform(size=(12, 16), color_jitter=[0.2, 0.2, 0.2, 0.1], erasing_p=0.5),
        cache_mb=cache_mb,
    )
    dm.prepare_data()
    dm.setup()
    return dm


def test_a_cached_batch_gives_the_loss_and_gradients_of_the_uncached_one(tiny_benchmark) -> None:
    cfg = _cfg()
    cached, plain = _dm(tiny_benchmark, 64), _dm(tiny_benchmark, 0)
    for dm in (cached, plain):
        dm._epoch = lambda: 0
        list(dm.train_dataloader())  # epoch 0 fills the cache
        dm._epoch = lambda: 1
    results = []
    for dm in (cached, plain):
        batch = next(iter(dm.train_dataloader()))
        module = _module(cfg).train()
        loss = module._loss(batch)
        loss.total.backward()
        results.append(
            (loss.total.detach(), {n: p.grad.clone() for n, p in module.named_parameters() if p.grad is not None})
        )
    (la, ga), (lb, gb) = results
    assert cached.element_cache.hits > 0
    assert torch.equal(la, lb) and float(la) > 0
    assert ga.keys() == gb.keys() and len(ga) > 10
    assert all(torch.equal(ga[k], gb[k]) for k in ga)
