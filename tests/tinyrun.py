"""Running the entry scripts on the tiny hand-made dataset of ``conftest.write_tiny_pnv``."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import lightning as L

from tinydata import REPO, TEST_REGIONS, VAL_REGIONS



def tiny_overrides(info: dict, tmp: Path, run_dir: Path | None = None, data_only: bool = False) -> list[str]:
    """Overrides that point ``data=oxford`` at the tiny dataset with small, fast settings
    (``data_only``: just the data and paths keys, for prepare.py / validate.py)."""
    prep = tmp / "prepared"
    out = [
        "data=oxford",
        f"data.root={info['root']}",
        f"data.image_root={info['image_root']}",
        f"data.prepared_dir={prep}",
        f"data.benchmark.index_path={prep}/lidar2image_ndx.pickle",
        "data.benchmark.drop_last_train_run=false",
        "data.benchmark.eval_runs=null",
        f"data.benchmark.test_regions={TEST_REGIONS}".replace(" ", ""),
        f"data.benchmark.val_regions={VAL_REGIONS}".replace(" ", ""),
        f"data.loader.num_points={info['num_points']}",
        "data.loader.max_points=null",
        "data.loader.val_batch_size=8",
        "data.loader.eval_batch_size=8",
        "data.loader.quantization_step=0.05",
        "trainer.enable_progress_bar=false",
        "trainer.enable_model_summary=false",
        "trainer.log_every_n_steps=1",
        f"paths.log_dir={tmp / 'logs'}",
        f"paths.data_dir={tmp / 'data'}",
        "threads=1",
    ]
    if data_only:
        out = [o for o in out if o.startswith(("data", "paths"))]
    if run_dir is not None:
        out.append(f"hydra.run.dir={run_dir}")
    return out


def run_script(script: str, overrides: list[str], timeout: float = 600, extra_env: dict | None = None) -> subprocess.CompletedProcess:
    """Run ``src/<script>`` with Hydra overrides; the tests directory is importable (test-only callbacks)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO / "tests"), env.get("PYTHONPATH", "")])
    env.setdefault("OMP_NUM_THREADS", "1")
    env.update(extra_env or {})
    return subprocess.run([sys.executable, str(REPO / "src" / script), *overrides], capture_output=True, text=True, timeout=timeout, env=env, cwd=REPO)


class KillAfterEpoch(L.Callback):
    """Test only: SIGKILL this process during the epoch after ``epoch`` (after its first batch), i.e.
    once epoch ``epoch`` and its checkpoints are complete and some later work is lost. A resumed fit (the
    run keeps its config, this callback included) is not killed."""

    def __init__(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def on_train_batch_end(self, trainer: L.Trainer, pl_module: L.LightningModule, outputs, batch, batch_idx: int) -> None:  # noqa: ANN001
        if trainer.current_epoch == self.epoch + 1 and batch_idx == 0 and trainer.ckpt_path is None:
            import signal

            os.kill(os.getpid(), signal.SIGKILL)
