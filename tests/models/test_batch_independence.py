"""In evaluation a descriptor depends on its element alone: not on the other elements of its batch
(padding of NetVLAD, batch statistics), for every pooling of both branches."""

from __future__ import annotations

import pytest
import torch

from minklocpp.data.batch import Batch
from test_combinations import POOLINGS, _batch, _net


def _select(batch: Batch, i: int) -> Batch:
    keep = batch.coords[:, 0] == i
    coords = batch.coords[keep].clone()
    coords[:, 0] = 0
    return Batch(coords, batch.feats[keep], batch.images[i : i + 1], batch.positions[i : i + 1], batch.ids[i : i + 1])


@pytest.mark.parametrize("pooling", POOLINGS)
def test_multimodal_descriptor_does_not_depend_on_the_batch(pooling):
    net, _ = _net([f"cloud_pooling={pooling}", f"image_pooling={pooling}"])
    net.train()
    batch = _batch(4)
    net(batch)  # one training step's worth of BatchNorm statistics, so eval differs from init
    net.eval()
    with torch.no_grad():
        together = net(batch).as_dict()
        alone = [net(_select(batch, i)).as_dict() for i in range(4)]
    for name, d in together.items():
        torch.testing.assert_close(torch.cat([a[name] for a in alone]), d, rtol=1e-4, atol=1e-5)
