"""``data.loader.num_workers``: one DataLoader worker changes no batch and no draw of the training process's
random generator (so no loss, mining or modality-dropout draw), epoch after epoch, with the authors'
augmentations on; ``auto`` gives the training loader a worker only where the last epoch left a core spare."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from types import SimpleNamespace

import pytest
import torch

from minklocpp.data.datamodule import PlaceRecognitionDataModule
from minklocpp.training.loader_workers import SpareCoreWorker, spare_workers
from minklocpp.training.threads import CpuSample
from tinydata import augmented_datamodule


def _epoch_batches(dm: PlaceRecognitionDataModule, epoch: int) -> tuple[list, torch.Tensor]:
    """Every batch of the epoch's loaders, and the global generator's state after them (seeded first)."""
    dm._epoch = lambda: epoch  # the data module reads the epoch from its trainer; here there is none
    torch.manual_seed(123)
    batches = [b for loader in [dm.train_dataloader(), *dm.val_dataloader()] for b in loader]
    return batches, torch.get_rng_state()


def _assert_same(a, b) -> None:  # noqa: ANN001
    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, torch.Tensor):
            assert x.dtype == y.dtype and torch.equal(x, y), f.name
        else:
            assert x == y, f.name


def test_one_worker_gives_the_same_batches_and_draws(tiny_benchmark):
    in_process = augmented_datamodule(tiny_benchmark, num_workers=0)
    worker = augmented_datamodule(tiny_benchmark, num_workers=1)  # every loader, the validation ones too
    auto = augmented_datamodule(tiny_benchmark, num_workers="auto")
    assert auto.num_workers == 0 and auto.auto_workers and auto.train_num_workers is None
    firsts = []
    for epoch in range(2):
        want, want_rng = _epoch_batches(in_process, epoch)
        got, got_rng = _epoch_batches(worker, epoch)
        auto.train_num_workers = epoch  # what SpareCoreWorker sets: none in epoch 0, then one
        got_auto, auto_rng = _epoch_batches(auto, epoch)
        assert auto.train_dataloader().num_workers == epoch
        assert len(want) == len(got) == len(got_auto) > 2
        for a, b, c in zip(want, got, got_auto):
            _assert_same(a, b)
            _assert_same(a, c)
        assert torch.equal(want_rng, got_rng) and torch.equal(want_rng, auto_rng)
        firsts.append(want[0])
    # the epochs differ (order and augmentations are drawn per epoch): what was compared is not constant
    assert firsts[0].coords.shape != firsts[1].coords.shape or not torch.equal(firsts[0].coords, firsts[1].coords)


def test_a_bad_worker_count_is_refused(tiny_benchmark):
    with pytest.raises(ValueError, match="num_workers must be an integer"):
        PlaceRecognitionDataModule(tiny_benchmark, num_workers="two")
    with pytest.raises(ValueError, match="num_workers must be >= 0"):
        PlaceRecognitionDataModule(tiny_benchmark, num_workers=-1)


@pytest.mark.parametrize(
    ("cores", "others", "threads", "workers"),
    [
        (2, 0.0, 1, 1),  # one run at one thread on an idle 2-core machine: the second core loads
        (2, 0.2, 1, 1),  # background noise below the margin takes no core
        (2, 0.0, 2, 0),  # threads=auto on an idle machine takes both cores
        (2, 1.0, 1, 0),  # two 1-thread runs on 2 cores (the converged plans)
        (2, 1.6, 1, 0),
        (16, 3.0, 8, 1),
        (16, 0.0, 16, 0),
    ],
)
def test_spare_workers(cores: int, others: float, threads: int, workers: int):
    assert spare_workers(cores, others, threads) == workers


class _Samples:
    """CpuSamples of a 2-core machine: ``others`` cores busy with other processes over each 10 s epoch."""

    def __init__(self, others: list[float]) -> None:
        self.others, self.t, self.busy, self.calls = others, 0.0, 0.0, 0

    def __call__(self) -> CpuSample:
        if self.calls % 2:  # an epoch's end: 10 s later, others busy on top of this process's 10 s
            self.t += 10.0
            self.busy += 10.0 * (1.0 + self.others[self.calls // 2])
        self.calls += 1
        return CpuSample(self.t, self.busy, self.t, 2)  # own: one core all the time


def test_the_callback_follows_the_spare_core(monkeypatch):
    monkeypatch.setattr(torch, "get_num_threads", lambda: 1)
    dm = SimpleNamespace(auto_workers=True, train_num_workers=None)
    cb = SpareCoreWorker(sample=_Samples([0.0, 1.0, 0.1]))
    trainer = SimpleNamespace(datamodule=dm, current_epoch=0)
    seen = []
    for epoch in range(3):
        trainer.current_epoch = epoch
        cb.on_train_epoch_start(trainer, None)
        cb.on_train_epoch_end(trainer, None)
        seen.append(dm.train_num_workers)
    assert seen == [1, 0, 1]
    assert [w for _, _, w in cb.changes] == [1, 0, 1]


def test_the_callback_gives_no_worker_without_counters_or_auto():
    dm = SimpleNamespace(auto_workers=True, train_num_workers=None)
    trainer = SimpleNamespace(datamodule=dm, current_epoch=0)
    cb = SpareCoreWorker(sample=lambda: None)
    cb.on_train_epoch_start(trainer, None)
    cb.on_train_epoch_end(trainer, None)
    assert dm.train_num_workers == 0
    fixed = SimpleNamespace(auto_workers=False, train_num_workers=None)
    cb = SpareCoreWorker(sample=_Samples([0.0]))
    trainer = SimpleNamespace(datamodule=fixed, current_epoch=0)
    cb.on_train_epoch_start(trainer, None)
    cb.on_train_epoch_end(trainer, None)
    assert fixed.train_num_workers is None  # num_workers=<n> stays the user's


def _scalars(run: Path) -> dict[str, list[tuple[int, float]]]:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    ea = EventAccumulator(str(run / "tensorboard"))
    ea.Reload()
    return {
        t: [(e.step, e.value) for e in ea.Scalars(t)] for t in ea.Tags()["scalars"] if t.startswith(("train/", "val/"))
    }


@pytest.mark.slow
def test_a_tiny_run_with_a_worker_equals_one_without(tiny_pnv, tmp_path, monkeypatch):
    """Two epochs with the authors' augmentations: the run whose second epoch loads in a worker logs every training
    and validation number (losses, active triplets, AR@1) and saves the weights of the run without one, bit for bit."""
    import minklocpp.training.loader_workers as loader_workers
    from tinyrun import run_hydra_main, tiny_overrides

    common = tiny_overrides(tiny_pnv, tmp_path) + [
        "augment=authors",
        "trainer.max_epochs=2",
        "scheduler.milestones=[1]",
        "trainer.deterministic=true",
        "seed=3",
    ]
    runs = {}
    for workers in ("0", "auto"):
        if workers == "auto":  # this machine may have no spare core: the decision is tested above
            monkeypatch.setattr(loader_workers, "spare_workers", lambda cores, others, threads: 1)
        run = tmp_path / f"workers_{workers}"
        proc = run_hydra_main("train.py", common + [f"data.loader.num_workers={workers}", f"hydra.run.dir={run}"])
        assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
        runs[workers] = run
    assert "1 training-loader worker from epoch 1" in (runs["auto"] / "train.log").read_text()
    a, b = _scalars(runs["0"]), _scalars(runs["auto"])
    assert {"val/loss", "val/ar1", "val/epoch_active_fraction_cloud", "train/loss"} <= set(a) and a.keys() == b.keys()
    for tag in a:
        assert a[tag] == b[tag], tag
    assert (
        json.loads((runs["0"] / "results.json").read_text())["fused"]
        == json.loads((runs["auto"] / "results.json").read_text())["fused"]
    )
    sa = torch.load(runs["0"] / "checkpoints" / "last.ckpt", weights_only=True)["state_dict"]
    sb = torch.load(runs["auto"] / "checkpoints" / "last.ckpt", weights_only=True)["state_dict"]
    assert sa.keys() == sb.keys() and all(torch.equal(sa[k], sb[k]) for k in sa)
