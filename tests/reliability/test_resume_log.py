"""A resumed run appends to its own ``train.log``.

Before: ``train.py ckpt_path=<run>`` (the launch in a new directory, Hydra's default) logged the resumed
epochs and the test results only into the launch folder's ``train.log``; the run's own log stopped at the
epoch it was killed in. After: the run's ``train.log`` keeps its first lines and gets the resumed epochs.
"""

from __future__ import annotations

from pathlib import Path


from run_helpers import copy_run, ok, trained_here, unfinished_run
from tinyrun import tiny_overrides


def _epoch_lines(log: Path) -> list[str]:
    return [ln for ln in log.read_text().splitlines() if "epoch " in ln and ("train" in ln or "val" in ln)]


def test_a_resume_launched_elsewhere_appends_the_resumed_epochs_to_the_runs_train_log(tiny_pnv, work, tmp_path):
    run_dir = copy_run(unfinished_run(tiny_pnv, work), tmp_path / "run")
    log = run_dir / "train.log"
    before = log.read_text()
    assert "epoch 0" in before and "epoch 1" not in before  # killed during epoch 1
    launch = tmp_path / "launch"
    ok(trained_here("train.py", tiny_overrides(tiny_pnv, work, launch) + [f"ckpt_path={run_dir}"]))
    after = log.read_text()
    assert after.startswith(before)  # appended, not rewritten
    added = after[len(before) :]
    assert [ln for ln in added.splitlines() if "epoch 1" in ln], added[-3000:]
    # the launch folder's log (if it keeps one) holds nothing the run's lacks
    if (launch / "train.log").exists():
        assert set(_epoch_lines(launch / "train.log")) <= set(_epoch_lines(log))
