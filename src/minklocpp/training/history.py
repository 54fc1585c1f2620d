"""Learning curves of a run: ``history.json`` in the run directory, one row per epoch."""

from __future__ import annotations

import time
from pathlib import Path

import lightning as L

from minklocpp.run_dir import RunDir
from minklocpp.training.stats import HeadEpochSummary


class EpochHistory(L.Callback):
    """After each training epoch (validation included), appends to ``<output_dir>/history.json``:
    ``{"epoch", "batch_size", "lr", "seconds", "val": {"ar1_fused": ..., "ar1p_cloud": ..., "loss": ...},
    "train_active_fraction": {head: ...}, "train_loss": ...}``. Rows survive a resume (checkpointed).

    Args:
        output_dir: the run directory.
    """

    def __init__(self, output_dir: str) -> None:
        self.output_dir = Path(output_dir)
        self.rows: list[dict] = []
        self._batch_size: int | None = None
        self._start: float | None = None

    def state_dict(self) -> dict:
        return {"rows": self.rows}

    def load_state_dict(self, state: dict) -> None:
        self.rows = list(state.get("rows", []))

    def on_train_epoch_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:

        dm = trainer.datamodule
        self._batch_size = int(dm.batch_size) if dm is not None and hasattr(dm, "batch_size") else None
        self._start = time.perf_counter()

    def on_train_epoch_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:

        if trainer.sanity_checking or trainer.fast_dev_run:
            return
        metrics = {k: float(v) for k, v in trainer.callback_metrics.items() if k.startswith("val/") and v.numel() == 1}
        summary = pl_module.finalize_epoch("train") if hasattr(pl_module, "finalize_epoch") else {}
        opt = trainer.optimizers[0] if trainer.optimizers else None
        row = {
            "epoch": int(trainer.current_epoch),
            "batch_size": self._batch_size,
            "lr": float(opt.param_groups[0]["lr"]) if opt is not None else None,
            "seconds": time.perf_counter() - self._start if self._start is not None else None,
            "val": {k.removeprefix("val/"): v for k, v in sorted(metrics.items())},
            "train_active_fraction": {
                k: float(s.active_fraction) for k, s in summary.items() if isinstance(s, HeadEpochSummary)
            },
            "train_loss": float(summary["loss"]) if isinstance(summary.get("loss"), float) else None,
        }
        self.rows = [r for r in self.rows if r["epoch"] != row["epoch"]] + [row]
        if trainer.is_global_zero:
            RunDir(self.output_dir).write_history(self.rows)
