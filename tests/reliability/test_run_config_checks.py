"""Config checks before any work, naming the full key: corruption names before the clean test, loader
and loss values, a pooling choice for a branch the modality does not use, loss weights for a head the
model does not have."""

from __future__ import annotations

from pathlib import Path


from run_helpers import failed, finished_run, refused_here
from tinyrun import tiny_overrides


def _train_fails_at_start(tiny_pnv: dict, tmp_path: Path, overrides: list[str]) -> str:
    run_dir = tmp_path / "run"
    out = failed(
        refused_here("train.py", tiny_overrides(tiny_pnv, tmp_path, run_dir) + ["trainer.max_epochs=1", *overrides])
    )
    # before any work: no data prepared, no checkpoint directory, no logs of an epoch
    assert (
        not (tmp_path / "prepared").exists()
        and not (run_dir / "checkpoints").exists()
        and not (run_dir / "tensorboard").exists()
    )
    return out


def test_unknown_corruptions_are_refused_before_the_clean_test(tiny_pnv, work, tmp_path):
    run_dir = finished_run(tiny_pnv, work)
    out_dir = tmp_path / "eval"
    out = failed(
        refused_here(
            "eval.py",
            tiny_overrides(tiny_pnv, work, out_dir) + [f"ckpt_path={run_dir}", "eval.corruptions=[image_dark,bogus]"],
        )
    )
    assert "eval.corruptions: unknown ['bogus']" in out and "image_missing" in out
    assert not (out_dir / "results.json").exists() and not (out_dir / "descriptors.npz").exists()
    assert "Test metric" not in out


def test_a_loader_value_is_named_by_its_full_key(tiny_pnv, tmp_path):
    out = _train_fails_at_start(tiny_pnv, tmp_path, ["data.loader.batch_size=2"])
    assert "data.loader.batch_size must be >= 4, got 2" in out and "data.batch_size" not in out


def test_a_non_numeric_loss_weight_is_named_by_its_full_key(tiny_pnv, tmp_path):
    out = _train_fails_at_start(tiny_pnv, tmp_path, ["loss.alpha=abc"])
    assert "loss.alpha must be a number, got 'abc'" in out


def test_a_pooling_choice_for_an_unused_branch_is_refused(tiny_pnv, tmp_path):
    out = _train_fails_at_start(tiny_pnv, tmp_path, ["modality=image", "cloud_pooling=netvlad"])
    assert "cloud_pooling=netvlad has no effect: the model of modality=image has no cloud branch" in out


def test_loss_weights_for_a_missing_head_are_refused_at_start(tiny_pnv, tmp_path):
    out = _train_fails_at_start(tiny_pnv, tmp_path, ["modality=cloud", "loss.alpha=0.5"])
    assert (
        "loss.alpha=0.5, loss.beta=0 give the fused head the weight 0.5, but modality=cloud has no fused descriptor"
        in out
    )
    assert "loss.alpha=1 loss.beta=0" in out
