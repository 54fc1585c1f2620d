# The Optuna sweeper for studies that resume (src/hydra_plugins/minklocpp_study/resumable_optuna.py):
# RUNNING trials of a dead worker are marked FAIL at start (no heartbeat for stale_after_s), the sampler
# is built per trial with seed + trial number (so a restart or a second worker proposes new points), and
# n_trials is the total of the study, not of one invocation.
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
heartbeat_interval_s: 30
stale_after_s: 300
