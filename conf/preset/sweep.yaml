# @package _global_
# The preset of the ablation sweeps: a converged run (preset=converged: the CPU default with the authors'
# augmentations) cut to the default's 12 epochs (LR x0.1 at epoch 9), without the progress bar: a smaller version
# of a converged run, not a different regime. One multimodal run takes about 8 minutes on one core (two jobs on
# 2 cores); for tables that must tell variants apart, sweep with preset=converged (docs/learning.md). The sweeps of
# round 3 keep the inputs and loss weights they were planned with in preset=sweep_round2.
defaults:
  - cpu
  - override /augment: authors
  - _self_
trainer:
  enable_progress_bar: false
