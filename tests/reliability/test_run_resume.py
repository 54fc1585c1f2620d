"""A run's config is the run's: resume rebuilds from <run>/.hydra/config.yaml, refuses overrides that
would change it (unless allowed, then recorded), never resumes a finished run, survives a moved run
directory, and a changed architecture gives a readable error."""

from __future__ import annotations

import json
import os
import shutil

import yaml

from run_helpers import (
    common,
    copy_run,
    digest,
    effective,
    failed,
    finished_run,
    ok,
    refused_here,
    trained_here,
    run,
    tree_digest,
    unfinished_run,
)
from tinyrun import tiny_overrides


def test_resume_with_a_changed_value_is_refused_with_a_diff(tiny_pnv, work, tmp_path):
    run_dir = copy_run(unfinished_run(tiny_pnv, work), tmp_path / "run")
    before = tree_digest(run_dir)
    proc = refused_here(
        "train.py",
        common(tiny_pnv, work)
        + [
            f"hydra.run.dir={tmp_path / 'launch'}",
            f"ckpt_path={run_dir}",
            "loss.margin=0.5",
            "seed=8",
            "data.loader.quantization_step=0.07",
        ],
    )
    out = failed(proc)
    assert "loss.margin: 0.3 -> 0.5" in out and "seed: 7 -> 8" in out and "resume_allow_overrides=true" in out
    assert "data.loader.quantization_step: 0.05 -> 0.07" in out  # the voxel size of the example
    assert tree_digest(run_dir) == before  # nothing in the run changed: no epoch ran, no file was written


def test_resume_without_overrides_runs_the_runs_own_config(tiny_pnv, work, tmp_path):
    """Only the data overrides and ckpt_path: the run's seed=7 and loss.margin=0.3 (not the defaults 42 / 0.2).
    The resume's command line, as a command; the other resumes here run in-process."""
    run_dir = copy_run(unfinished_run(tiny_pnv, work), tmp_path / "run")
    config_before = digest(run_dir / ".hydra" / "config.yaml")
    ok(run("train.py", tiny_overrides(tiny_pnv, work, tmp_path / "launch") + [f"ckpt_path={run_dir}"]))
    first, resumed = effective(run_dir)
    assert resumed == {"margin": 0.3, "seed": 7, "max_epochs": 2, "resumed": True} and first["resumed"] is False
    assert json.loads((run_dir / "results.json").read_text())["fused"]["num_queries"] > 0
    assert digest(run_dir / ".hydra" / "config.yaml") == config_before
    assert not (run_dir / "resume_overrides.yaml").exists()


def test_allowed_overrides_are_applied_and_recorded(tiny_pnv, work, tmp_path):
    run_dir = copy_run(unfinished_run(tiny_pnv, work), tmp_path / "run")
    ok(
        trained_here(
            "train.py",
            common(tiny_pnv, work)
            + [
                f"hydra.run.dir={tmp_path / 'launch'}",
                f"ckpt_path={run_dir}",
                "resume_allow_overrides=true",
                "loss.margin=0.4",
            ],
        )
    )
    record = yaml.safe_load((run_dir / "resume_overrides.yaml").read_text())
    assert (
        record[-1]["changes"] == {"loss.margin": {"old": 0.3, "new": 0.4}}
        and "loss.margin=0.4" in record[-1]["overrides"]
    )
    assert yaml.safe_load((run_dir / ".hydra" / "config.yaml").read_text())["loss"]["margin"] == 0.4
    assert yaml.safe_load((run_dir / ".hydra" / "config.initial.yaml").read_text())["loss"]["margin"] == 0.3
    assert (
        effective(run_dir)[-1] == {"margin": 0.4, "seed": 7, "max_epochs": 2, "resumed": True}
        and (run_dir / "results.json").is_file()
    )


def test_a_changed_architecture_gives_a_readable_error_not_a_state_dict_error(tiny_pnv, work, tmp_path):
    run_dir = copy_run(unfinished_run(tiny_pnv, work), tmp_path / "run")
    config_before = digest(run_dir / ".hydra" / "config.yaml")
    # refused before the trainer is built (tasks/train.py: check_weights_fit): in this process
    proc = refused_here(
        "train.py",
        common(tiny_pnv, work)
        + [
            f"hydra.run.dir={tmp_path / 'launch'}",
            f"ckpt_path={run_dir}",
            "resume_allow_overrides=true",
            "model.cloud_dim=64",
        ],
    )
    out = failed(proc)
    assert "does not fit the model of this config" in out and "model.cloud_dim" in out
    assert "size mismatch" not in out and "Error(s) in loading state_dict" not in out
    # the refused change was not recorded
    assert (
        digest(run_dir / ".hydra" / "config.yaml") == config_before and not (run_dir / "resume_overrides.yaml").exists()
    )


def test_last_resumes_the_newest_unfinished_run_and_never_a_finished_one(tiny_pnv, work, tmp_path):
    logs = tmp_path / "logs"
    unfinished = copy_run(unfinished_run(tiny_pnv, work), logs / "train" / "runs" / "2020-01-01_00-00-00")
    finished = copy_run(finished_run(tiny_pnv, work), logs / "train" / "runs" / "2020-01-02_00-00-00")
    os.utime(unfinished / "checkpoints" / "last.ckpt", (1_000_000_000, 1_000_000_000))  # the finished run is newer
    results_before = digest(finished / "results.json")
    ov = [o for o in common(tiny_pnv, work) if not o.startswith("paths.log_dir")] + [
        f"paths.log_dir={logs}",
        f"hydra.run.dir={tmp_path / 'launch'}",
    ]
    ok(trained_here("train.py", ov + ["ckpt_path=last"]))
    assert (unfinished / "results.json").is_file() and digest(finished / "results.json") == results_before
    # now every run is finished: `last` finds nothing to resume and changes nothing
    before = tree_digest(logs)
    out = failed(refused_here("train.py", ov + ["ckpt_path=last"]))
    assert "no unfinished run" in out and "2 finished run(s) skipped" in out
    assert tree_digest(logs) == before


def test_a_finished_run_dir_is_not_resumed(tiny_pnv, work, tmp_path):
    run_dir = copy_run(finished_run(tiny_pnv, work), tmp_path / "run")
    before = tree_digest(run_dir)
    out = failed(
        refused_here("train.py", tiny_overrides(tiny_pnv, work, tmp_path / "launch") + [f"ckpt_path={run_dir}"])
    )
    assert f"the run {run_dir.resolve()} is finished (results.json)" in out
    assert tree_digest(run_dir) == before


def test_a_new_run_never_writes_into_a_finished_run_dir(tiny_pnv, work, tmp_path):
    run_dir = copy_run(finished_run(tiny_pnv, work), tmp_path / "run")
    before = tree_digest(run_dir)
    out = failed(refused_here("train.py", tiny_overrides(tiny_pnv, work, run_dir) + ["trainer.max_epochs=1"]))
    assert f"hydra.run.dir={run_dir} already holds a run" in out
    assert {k: v for k, v in tree_digest(run_dir).items() if not k.startswith(".hydra") and k != "train.log"} == {
        k: v for k, v in before.items() if not k.startswith(".hydra") and k != "train.log"
    }


def test_a_moved_run_dir_resumes_tests_and_names_its_checkpoint_relative(tiny_pnv, work, tmp_path):
    moved = tmp_path / "elsewhere" / "run"
    shutil.copytree(unfinished_run(tiny_pnv, work), tmp_path / "original")
    shutil.move(str(tmp_path / "original"), str(moved))
    ok(trained_here("train.py", tiny_overrides(tiny_pnv, work, tmp_path / "launch") + [f"ckpt_path={moved}"]))
    res = json.loads((moved / "results.json").read_text())
    assert not os.path.isabs(res["checkpoint"]) and (moved / res["checkpoint"]).is_file()
    assert res["checkpoint"].startswith("checkpoints/epoch") and "val_ar1_" in res["checkpoint"]
