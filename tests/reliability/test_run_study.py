"""Studies that resume: a dead worker's RUNNING trial is marked failed at start, a restart proposes new
points (the sampler seed follows the trial number), and n_trials is the study's total."""

from __future__ import annotations

import time
from pathlib import Path

import optuna
from optuna.trial import TrialState

from run_helpers import ok, run
from tinyrun import tiny_overrides

STUDY = "minklocpp_loss_weights"


def _sweep(tiny_pnv: dict, tmp_path: Path, db: Path, n_trials: int, name: str) -> None:
    ok(
        run(
            "train.py",
            tiny_overrides(tiny_pnv, tmp_path)
            + [
                "hparams_search=loss_weights",
                "debug=fast_dev_run",
                f"hydra.sweeper.storage=sqlite:///{db}",
                f"hydra.sweep.dir={tmp_path / name}",
                f"hydra.sweeper.n_trials={n_trials}",
                # the "alive" trial's single heartbeat must outlive the test however slow the machine is (its worker,
                # this test process, is alive on this host, which the sweeper checks first)
                "hydra.sweeper.heartbeat_interval_s=7200",
            ],
            timeout=900,
        )
    )


def test_stale_trials_fail_new_points_are_proposed_and_n_trials_is_the_total(tiny_pnv, tmp_path):
    from hydra_plugins.minklocpp_study.resumable_optuna import HEARTBEAT, SEED, WORKER
    from minklocpp.io import process_identity

    db = tmp_path / "study.db"
    storage = f"sqlite:///{db}"
    study = optuna.create_study(study_name=STUDY, storage=storage, direction="maximize")
    dead = study.ask()  # a worker that died a day ago
    study._storage.set_trial_system_attr(dead._trial_id, HEARTBEAT, time.time() - 86400)
    alive = study.ask()  # a worker that is still running (fresh heartbeat)
    study._storage.set_trial_system_attr(alive._trial_id, HEARTBEAT, time.time())
    study._storage.set_trial_system_attr(alive._trial_id, WORKER, process_identity())

    _sweep(tiny_pnv, tmp_path, db, n_trials=3, name="first")
    trials = optuna.load_study(study_name=STUDY, storage=storage).trials
    assert (
        trials[dead.number].state == TrialState.FAIL
        and "stale" in trials[dead.number].system_attrs["minklocpp:fail_reason"]
    )
    assert trials[alive.number].state == TrialState.RUNNING
    done = [t for t in trials if t.state == TrialState.COMPLETE]
    assert len(done) == 2  # 3 in total: the live trial elsewhere counts, the dead one does not

    # the same command again (same sweep directory) with a larger total continues the study by the
    # difference, in new job directories: the first runs' results stay
    first_results = {p: p.read_bytes() for p in sorted((tmp_path / "first").glob("*/results.json"))}
    assert len(first_results) == 2
    _sweep(tiny_pnv, tmp_path, db, n_trials=4, name="first")
    assert {p: p.read_bytes() for p in first_results} == first_results
    assert len(list((tmp_path / "first").glob("*/results.json"))) == 3
    trials = optuna.load_study(study_name=STUDY, storage=storage).trials
    done = [t for t in trials if t.state == TrialState.COMPLETE]
    assert len(done) == 3 and len(trials) == 5
    assert [t.system_attrs[SEED] for t in done] == [42 + t.number for t in done]
    alphas = [t.params["loss.alpha"] for t in done]
    assert len(set(alphas)) == len(alphas), alphas  # a restart does not re-propose earlier points

    # a study that has its total runs nothing more
    _sweep(tiny_pnv, tmp_path, db, n_trials=4, name="third")
    assert len(optuna.load_study(study_name=STUDY, storage=storage).trials) == 5


def test_fail_stale_trials_uses_the_start_time_without_a_heartbeat(tmp_path):
    from hydra_plugins.minklocpp_study.resumable_optuna import fail_stale_trials

    study = optuna.create_study(storage=f"sqlite:///{tmp_path / 's.db'}")
    t = study.ask()
    assert fail_stale_trials(study, stale_after_s=300, now=time.time() + 60) == []
    assert fail_stale_trials(study, stale_after_s=300, now=time.time() + 600) == [t.number]
    assert study.trials[0].state == TrialState.FAIL


def test_heartbeat_survives_a_transient_storage_error_and_an_interrupted_worker_fails_its_trials():
    from hydra_plugins.minklocpp_study.resumable_optuna import FAIL_REASON, _Heartbeat

    study = optuna.create_study()
    trial = study.ask()
    storage = study._storage
    hb = _Heartbeat(storage, 60.0)
    real = storage.set_trial_system_attr
    calls = {"n": 0}

    def flaky(trial_id, key, value):  # noqa: ANN001, ANN202 - the first write fails like a locked database
        calls["n"] += 1
        if calls["n"] == 1:
            raise RuntimeError("database is locked")
        return real(trial_id, key, value)

    storage.set_trial_system_attr = flaky
    hb.add(trial._trial_id)
    assert trial._trial_id in hb.trial_ids  # still beating: the trial is RUNNING
    storage.set_trial_system_attr = real
    hb.beat(trial._trial_id)
    assert storage.get_trial(trial._trial_id).system_attrs["minklocpp:heartbeat"] > 0
    assert hb.fail_unfinished("interrupted") == [trial._trial_id]
    t = storage.get_trial(trial._trial_id)
    assert t.state == TrialState.FAIL and t.system_attrs[FAIL_REASON] == "interrupted"
    done = study.ask()
    study.tell(done, 1.0)
    hb.add(done._trial_id)  # a finished trial cannot be stamped: it leaves the heartbeat
    assert done._trial_id not in hb.trial_ids and hb.fail_unfinished("x") == []
