"""Test-only callbacks that inject faults into the training subprocess of the reliability tests (it imports
them by ``+callbacks.<name>._target_=fault_helpers.<class>``)."""

from __future__ import annotations

import errno
import os
import signal
from pathlib import Path

import lightning as L


class KillOnce(L.Callback):
    """Test only: SIGKILL this process at the start of the first fit that finds no ``marker`` file (creating
    it first), i.e. kill a sweep during its first trial; the same command run again is not killed."""

    def __init__(self, marker: str) -> None:
        self.marker = Path(marker)

    def on_fit_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        if not self.marker.exists():
            self.marker.write_text(str(os.getpid()))
            os.kill(os.getpid(), signal.SIGKILL)


class FullDisk(L.Callback):
    """Test only: from the start of the fit, every write into a checkpoint file (the ``write`` of the file
    ``torch.save`` is given) raises ``OSError(ENOSPC)``, as on a disk that is full."""

    def setup(self, trainer: L.Trainer, pl_module: L.LightningModule, stage: str) -> None:
        import torch

        real = torch.save

        class Full:
            def __init__(self, f) -> None:  # noqa: ANN001
                self.f = f

            def write(self, data) -> int:  # noqa: ANN001
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

            def __getattr__(self, name: str):  # noqa: ANN204
                return getattr(self.f, name)

        def full_save(obj, f, *args, **kwargs):  # noqa: ANN001, ANN202
            return real(obj, Full(f) if hasattr(f, "write") else f, *args, **kwargs)

        torch.save = full_save
