"""An Optuna sweep killed with -9 and restarted at once gets its dead trial back.

Before: the restart counted the killed trial (RUNNING, heartbeat seconds old) as running elsewhere for up
to 300 s, ran one trial too few, exited 0 and left a RUNNING zombie. After: the trial records its worker
process; the restart finds that process ended and marks the trial FAIL at once, so the requested number of
trials completes and none stays RUNNING. A trial of another host is judged by its heartbeat within one
heartbeat interval (plus a quarter for the write).
"""

from __future__ import annotations

import threading
import time

import optuna
import pytest
from optuna.trial import TrialState

from run_helpers import ok, run
from tinyrun import tiny_overrides

STUDY = "minklocpp_loss_weights"


def test_a_sweep_killed_with_minus_9_and_restarted_at_once_completes_every_trial(tiny_pnv, tmp_path):
    from hydra_plugins.minklocpp_study.resumable_optuna import FAIL_REASON

    db = tmp_path / "study.db"
    storage = f"sqlite:///{db}"
    marker = tmp_path / "killed_once"
    command = tiny_overrides(tiny_pnv, tmp_path) + [
        "hparams_search=loss_weights",
        "debug=fast_dev_run",
        f"hydra.sweeper.storage={storage}",
        f"hydra.sweep.dir={tmp_path / 'sweep'}",
        "hydra.sweeper.n_trials=1",
        "+callbacks.kill._target_=fault_helpers.KillOnce",
        f"+callbacks.kill.marker={marker}",
    ]
    first = run("train.py", command, timeout=900)
    assert first.returncode == -9 and marker.is_file(), first.stderr[-3000:]
    (zombie,) = optuna.load_study(study_name=STUDY, storage=storage).trials
    assert zombie.state == TrialState.RUNNING  # what the kill left

    t0 = time.monotonic()
    again = run("train.py", command, timeout=900)  # at once: the heartbeat is seconds old
    ok(again)
    trials = optuna.load_study(study_name=STUDY, storage=storage).trials
    assert [t.state for t in trials] == [TrialState.FAIL, TrialState.COMPLETE]  # n_trials=1 complete
    assert (
        trials[0].system_attrs[FAIL_REASON] == f"stale: its worker (pid {marker.read_text()} on host "
        f"{trials[0].system_attrs['minklocpp:worker']['host']}) has ended"
    )
    assert "1 failed; n_trials=1 in total: 1 to run here" in again.stdout + again.stderr
    # it did not wait for the heartbeat to age (the default interval is 30 s)
    assert "waiting up to" not in again.stdout + again.stderr, time.monotonic() - t0


def _beating(storage, trial_id: int, stop: threading.Event, every_s: float) -> None:  # noqa: ANN001
    while not stop.wait(every_s):
        storage.set_trial_system_attr(trial_id, "minklocpp:heartbeat", time.time())


def test_a_trial_of_another_host_is_judged_by_its_heartbeat_within_one_window(tmp_path):
    from hydra_plugins.minklocpp_study.resumable_optuna import (
        FAIL_REASON,
        HEARTBEAT,
        WORKER,
        fail_stale_trials,
        stale_window,
    )
    from minklocpp.io import process_identity

    assert stale_window(30) == 37.5
    study = optuna.create_study(storage=f"sqlite:///{tmp_path / 's.db'}")
    elsewhere = {**process_identity(), "host": "another-host"}
    live, dead = study.ask(), study.ask()
    for t in (live, dead):
        study._storage.set_trial_system_attr(t._trial_id, WORKER, elsewhere)
        study._storage.set_trial_system_attr(t._trial_id, HEARTBEAT, time.time())
    stop = threading.Event()
    beater = threading.Thread(target=_beating, args=(study._storage, live._trial_id, stop, 0.2))
    beater.start()
    try:
        t0 = time.monotonic()
        assert fail_stale_trials(study, stale_after_s=stale_window(0.8), wait=True, poll_s=0.05) == [dead.number]
        waited = time.monotonic() - t0
    finally:
        stop.set()
        beater.join()
    assert waited <= stale_window(0.8) + 0.5
    states = {t.number: t.state for t in study.trials}
    assert states == {live.number: TrialState.RUNNING, dead.number: TrialState.FAIL}
    assert study.trials[dead.number].system_attrs[FAIL_REASON].startswith("stale: no heartbeat for 1.")
    # without waiting, a fresh heartbeat of another host counts as alive, and this host's ended worker as dead
    gone = study.ask()
    study._storage.set_trial_system_attr(gone._trial_id, WORKER, {**process_identity(), "pid": 2**22 + 1, "start": 1})
    assert fail_stale_trials(study, stale_after_s=3600) == [gone.number]


@pytest.mark.parametrize("interval", [0, -1])
def test_the_heartbeat_interval_must_be_positive(interval):
    from hydra_plugins.minklocpp_study.resumable_optuna import _ResumableImpl

    with pytest.raises(ValueError, match=rf"hydra.sweeper.heartbeat_interval_s must be > 0, got {interval}"):
        _ResumableImpl(None, "maximize", None, None, 2, 1, 0.0, None, None, None, heartbeat_interval_s=interval)
