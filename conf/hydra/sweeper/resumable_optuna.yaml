# The Optuna sweeper for studies that resume (src/hydra_plugins/minklocpp_study/resumable_optuna.py):
# RUNNING trials of a dead worker are marked FAIL at start (its process on this host has ended, or no
# heartbeat for one heartbeat_interval_s), the sampler is built per trial with seed + trial number (so a
# restart or a second worker proposes new points), and n_trials is the total of the study, not of one invocation.
_target_: hydra_plugins.minklocpp_study.resumable_optuna.ResumableOptunaSweeper
sampler:
  _target_: optuna.samplers.TPESampler
  # a factory: the seed is given per trial (seed + trial number)
  _partial_: true
  seed: 0
direction: maximize
storage: null
study_name: null
n_trials: 20
n_jobs: 1
max_failure_rate: 0.0
search_space: null
custom_search_space: null
params: null
# seconds between the heartbeats a worker stamps on its RUNNING trials; a trial of another host without a
# heartbeat for 1.25 intervals is taken for dead (a restart waits for at most that long to tell)
heartbeat_interval_s: 30
