"""Callbacks: dynamic batch sizing driven by active triplets."""

from __future__ import annotations

import logging

import lightning as L

from minklocpp.training.stats import HeadEpochSummary

log = logging.getLogger(__name__)


def next_batch_size(batch_size: int, active_fraction: float, threshold: float, rate: float, limit: int) -> int:
    """The authors' rule: grow by ``rate`` (capped at ``limit``) when the active-triplet fraction
    falls below ``threshold``; otherwise keep the size."""
    if active_fraction < threshold:
        return min(int(batch_size * rate), int(limit))
    return int(batch_size)


class DynamicBatchSize(L.Callback):
    """After each training epoch: if the largest active-triplet fraction among the heads (all
    heads, also those with weight 0, as the authors do) is below ``threshold``, grow the batch by
    ``rate`` up to ``limit``. The size lives in the data module, which checkpoints it.

    Args:
        threshold: 0.7 in MinkLoc++; rate: 1.4; limit: 160 (multimodal) or 256 (single modality).
    """

    def __init__(self, threshold: float = 0.7, rate: float = 1.4, limit: int = 160) -> None:
        if not 0 < threshold <= 1:
            raise ValueError(f"callbacks.batch_size.threshold must lie in (0, 1], got {threshold}")
        if not rate > 1:
            raise ValueError(f"callbacks.batch_size.rate must be > 1, got {rate}")
        if int(limit) < 4:
            raise ValueError(f"callbacks.batch_size.limit must be >= 4, got {limit}")
        self.threshold, self.rate, self.limit = float(threshold), float(rate), int(limit)
        self._decided_epoch: int | None = None

    def _decide(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        if self._decided_epoch == trainer.current_epoch:
            return
        self._decided_epoch = trainer.current_epoch
        summary = pl_module.finalize_epoch("train")
        fractions = {k: v.active_fraction for k, v in summary.items() if isinstance(v, HeadEpochSummary)}
        if not fractions:
            return
        dm = trainer.datamodule
        rnz = max(fractions.values())
        new = next_batch_size(dm.batch_size, rnz, self.threshold, self.rate, self.limit)
        if new != dm.batch_size:
            log.info(
                "epoch %d: max active-triplet fraction %.3f < %.2f, batch size %d -> %d",
                trainer.current_epoch,
                rnz,
                self.threshold,
                dm.batch_size,
                new,
            )
            dm.set_batch_size(new)

    def on_train_batch_end(
        self, trainer: L.Trainer, pl_module: L.LightningModule, outputs, batch, batch_idx: int
    ) -> None:  # noqa: ANN001
        # Decide right after the last training batch, before validation: the checkpoint written at
        # the end of validation then already holds the new size, so a resumed run continues with it.
        if batch_idx + 1 >= trainer.num_training_batches:
            self._decide(trainer, pl_module)

    def on_train_epoch_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        self._decide(trainer, pl_module)
