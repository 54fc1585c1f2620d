"""The MinkLoc3Dv2 configs train end to end (fast_dev_run on the tiny dataset), and the staged backward
in the LightningModule (manual optimisation) keeps the learning-rate schedule of automatic optimisation."""

from __future__ import annotations

import json

import pytest
import torch

from tinyrun import run_hydra_main, run_script, tiny_overrides


def _ok(proc) -> None:  # noqa: ANN001
    assert proc.returncode == 0, (
        f"exit {proc.returncode}\nSTDOUT:\n{proc.stdout[-3000:]}\nSTDERR:\n{proc.stderr[-6000:]}"
    )


@pytest.mark.parametrize(
    "overrides",
    [
        # the tiny batches (~10 elements) are split in chunks of 4 so that the staged backward runs on several chunks
        ["experiment=minkloc3dv2", "module.batch_split_size=4"],
        ["experiment=minklocpp_v2", "module.batch_split_size=4"],
        ["loss=truncated_smoothap"],
        # the staged backward with the triplet loss (issue 15: the paper's batch of 160 on a small GPU)
        ["cloud_backbone=minkloc3dv2", "module.batch_split_size=4"],
    ],
    ids=["minkloc3dv2", "minklocpp_v2", "truncated_smoothap", "v2_backbone_triplet_staged"],
)
def test_fast_dev_run(tiny_pnv, tmp_path, overrides):
    run = tmp_path / "run"
    proc = run_script("train.py", tiny_overrides(tiny_pnv, tmp_path, run) + ["debug=fast_dev_run"] + overrides)
    _ok(proc)
    res = json.loads((run / "results.json").read_text())
    heads = {"cloud"} if "minkloc3dv2" in overrides[0] and "experiment" in overrides[0] else {"fused", "cloud", "image"}
    assert (
        heads <= set(res) and "descriptor    AR@1" in proc.stdout
    )  # fast_dev_run evaluates part of the set: no AR@1 value


def test_staged_backward_keeps_the_epoch_schedule(tiny_pnv, tmp_path):
    """Manual optimisation: the LR drops x0.1 at the milestone as in automatic optimisation, and the
    checkpoint holds the stepped schedule and the optimiser state."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    run = tmp_path / "run"
    proc = run_script(
        "train.py",
        tiny_overrides(tiny_pnv, tmp_path, run)
        + [
            "trainer.max_epochs=2",
            "scheduler.milestones=[1]",
            "module.batch_split_size=4",
            "loss=truncated_smoothap",
            "+trainer.limit_train_batches=2",
            "test=false",
        ],
    )
    _ok(proc)
    ea = EventAccumulator(str(run / "tensorboard"))
    ea.Reload()
    lr = [e.value for e in ea.Scalars("lr-Adam/default")]
    assert lr == pytest.approx([3e-3, 3e-4])  # preset=cpu's 3e-3, x0.1 after epoch 0
    assert len(ea.Scalars("train/loss")) == 4 and "train/epoch_active_fraction_cloud" in ea.Tags()["scalars"]
    ckpt = torch.load(run / "checkpoints" / "last.ckpt", weights_only=True)
    assert ckpt["global_step"] == 4 and ckpt["lr_schedulers"][0]["last_epoch"] == 2
    assert ckpt["optimizer_states"][0]["state"]  # Adam moments: the optimiser stepped


def test_a_cloud_backbone_without_a_cloud_branch_is_refused(tiny_pnv, tmp_path):
    proc = run_hydra_main(
        "train.py", tiny_overrides(tiny_pnv, tmp_path) + ["modality=image", "cloud_backbone=minkloc3dv2"]
    )
    assert proc.returncode != 0 and "cloud_backbone=minkloc3dv2 has no effect" in proc.stderr
