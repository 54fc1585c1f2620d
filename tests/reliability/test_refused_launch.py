"""A refused launch leaves the run directory byte for byte as it was. Before: Hydra wrote ``.hydra/*`` (and
opened ``train.log``) before the task ran, so ``train.py hydra.run.dir=<finished run> seed=99 loss.alpha=0.1``
was refused but the run was then recorded, and reported, as seed 99 / alpha 0.1; the same for a live run,
for a resume launched into its own run directory, and for two sweeps sharing a sweep directory. Now every
refusal is decided before anything is written (minklocpp/tasks/launch.py: ``hydra.output_subdir: null``,
the task writes Hydra's files once its checks passed)."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from minklocpp.run_dir import RunDir
from run_helpers import copy_run, failed, refused_here, tree_digest
from tinyrun import tiny_overrides


@pytest.fixture
def live_pid():
    proc = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(300)"])
    yield proc.pid
    proc.kill()
    proc.wait()


def _seed(run_dir: Path) -> int:
    return yaml.safe_load((run_dir / ".hydra" / "config.yaml").read_text())["seed"]


def test_a_new_run_into_a_finished_run_is_refused_and_the_run_not_relabelled(tiny_pnv, work, trained, tmp_path):
    run_dir = copy_run(trained, tmp_path / "run")
    before = tree_digest(run_dir)
    proc = refused_here(
        "train.py", tiny_overrides(tiny_pnv, work, run_dir) + ["trainer.max_epochs=1", "seed=99", "loss.alpha=0.1"]
    )
    out = failed(proc)
    assert proc.returncode == 1 and f"hydra.run.dir={run_dir} already holds a run (results.json, finished.json" in out
    assert tree_digest(run_dir) == before and _seed(run_dir) == 42  # .hydra/config.yaml and train.log included


def test_a_new_run_into_a_live_run_is_refused_and_the_run_not_relabelled(tiny_pnv, work, trained, tmp_path, live_pid):
    run_dir = copy_run(trained, tmp_path / "run")
    (run_dir / RunDir.LOCK).write_text(json.dumps({"pid": live_pid, "host": socket.gethostname()}))
    before = tree_digest(run_dir)
    proc = refused_here("train.py", tiny_overrides(tiny_pnv, work, run_dir) + ["trainer.max_epochs=1", "seed=99"])
    out = failed(proc)
    assert proc.returncode == 1 and f"run directory {run_dir} is in use by process {live_pid}" in out
    assert tree_digest(run_dir) == before  # the holder's lock too


def test_a_refused_resume_launched_into_its_own_run_directory_changes_nothing(tiny_pnv, work, trained, tmp_path):
    """``ckpt_path=<run> hydra.run.dir=<run>`` with a changed seed: refused with the diff, and Hydra's files of the
    refused command line are not written over the run's."""
    run_dir = copy_run(trained, tmp_path / "run")
    for name in ("results.json", "finished.json"):  # an unfinished run, as a kill leaves it
        (run_dir / name).unlink()
    before = tree_digest(run_dir)
    proc = refused_here("train.py", tiny_overrides(tiny_pnv, work, run_dir) + [f"ckpt_path={run_dir}", "seed=99"])
    out = failed(proc)
    assert proc.returncode == 1 and "seed: 42 -> 99" in out and str(run_dir) in out
    assert tree_digest(run_dir) == before and _seed(run_dir) == 42


def test_a_second_sweep_in_the_same_sweep_directory_leaves_the_first_sweeps_runs(
    tiny_pnv, work, trained, tmp_path, live_pid
):
    """Job 0 of the first sweep finished, job 1 still runs; the second sweep's jobs 0 and 1 are both refused."""
    sweep = tmp_path / "multirun"
    copy_run(trained, sweep / "0")
    copy_run(trained, sweep / "1")
    for name in ("results.json", "finished.json"):
        (sweep / "1" / name).unlink()
    (sweep / "1" / RunDir.LOCK).write_text(json.dumps({"pid": live_pid, "host": socket.gethostname()}))
    before = {job: tree_digest(sweep / job) for job in ("0", "1")}
    proc = refused_here(
        "train.py",
        ["-m"]
        + tiny_overrides(tiny_pnv, work)  # in-process: both jobs are refused at start
        + ["trainer.max_epochs=1", f"hydra.sweep.dir={sweep}", "seed=2,3"],
    )
    out = failed(proc)
    assert proc.returncode == 1
    # Hydra prints the first failed job's error; the second job's refusal shows in its unchanged directory
    assert f"hydra.sweep.dir/hydra.sweep.subdir={sweep / '0'} already holds a run" in out
    assert {job: tree_digest(sweep / job) for job in ("0", "1")} == before
    assert _seed(sweep / "0") == _seed(sweep / "1") == 42


def test_the_log_file_is_written_only_once_its_run_directory_is_claimed(tmp_path):
    import logging

    from minklocpp.tasks.launch import Launch, RunLogHandler

    log_file = tmp_path / "run" / "train.log"
    log_file.parent.mkdir()
    handler = RunLogHandler(str(log_file))
    handler.setFormatter(logging.Formatter("%(message)s"))
    handler.handle(logging.makeLogRecord({"msg": "before the checks", "levelno": logging.INFO}))
    assert not log_file.exists()  # a launch refused now leaves no log file behind
    Launch(tmp_path / "run", "training run").claim()
    handler.handle(logging.makeLogRecord({"msg": "epoch 0", "levelno": logging.INFO}))
    handler.close()
    assert log_file.read_text().splitlines() == ["before the checks", "epoch 0"]
