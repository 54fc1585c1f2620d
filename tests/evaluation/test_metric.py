"""PlaceRecognitionMetric: accumulation, de-duplication and ordering, DDP-style merging."""

from __future__ import annotations

import json
import os
import socket

import numpy as np
import pytest
import torch
import torch.distributed as dist
import torch.multiprocessing as mp
from torch.utils.data import DistributedSampler

from minklocpp.evaluation.metric import PlaceRecognitionMetric
from minklocpp.data.layout import EvalLayout
from minklocpp.evaluation.protocol import evaluate


def _layout(seed: int = 0) -> EvalLayout:
    """Three runs along a 400 m route; 41 + 17 + 38 database and 12 + 9 + 10 query elements (N = 127)."""
    rng = np.random.default_rng(seed)
    runs, pos, is_q = [], [], []
    for r, (nd, nq) in enumerate([(41, 12), (17, 9), (38, 10)]):
        pos += [np.stack([rng.uniform(0, 400, nd), rng.normal(0, 2, nd)], 1)]
        pos += [np.stack([rng.uniform(0, 200, nq), rng.normal(0, 2, nq)], 1)]
        runs += [r] * (nd + nq)
        is_q += [False] * nd + [True] * nq
    return EvalLayout.from_positions(np.array(runs), np.concatenate(pos), np.array(is_q))


def _descriptors(layout: EvalLayout, dim: int, seed: int) -> torch.Tensor:
    """(N, dim) float32 descriptors that depend on position (so recall is neither 0 nor 100)."""
    g = torch.Generator().manual_seed(seed)
    latent = torch.randn(40, dim, generator=g)
    cell = torch.from_numpy(np.clip(layout.position[:, 0] // 10, 0, 39).astype(np.int64))
    return latent[cell] + 0.4 * torch.randn(len(layout), dim, generator=g)


def _feed(metric: PlaceRecognitionMetric, order: list[int], desc: dict[str, torch.Tensor | None], batch: int) -> None:
    for s in range(0, len(order), batch):
        ids = torch.tensor(order[s : s + batch], dtype=torch.long)
        metric.update({k: (None if v is None else v[ids]) for k, v in desc.items()}, ids)


def _shards(n: int, world: int, seed: int) -> list[list[int]]:
    """The element ids each rank of a shuffled DistributedSampler sees (padded by repeating elements)."""
    return [
        list(DistributedSampler(range(n), num_replicas=world, rank=r, shuffle=True, seed=seed)) for r in range(world)
    ]


def test_single_process_matches_evaluate_and_omits_missing_names():
    layout = _layout()
    desc = {"fused": _descriptors(layout, 16, 0), "cloud": _descriptors(layout, 8, 1), "image": None}
    metric = PlaceRecognitionMetric(layout)
    order = np.random.default_rng(0).permutation(len(layout)).tolist()
    _feed(metric, order, desc, batch=7)
    out = metric.compute()
    assert set(out) == {"fused", "cloud"}
    for name in ("fused", "cloud"):
        ref = evaluate(layout, desc[name].numpy())
        assert out[name].to_dict() == ref.to_dict()
        assert 0 < ref.ar1 < 100
    ordered = metric.ordered_descriptors()
    assert set(ordered) == {"fused", "cloud"}
    np.testing.assert_array_equal(ordered["fused"], desc["fused"].numpy())


def test_reset_clears_state():
    layout = _layout()
    metric = PlaceRecognitionMetric(layout, names=("fused",))
    _feed(metric, list(range(len(layout))), {"fused": _descriptors(layout, 4, 0)}, batch=50)
    metric.reset()
    _feed(metric, list(range(len(layout) - 1)), {"fused": _descriptors(layout, 4, 0)}, batch=50)
    with pytest.raises(
        ValueError, match=r"fused: 1 of the 127 evaluation elements were never seen \(first missing ids: \[126\]\)"
    ):
        metric.compute()


@pytest.mark.parametrize("world", [2, 3])
def test_simulated_ranks_with_padding(world):
    """Shards of a DistributedSampler (interleaved, padded with duplicates) gathered in rank order."""
    layout = _layout(1)
    n = len(layout)
    desc = {"fused": _descriptors(layout, 16, 2)}
    shards = _shards(n, world, seed=3)
    assert sum(len(s) for s in shards) > n  # padding repeated some elements
    # What torchmetrics' sync produces: each rank's states concatenated, ranks in order.
    merged = PlaceRecognitionMetric(layout, names=("fused",))
    for shard in shards:
        _feed(merged, shard, desc, batch=5)
    ref = evaluate(layout, desc["fused"].numpy()).to_dict()
    assert merged.compute()["fused"].to_dict() == ref
    # The same through torchmetrics' own state merging.
    ranks = []
    for shard in shards:
        m = PlaceRecognitionMetric(layout, names=("fused",))
        _feed(m, shard, desc, batch=4)
        ranks.append(m)
    for other in ranks[1:]:
        ranks[0].merge_state(other)
    assert ranks[0].compute()["fused"].to_dict() == ref
    # One rank alone has not seen everything.
    alone = PlaceRecognitionMetric(layout, names=("fused",))
    _feed(alone, shards[0], desc, batch=5)
    missing = n - len(set(shards[0]))
    with pytest.raises(ValueError, match=rf"fused: {missing} of the {n} evaluation elements were never seen"):
        alone.compute()


def test_update_validates_input():
    layout = _layout()
    metric = PlaceRecognitionMetric(layout, names=("fused",))
    d = torch.zeros(3, 4)
    with pytest.raises(ValueError, match=r"element_ids must lie in \[0, 127\)"):
        metric.update({"fused": d}, torch.tensor([0, 1, 127]))
    with pytest.raises(ValueError, match="integer tensor"):
        metric.update({"fused": d}, torch.tensor([0.0, 1.0, 2.0]))
    with pytest.raises(ValueError, match=r"descriptors\['fused'\] must be a \(3, D\) tensor, got \(2, 4\)"):
        metric.update({"fused": torch.zeros(2, 4)}, torch.tensor([0, 1, 2]))
    with pytest.raises(ValueError, match="valid identifier"):
        PlaceRecognitionMetric(layout, names=("a-b",))


# --------------------------------------------------------------------------- real DDP (gloo, 2 processes)


def _ddp_worker(rank: int, world: int, port: int, out_dir: str, seed: int) -> None:
    os.environ["MASTER_ADDR"] = "127.0.0.1"
    os.environ["MASTER_PORT"] = str(port)
    torch.set_num_threads(1)
    dist.init_process_group("gloo", rank=rank, world_size=world)
    try:
        layout = _layout(seed)
        desc = {"fused": _descriptors(layout, 16, seed), "cloud": _descriptors(layout, 8, seed + 1), "image": None}
        metric = PlaceRecognitionMetric(layout)
        _feed(metric, _shards(len(layout), world, seed)[rank], desc, batch=6)
        results = {k: v.to_dict() for k, v in metric.compute().items()}
        ordered = metric.ordered_descriptors()
        # The local state is kept (unsynced) for further accumulation after compute.
        local_rows = sum(len(t) for t in metric.ids_fused)
        with open(os.path.join(out_dir, f"rank{rank}.json"), "w") as f:
            json.dump({"results": results, "fused": ordered["fused"].tolist(), "local_rows": local_rows}, f)
    finally:
        dist.destroy_process_group()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_real_two_process_gloo(tmp_path):
    world, seed = 2, 4
    mp.spawn(_ddp_worker, args=(world, _free_port(), str(tmp_path), seed), nprocs=world, join=True)
    layout = _layout(seed)
    ref = {
        "fused": evaluate(layout, _descriptors(layout, 16, seed).numpy()).to_dict(),
        "cloud": evaluate(layout, _descriptors(layout, 8, seed + 1).numpy()).to_dict(),
    }
    shards = _shards(len(layout), world, seed)
    for rank in range(world):
        got = json.loads((tmp_path / f"rank{rank}.json").read_text())
        assert got["results"] == json.loads(json.dumps(ref))
        np.testing.assert_array_equal(np.array(got["fused"], dtype=np.float32), _descriptors(layout, 16, seed).numpy())
        assert got["local_rows"] == len(shards[rank])
