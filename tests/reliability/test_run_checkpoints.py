"""Checkpoint writes are verified and their names and paths read unambiguously: an unwritable
checkpoints/ fails before training, a write that does not load back stops training naming the file,
names separate the score, a run without validation is named by epoch, paths inside are relative, and a
run-dir evaluation survives a damaged last.ckpt."""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

import pytest
import torch

from minklocpp.checkpoints import safe_load, score_from_name, selected_in_run
from minklocpp.run_dir import RunDir
from minklocpp.io import write_marker
from run_helpers import copy_run, failed, finished_run, ok, refused_here, run, trained_here
from tinyrun import tiny_overrides


def test_an_unwritable_checkpoint_dir_fails_before_any_training(tiny_pnv, tmp_path):
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    write_marker(run_dir, "training run", 1)  # a run directory of the suite's (any other folder is refused first)
    (run_dir / "checkpoints").write_text("a file where the checkpoints directory should be")
    out = failed(refused_here("train.py", tiny_overrides(tiny_pnv, tmp_path, run_dir) + ["trainer.max_epochs=1"]))
    assert f"checkpoint directory {run_dir / 'checkpoints'} is not writable" in out and "nothing was trained" in out
    # it failed before the data was prepared or any epoch ran
    assert not (tmp_path / "prepared").exists() and not (run_dir / "tensorboard").exists()


def test_a_checkpoint_that_does_not_load_back_stops_training_naming_the_file(tiny_pnv, tmp_path):
    run_dir = tmp_path / "run"
    out = failed(
        run(
            "train.py",
            tiny_overrides(tiny_pnv, tmp_path, run_dir)
            + ["trainer.max_epochs=2", "+callbacks.truncate._target_=run_helpers.TruncateCheckpointWrites"],
        )
    )
    assert re.search(
        rf"checkpoint {re.escape(str(run_dir / 'checkpoints'))}/epoch000-val_ar1_[0-9.]+\.ckpt does not load back", out
    ), out[-3000:]
    assert "epoch 1:" not in out  # the second epoch never ran
    assert not (run_dir / "results.json").exists()
    assert not list((run_dir / "checkpoints").glob("*.ckpt")) and not list((run_dir / "checkpoints").glob(".*.tmp"))


def test_checkpoint_names_keep_the_score_apart_and_paths_inside_are_relative(tiny_pnv, work):
    run_dir = finished_run(tiny_pnv, work)
    (best,) = [p for p in (run_dir / "checkpoints").glob("*.ckpt") if p.name != "last.ckpt"]
    assert re.fullmatch(r"epoch000-val_ar1_\d+\.\d\d\.ckpt", best.name)
    selection = json.loads((run_dir / RunDir.SELECTION).read_text())
    assert selection["selected"] == best.name and score_from_name(best.name) == pytest.approx(
        selection["score"], abs=0.005
    )
    assert (
        score_from_name("epoch003-val_ar1_11.29.ckpt") == 11.29
        and score_from_name("epoch003-val_ar111.29.ckpt") is None
    )
    raw = torch.load(run_dir / "checkpoints" / "last.ckpt", weights_only=True, mmap=True)
    for key, state in raw["callbacks"].items():
        if key.startswith("ModelCheckpoint"):
            paths = [state["dirpath"], state["best_model_path"], *state["best_k_models"]]
            assert not any(os.path.isabs(p) for p in paths if p), paths
    assert json.loads((run_dir / "results.json").read_text())["checkpoint"] == f"checkpoints/{best.name}"


def test_a_run_without_validation_is_named_by_epoch_not_by_a_zero_score(tiny_pnv, tmp_path):
    run_dir = tmp_path / "run"
    ok(
        trained_here(
            "train.py",
            tiny_overrides(tiny_pnv, tmp_path, run_dir)
            + ["trainer.max_epochs=1", "callbacks.checkpoint.monitor=null", "test=false"],
        )
    )
    names = sorted(p.name for p in (run_dir / "checkpoints").glob("*.ckpt"))
    assert names == ["epoch000.ckpt", "last.ckpt"]
    assert json.loads((run_dir / "finished.json").read_text())["stage"] == "fit"


@pytest.mark.parametrize("sidecar", [True, False], ids=["with_selection_json", "names_only"])
def test_eval_of_a_run_dir_uses_the_selected_checkpoint_when_last_ckpt_is_truncated(tiny_pnv, work, tmp_path, sidecar):
    run_dir = copy_run(finished_run(tiny_pnv, work), tmp_path / "run")
    (best,) = [p.name for p in (run_dir / "checkpoints").glob("*.ckpt") if p.name != "last.ckpt"]
    last = run_dir / "checkpoints" / "last.ckpt"
    last.write_bytes(last.read_bytes()[:1000])
    if not sidecar:
        (run_dir / RunDir.SELECTION).unlink()
    assert selected_in_run(run_dir).name == best
    out_dir = tmp_path / "eval"
    ok(trained_here("eval.py", tiny_overrides(tiny_pnv, work, out_dir) + [f"ckpt_path={run_dir}"]))
    assert Path(json.loads((out_dir / "results.json").read_text())["checkpoint"]).name == best
    with pytest.raises(Exception, match="unreadable checkpoint"):
        safe_load(last)
