"""Helpers of the run-side reliability tests: short runs on the tiny dataset (finished, and killed after an
epoch), copies of them to change, and test-only callbacks for the training subprocess."""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
from pathlib import Path

import lightning as L

from tinydata import REPO
from tinyrun import once, run_hydra_main, run_script, tiny_overrides

HERE = Path(__file__).resolve().parent
# the training subprocess imports the test-only callbacks below
ENV = {"PYTHONPATH": os.pathsep.join([str(REPO / "tests"), str(HERE)])}


def run(script: str, overrides: list[str], timeout: float = 600) -> subprocess.CompletedProcess:
    return run_script(script, overrides, timeout=timeout, extra_env=ENV)


def refused_here(script: str, overrides: list[str]) -> subprocess.CompletedProcess:
    """A command refused at start, run in this process (``tinyrun.run_hydra_main``: exit code and messages as
    ``run``'s, without starting Python); a test that trains keeps ``run``."""
    return run_hydra_main(script, overrides)


def trained_here(script: str, overrides: list[str]) -> subprocess.CompletedProcess:
    """A training, resume or evaluation that runs in this process (``tinyrun.run_hydra_main``, ~8 CPU s less
    than ``run``), for tests of what it writes into the run directory; each command line keeps a ``run`` test
    (the resume's: test_run_resume.py), and a run killed or given a callback that patches torch stays a ``run``."""
    return run_hydra_main(script, overrides)


def ok(proc: subprocess.CompletedProcess) -> None:
    assert proc.returncode == 0, (
        f"exit {proc.returncode}\nSTDOUT:\n{proc.stdout[-3000:]}\nSTDERR:\n{proc.stderr[-6000:]}"
    )


def failed(proc: subprocess.CompletedProcess) -> str:
    """The output of a run that must have failed (non-zero exit, no traceback of an unexpected kind)."""
    assert proc.returncode not in (0, -9), f"exit {proc.returncode}\nSTDERR:\n{proc.stderr[-4000:]}"
    return proc.stdout + proc.stderr


def digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def tree_digest(root: Path) -> dict[str, str]:
    """sha256 of every file under ``root`` (relative path -> digest)."""
    return {str(p.relative_to(root)): digest(p) for p in sorted(root.rglob("*")) if p.is_file()}


def common(info: dict, work: Path) -> list[str]:
    """Tiny-run overrides shared by a run and its resume (the data is prepared once under ``work``)."""
    return tiny_overrides(info, work) + [
        "trainer.max_epochs=2",
        "scheduler.milestones=[1]",
        "seed=7",
        "loss.margin=0.3",
    ]


def prepare_work(info: dict, work: Path) -> None:
    """``work`` with the tiny data prepared, before two workers train into it at once (in this process)."""
    work.mkdir()
    ok(run_hydra_main("prepare.py", tiny_overrides(info, work, work / "prepare_run", data_only=True)))


def unfinished_run(info: dict, work: Path) -> Path:
    """A run of 2 epochs killed during its second epoch (epoch 0 and its checkpoints complete), built once
    per session under ``work`` (``tinyrun.once``); copy it before changing it."""

    def build(run_dir: Path) -> None:
        proc = run(
            "train.py",
            common(info, work)
            + [
                f"hydra.run.dir={run_dir}",
                "+callbacks.kill._target_=tinyrun.KillAfterEpoch",
                "+callbacks.kill.epoch=0",
                "+callbacks.effective._target_=run_helpers.RecordEffectiveConfig",
            ],
        )
        assert proc.returncode == -9, proc.stderr[-3000:]
        assert (run_dir / "checkpoints" / "last.ckpt").is_file() and not (run_dir / "results.json").exists()

    return once(work, "unfinished", build)


def finished_run(info: dict, work: Path) -> Path:
    """A finished 1-epoch run (results.json, finished.json), built once per session under ``work``
    (``tinyrun.once``); copy it before changing it."""
    return once(
        work,
        "finished",
        lambda run_dir: ok(
            run("train.py", tiny_overrides(info, work) + ["trainer.max_epochs=1", f"hydra.run.dir={run_dir}"])
        ),
    )


def copy_run(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    return dst


class TruncateCheckpointWrites(L.Callback):
    """Test only: every torch.save in this process writes half of its bytes (a disk that silently
    truncates), as a full disk or a broken network file system can."""

    def setup(self, trainer: L.Trainer, pl_module: L.LightningModule, stage: str) -> None:
        import io

        import torch

        real = torch.save

        def truncating_save(obj, f, *args, **kwargs):  # noqa: ANN001, ANN202
            buf = io.BytesIO()
            real(obj, buf, *args, **kwargs)
            data = buf.getvalue()[: len(buf.getvalue()) // 2]
            if hasattr(f, "write"):
                f.write(data)
            else:
                Path(f).write_bytes(data)

        torch.save = truncating_save


class RecordEffectiveConfig(L.Callback):
    """Test only: at every fit start, appends what the fit really runs with (loss margin, global seed,
    epochs) to ``<run dir>/effective.jsonl``."""

    def on_fit_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        import json

        row = {
            "margin": pl_module.loss.head.margin,
            "seed": int(os.environ.get("PL_GLOBAL_SEED", "-1")),
            "max_epochs": trainer.max_epochs,
            "resumed": trainer.ckpt_path is not None,
        }
        with open(Path(trainer.default_root_dir) / "effective.jsonl", "a") as f:
            f.write(json.dumps(row) + "\n")


def effective(run_dir: Path) -> list[dict]:
    """The rows of ``effective.jsonl`` (one per fit of the run)."""
    import json

    return [json.loads(line) for line in (run_dir / "effective.jsonl").read_text().splitlines()]
