"""The Optuna sweeper, for studies that resume and are shared by several workers.

On top of ``hydra-optuna-sweeper`` (``hydra/sweeper: resumable_optuna``):

- **stale trials**: while its jobs run, the sweeper records on each of its RUNNING trials the worker
  process (host, PID, boot id, start time) and a heartbeat every ``heartbeat_interval_s``. At start, a RUNNING
  trial belongs to a worker that died, and is marked FAIL, when its worker process on this host has ended
  (found at once: a sweep killed with -9 and restarted immediately gets its trial back), or when it has had no
  heartbeat (or, lacking one, no start) for one heartbeat interval (:func:`stale_window`); a trial of a
  worker on another host with a recent heartbeat is watched for up to that window, and is counted as running
  elsewhere only if its heartbeat advances;
- **sampler seed from the study**: the sampler (configured with ``_partial_: true``) is built afresh for
  each trial with ``seed + trial.number``, so a restart or a second worker never re-proposes the points
  of earlier trials, while one study stays reproducible;
- **n_trials is the study's total**: trials already COMPLETE or PRUNED, and RUNNING ones of live workers,
  count toward it; a worker runs only the trials still to go (0 when the study is done);
- **earlier trials' runs are kept**: continuing a study in the same ``hydra.sweep.dir`` numbers the new
  jobs after the existing job directories.
"""

from __future__ import annotations

import functools
import logging
import threading
import time
from pathlib import Path
from typing import Any, Callable, Sequence

import optuna
from hydra_plugins.hydra_optuna_sweeper._impl import OptunaSweeperImpl
from hydra_plugins.hydra_optuna_sweeper.optuna_sweeper import OptunaSweeper
from omegaconf import DictConfig, OmegaConf
from optuna.trial import Trial, TrialState

from minklocpp.io import process_identity, process_is_gone

log = logging.getLogger(__name__)

HEARTBEAT = "minklocpp:heartbeat"
SEED = "minklocpp:sampler_seed"
FAIL_REASON = "minklocpp:fail_reason"
WORKER = "minklocpp:worker"
# a live worker stamps a heartbeat every interval: its last one is never older than an interval plus the
# time of one storage write, for which this fraction of the interval is allowed
STALE_SLACK = 0.25


def stale_window(heartbeat_interval_s: float) -> float:
    """Seconds without a heartbeat after which a RUNNING trial's worker is taken for dead: one heartbeat
    interval, plus :data:`STALE_SLACK` of it for the write."""
    return float(heartbeat_interval_s) * (1.0 + STALE_SLACK)


def _last_beat(trial: optuna.trial.FrozenTrial, now: float) -> float:
    beat = trial.system_attrs.get(HEARTBEAT)
    return float(beat) if beat is not None else (trial.datetime_start.timestamp() if trial.datetime_start else now)


def _fail(storage: Any, trial: optuna.trial.FrozenTrial, reason: str) -> None:
    storage.set_trial_system_attr(trial._trial_id, FAIL_REASON, reason)
    storage.set_trial_state(trial._trial_id, TrialState.FAIL)


def fail_stale_trials(
    study: optuna.Study, stale_after_s: float, now: float | None = None, wait: bool = False, poll_s: float | None = None
) -> list[int]:
    """Mark FAIL every RUNNING trial whose worker is dead; returns their trial numbers.

    Dead: the worker process it records (:data:`WORKER`) ran on this host and has ended, or it has had no
    heartbeat (or, lacking one, no start) for ``stale_after_s`` seconds. With ``wait``, a trial with a recent
    heartbeat whose worker cannot be checked from here (another host, or none recorded) is watched until
    ``stale_after_s`` after that heartbeat (polling every ``poll_s``, default a tenth of it, at most 1 s) and
    marked FAIL if its heartbeat has not advanced by then."""
    clock = (lambda: now) if now is not None else time.time
    storage = study._storage
    failed: list[int] = []
    watch: dict[int, tuple[optuna.trial.FrozenTrial, float]] = {}
    for t in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        worker = t.system_attrs.get(WORKER)
        gone = process_is_gone(worker) if isinstance(worker, dict) else None
        last = _last_beat(t, clock())
        if gone is True:
            _fail(storage, t, f"stale: its worker (pid {worker.get('pid')} on host {worker.get('host')}) has ended")
        elif clock() - last > stale_after_s:
            _fail(storage, t, f"stale: no heartbeat for {clock() - last:.0f} s (> {stale_after_s:g} s)")
        else:
            if gone is None:
                watch[t._trial_id] = (t, last)
            continue
        failed.append(t.number)
    if not wait or not watch:
        return failed
    poll = min(1.0, stale_after_s / 10) if poll_s is None else float(poll_s)
    log.info(
        "trials %s are RUNNING with a recent heartbeat, from workers that cannot be checked from this host: "
        "waiting up to %.1f s for their next heartbeat",
        sorted(t.number for t, _ in watch.values()),
        stale_after_s,
    )
    while watch:
        time.sleep(poll)
        for trial_id, (t, last) in list(watch.items()):
            current = storage.get_trial(trial_id)
            if current.state != TrialState.RUNNING or _last_beat(current, last) > last:
                del watch[trial_id]  # finished meanwhile, or beating: alive
            elif time.time() - last > stale_after_s:
                _fail(storage, current, f"stale: no heartbeat for {time.time() - last:.1f} s (> {stale_after_s:g} s)")
                failed.append(t.number)
                del watch[trial_id]
    return failed


def next_free_job_idx(sweep_dir: Path) -> int:
    """One past the highest numbered job directory in ``sweep_dir`` (0 for a new sweep)."""
    nums = [int(p.name) for p in sweep_dir.iterdir() if p.is_dir() and p.name.isdigit()] if sweep_dir.is_dir() else []
    return max(nums) + 1 if nums else 0


def counted_trials(study: optuna.Study) -> dict[str, int]:
    """Trials that count toward ``n_trials``: finished (COMPLETE, PRUNED) and running elsewhere."""
    states = [t.state for t in study.get_trials(deepcopy=False)]
    return {
        "complete": states.count(TrialState.COMPLETE),
        "pruned": states.count(TrialState.PRUNED),
        "running": states.count(TrialState.RUNNING),
        "failed": states.count(TrialState.FAIL),
    }


class _Heartbeat:
    """A daemon thread that stamps :data:`HEARTBEAT` on the trials this worker runs."""

    def __init__(self, storage: Any, interval_s: float) -> None:
        self.storage, self.interval_s = storage, float(interval_s)
        self.trial_ids: set[int] = set()
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="optuna-heartbeat", daemon=True)

    def add(self, trial_id: int) -> None:
        """Beat for ``trial_id`` from now on, after recording this process as its worker (:data:`WORKER`)."""
        with self._lock:
            self.trial_ids.add(trial_id)
        try:
            self.storage.set_trial_system_attr(trial_id, WORKER, process_identity())
        except Exception:  # noqa: BLE001 - without it the trial is judged by its heartbeat alone
            log.warning("could not record the worker of trial %d", trial_id)
        self.beat(trial_id)

    def beat(self, trial_id: int) -> None:
        try:
            self.storage.set_trial_system_attr(trial_id, HEARTBEAT, time.time())
        except Exception:  # noqa: BLE001
            # a finished trial cannot be updated: stop beating for it; any other failure (a locked
            # SQLite database, a dropped connection) is transient: keep the trial and beat again later
            try:
                finished = self.storage.get_trial(trial_id).state.is_finished()
            except Exception:  # noqa: BLE001
                finished = False
            if finished:
                with self._lock:
                    self.trial_ids.discard(trial_id)

    def fail_unfinished(self, reason: str) -> list[int]:
        """Mark FAIL this worker's trials that are still RUNNING (the sweep was interrupted), so a restart
        does not count them as running elsewhere; returns their trial ids."""
        failed = []
        with self._lock:
            ids = list(self.trial_ids)
        for i in ids:
            try:
                if self.storage.get_trial(i).state == TrialState.RUNNING:
                    self.storage.set_trial_system_attr(i, FAIL_REASON, reason)
                    self.storage.set_trial_state(i, TrialState.FAIL)
                    failed.append(i)
            except Exception:  # noqa: BLE001 - best effort on the way out; the heartbeat expiry covers the rest
                log.warning("could not mark trial %d failed after the interruption", i)
        return failed

    def _run(self) -> None:
        while not self._stop.wait(self.interval_s):
            with self._lock:
                ids = list(self.trial_ids)
            for i in ids:
                self.beat(i)

    def __enter__(self) -> "_Heartbeat":
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(timeout=5)


class _ResumableImpl(OptunaSweeperImpl):
    def __init__(self, *args: Any, heartbeat_interval_s: float, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        if not float(heartbeat_interval_s) > 0:
            raise ValueError(f"hydra.sweeper.heartbeat_interval_s must be > 0, got {heartbeat_interval_s}")
        self.heartbeat_interval_s = float(heartbeat_interval_s)
        self.stale_after_s = stale_window(self.heartbeat_interval_s)
        self.total_trials = int(self.n_trials)
        self.sampler_factory: Callable[..., optuna.samplers.BaseSampler] | None = None
        self.base_seed = 0
        sampler = self.sampler
        if isinstance(sampler, functools.partial) and sampler.func is not optuna.samplers.GridSampler:
            self.sampler_factory = sampler
            self.base_seed = int(sampler.keywords.get("seed") or 0)
            self.sampler = sampler(seed=self.base_seed)
        elif not isinstance(sampler, functools.partial):
            log.warning(
                "hydra.sweeper.sampler is not a partial (_partial_: true): its seed cannot follow the study, "
                "so a restarted study may re-propose earlier points"
            )
        self._heartbeat: _Heartbeat | None = None

    def _configure_trials(
        self, trials: list[Trial], search_space_distributions: dict, fixed_params: dict
    ) -> Sequence[Sequence[str]]:
        # called right before each launch: a continued study in the same sweep directory gets new job
        # directories instead of writing over the earlier trials' runs
        self.job_idx = max(self.job_idx, next_free_job_idx(Path(str(self.config.hydra.sweep.dir))))
        overrides: list[Sequence[str]] = []
        for trial in trials:
            if self.sampler_factory is not None:
                seed = self.base_seed + trial.number
                trial.study.sampler = self.sampler_factory(seed=seed)
                trial.set_system_attr(SEED, seed)
            if self._heartbeat is not None:
                self._heartbeat.add(trial._trial_id)
            overrides.extend(super()._configure_trials([trial], search_space_distributions, fixed_params))
        return overrides

    def sweep(self, arguments: list[str]) -> None:
        study = optuna.create_study(
            study_name=self.study_name,
            storage=self.storage,
            sampler=self.sampler,
            directions=self._get_directions(),
            load_if_exists=True,
        )
        stale = fail_stale_trials(study, self.stale_after_s, wait=True)
        if stale:
            log.warning(
                "study %s: trials %s were RUNNING, but their worker died (it ended, or no heartbeat "
                "for %g s): marked FAIL",
                study.study_name,
                stale,
                self.stale_after_s,
            )
        counts = counted_trials(study)
        done = counts["complete"] + counts["pruned"] + counts["running"]
        to_go = max(self.total_trials - done, 0)
        log.info(
            "study %s: %d complete, %d pruned, %d running elsewhere, %d failed; n_trials=%d in total: %d to run here",
            study.study_name,
            counts["complete"],
            counts["pruned"],
            counts["running"],
            counts["failed"],
            self.total_trials,
            to_go,
        )
        if to_go == 0:
            if counts["complete"]:
                best = study.best_trial
                Path(self.config.hydra.sweep.dir).mkdir(parents=True, exist_ok=True)
                OmegaConf.save(
                    OmegaConf.create({"name": "optuna", "best_params": best.params, "best_value": best.value}),
                    f"{self.config.hydra.sweep.dir}/optimization_results.yaml",
                )
            log.info(
                "study %s already has n_trials=%d trials: nothing to run (raise hydra.sweeper.n_trials to continue it)",
                study.study_name,
                self.total_trials,
            )
            return
        self.n_trials = to_go
        with _Heartbeat(study._storage, self.heartbeat_interval_s) as hb:
            self._heartbeat = hb
            try:
                super().sweep(arguments)
            except BaseException:
                failed = hb.fail_unfinished("interrupted: the sweep of this worker stopped before the trial finished")
                if failed:
                    log.warning(
                        "study %s: trials (ids) %s of this worker were interrupted: marked FAIL",
                        study.study_name,
                        failed,
                    )
                raise
            finally:
                self._heartbeat = None


class ResumableOptunaSweeper(OptunaSweeper):
    """``OptunaSweeper`` with heartbeats, stale-trial cleanup, a study-derived sampler seed and
    ``n_trials`` as the study's total (see the module doc)."""

    def __init__(
        self,
        sampler: Any,
        direction: Any,
        storage: Any | None,
        study_name: str | None,
        n_trials: int,
        n_jobs: int,
        max_failure_rate: float = 0.0,
        search_space: DictConfig | None = None,
        custom_search_space: str | None = None,
        params: DictConfig | None = None,
        heartbeat_interval_s: float = 30.0,
    ) -> None:
        self.sweeper = _ResumableImpl(
            sampler,
            direction,
            storage,
            study_name,
            n_trials,
            n_jobs,
            max_failure_rate,
            search_space,
            custom_search_space,
            params,
            heartbeat_interval_s=heartbeat_interval_s,
        )
