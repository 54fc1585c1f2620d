"""Checkpoint writes that cannot fail silently, and checkpoint reads that cannot run code.

:class:`SafeCheckpointIO` is the Trainer's checkpoint plugin: it writes plain data only, with the
ModelCheckpoint paths relative to the checkpoint's directory (so a run directory can move), through a
temporary file that is read back with the safe loader before it replaces the old one, and updates
``checkpoints/selection.json``. Every checkpoint Lightning reads (``trainer.fit(ckpt_path=...)``,
``trainer.test(ckpt_path=...)``) goes through :func:`minklocpp.checkpoints.safe_load`.
"""

from __future__ import annotations

import logging
import os
import re
import uuid
from pathlib import Path
from typing import Any, Callable, Iterable

import lightning as L
import torch
from lightning.pytorch.callbacks import ModelCheckpoint
from lightning.pytorch.plugins.io import TorchCheckpointIO

from minklocpp.checkpoints import (
    CheckpointError,
    absolutize_paths,
    relativize_paths,
    safe_load,
    selection_from_checkpoint,
    to_plain,
)
from minklocpp.io import atomic_write
from minklocpp.run_dir import write_selection

log = logging.getLogger(__name__)


class CheckpointWriteError(RuntimeError):
    """A checkpoint could not be written, or what was written does not load back."""


class SafeCheckpointIO(TorchCheckpointIO):
    """Verified, relocatable writes and weights-only reads of Lightning checkpoints."""

    def save_checkpoint(
        self, checkpoint: dict[str, Any], path: str | os.PathLike, storage_options: Any | None = None
    ) -> None:
        path = Path(path)
        ckpt_dir = path.parent
        data = relativize_paths(to_plain(checkpoint), ckpt_dir)

        def loads_back(tmp: Path) -> None:
            back = safe_load(tmp, mmap=True)
            if set(back.get("state_dict", {})) != set(data.get("state_dict", {})):
                raise CheckpointError(f"{tmp}: the weights read back differ from the weights written")

        try:
            atomic_write(path, lambda f: torch.save(data, f), verify=loads_back)
        except OSError as e:
            raise CheckpointWriteError(f"cannot write checkpoint {path}: {e}") from e
        except CheckpointError as e:
            raise CheckpointWriteError(
                f"checkpoint {path} does not load back after writing, so training stops: {e}"
            ) from e
        selection = selection_from_checkpoint(data)
        if selection is not None:
            write_selection(ckpt_dir, selection)

    def load_checkpoint(
        self, path: str | os.PathLike, map_location: Callable | Any = "cpu", weights_only: bool | None = None
    ) -> dict[str, Any]:
        # weights_only is always True here, whatever the caller asks for
        if callable(map_location):
            map_location = "cpu"
        return absolutize_paths(safe_load(path, map_location=map_location), Path(path).parent)


def name_checkpoints(callbacks: Iterable[L.Callback]) -> None:
    """Checkpoint names that read unambiguously: a metric value is separated from the text before it
    (``val_ar1{val/ar1}`` -> ``val_ar1_{val/ar1}``, so 11.29 never reads as 111.29), and a ModelCheckpoint
    without a monitor (no validation) is named by its epoch alone, not by a metric that is never logged."""
    for cb in callbacks:
        if not isinstance(cb, ModelCheckpoint) or not cb.filename:
            continue
        if cb.monitor is None and "{" in cb.filename and re.search(r"\{(?!epoch\b|step\b)[^}:]+", cb.filename):
            cb.filename = "epoch{epoch:03d}"
        elif cb.monitor is not None:
            cb.filename = re.sub(r"([A-Za-z0-9])\{" + re.escape(cb.monitor) + r"\b", r"\1_{" + cb.monitor, cb.filename)


def checkpoint_dirs(callbacks: Iterable[L.Callback]) -> list[Path]:
    """The directories the ModelCheckpoint callbacks write to (those with an explicit dirpath)."""
    return sorted({Path(cb.dirpath) for cb in callbacks if isinstance(cb, ModelCheckpoint) and cb.dirpath})


def probe_writable(directory: Path) -> None:
    """Create ``directory`` and write, read back and delete a small file in it; raises
    :class:`CheckpointWriteError` naming the directory if any step fails."""
    probe = directory / f".write_probe_{uuid.uuid4().hex[:8]}"
    try:
        directory.mkdir(parents=True, exist_ok=True)
        probe.write_bytes(b"minklocpp")
        ok = probe.read_bytes() == b"minklocpp"
    except OSError as e:
        raise CheckpointWriteError(
            f"checkpoint directory {directory} is not writable ({e}); nothing was trained"
        ) from e
    finally:
        try:
            probe.unlink(missing_ok=True)
        except OSError:
            pass
    if not ok:
        raise CheckpointWriteError(
            f"checkpoint directory {directory}: a test file did not read back; nothing was trained"
        )


class CheckpointGuard(L.Callback):
    """Probes the checkpoint directories before fitting, and after every training epoch checks that the
    files the ModelCheckpoint callbacks reported exist and load (weights only)."""

    def setup(self, trainer: L.Trainer, pl_module: L.LightningModule, stage: str) -> None:
        if stage == "fit" and not trainer.fast_dev_run and trainer.is_global_zero:
            for d in checkpoint_dirs(trainer.callbacks):
                probe_writable(d)

    def on_train_epoch_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        self._verify(trainer)

    def on_fit_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        self._verify(trainer)

    def _verify(self, trainer: L.Trainer) -> None:
        if trainer.fast_dev_run or not trainer.is_global_zero:
            return
        for cb in trainer.checkpoint_callbacks:
            for p in {cb.best_model_path, cb.last_model_path} - {""}:
                try:
                    safe_load(p, mmap=True)
                except CheckpointError as e:
                    raise CheckpointWriteError(f"checkpoint {p} reported saved by the last epoch: {e}") from e
