# @package _global_
# one batch of train / val / test, no checkpoints: a smoke test
trainer:
  fast_dev_run: true
  enable_progress_bar: false
data:
  loader:
    num_workers: 0
