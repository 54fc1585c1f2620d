# @package _global_
# Optuna study over the loss weights (alpha: cloud term, beta: image term, alpha + beta <= 1) that
# maximises the best validation AR@1 of the fused descriptor, on the benchmark with three validation squares
# (data=synthetic_val3: the one-square validation set of the standard benchmark, 77 queries, could not rank
# settings a few points apart). The study lives in a database, so it can
# be resumed and shared by several workers (any SQLAlchemy URL: hydra.sweeper.storage=postgresql://...):
#   python src/train.py hparams_search=loss_weights
#   python src/train.py hparams_search=loss_weights hydra.sweeper.n_jobs=2 hydra/launcher=parallel_cpu threads=1
# n_trials is the total of the study: rerunning the command continues it up to that many trials (a killed
# worker's RUNNING trials are marked failed and redone); each trial's sampler seed is seed + trial number.
defaults:
  - override /hydra/sweeper: resumable_optuna
  - override /preset: sweep_round2
  - override /data: synthetic_val3

optimized_metric: val/ar1_best
ablation:
  table: optuna_loss_weights

hydra:
  mode: MULTIRUN
  sweeper:
    storage: sqlite:///${mkdir:${paths.log_dir}/optuna}/loss_weights.db
    study_name: minklocpp_loss_weights
    direction: maximize
    n_trials: 12
    n_jobs: 1
    sampler:
      _target_: optuna.samplers.TPESampler
      _partial_: true
      seed: 42
      n_startup_trials: 4
    params:
      loss.alpha: interval(0.0, 1.0)
    # beta is drawn in [0, 1 - alpha]
    custom_search_space: minklocpp.tasks.search.loss_weights
