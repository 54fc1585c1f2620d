"""``data.loader.num_workers: auto``: one DataLoader worker for the training loader while a core is spare.

Why: with ``num_workers: 0`` the data path (read, point subset, augmentations, image transform,
quantisation, collate) runs between the steps, a sixth of a ``preset=converged`` epoch at one thread
(docs/speed.md). A worker process overlaps it with the step, but only on a core nothing else wants: where
other processes or this process's own intra-op threads hold every core (two 1-thread runs on 2 cores, or
``threads=auto``, which takes every free core), the worker takes time slices from the step and the epoch is
slower (measured 1.3x). So :class:`SpareCoreWorker` looks at the last epoch: the cores other processes kept
busy (``/proc/stat`` less this process and its workers, :mod:`minklocpp.training.threads`), less the
intra-op threads in use; one core left gives the next epoch's training loader one worker, none gives it
none. Epoch 0 always loads in this process, which fills the element cache the forked worker then reads.

Batches do not depend on it: every random draw of the data path is seeded per element and per batch
(``tests/training/test_loader_workers.py``).
"""

from __future__ import annotations

import logging

import lightning as L
import torch

from minklocpp.training.threads import CpuSample, cpu_sample, others_busy_cores, threads_for

log = logging.getLogger(__name__)


def spare_workers(cores: int, others: float, threads: int) -> int:
    """Workers for the next epoch: 1 where ``cores`` less the cores others keep busy (``others``, with the
    margin of :func:`threads_for`) less this process's ``threads`` leaves a core, else 0."""
    return 1 if threads_for(cores, others) - threads >= 1 else 0


class SpareCoreWorker(L.Callback):
    """Sets ``trainer.datamodule.train_num_workers`` after every training epoch (validation included) from
    what that epoch left free (:func:`spare_workers`); the trainer builds each epoch's training loader anew
    (``reload_dataloaders_every_n_epochs: 1``), so the next epoch uses it.

    Args:
        sample: the counter reader (tests inject one); None from it gives no worker.
    """

    def __init__(self, sample=cpu_sample) -> None:  # noqa: ANN001
        self.sample = sample
        self._start: CpuSample | None = None
        self.workers = 0
        self.changes: list[tuple[int, float, int]] = []  # (epoch, others, workers) at each change

    def on_train_epoch_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        self._start = self.sample()

    def on_train_epoch_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        dm = trainer.datamodule
        end = self.sample()
        if dm is None or not getattr(dm, "auto_workers", False):
            return
        workers, others = 0, float("nan")
        if self._start is not None and end is not None:
            others = others_busy_cores(self._start, end)
            workers = spare_workers(end.cores, others, torch.get_num_threads())
        if workers != self.workers:
            log.info(
                "data.loader.num_workers=auto: %.2f of %d cores busy with other processes, %d intra-op threads: "
                "%d training-loader worker%s from epoch %d",
                others,
                end.cores if end is not None else 0,
                torch.get_num_threads(),
                workers,
                "" if workers == 1 else "s",
                trainer.current_epoch + 1,
            )
            self.changes.append((trainer.current_epoch, others, workers))
        self.workers = workers
        dm.train_num_workers = workers
