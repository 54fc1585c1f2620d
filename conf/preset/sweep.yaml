# @package _global_
# The preset of the ablation sweeps: the CPU default (preset=cpu: its levers and its 12 epochs, LR x0.1
# at epoch 9), without the progress bar. A sweep row is thus the default run, the first fifth of a
# converged run (preset=converged: the same settings for 60 epochs) with the schedule compressed, not a
# different regime. One multimodal run takes about 8 minutes on one core (two jobs on 2 cores); for
# tables that must tell variants apart, sweep with preset=converged (docs/learning.md).
defaults:
  - cpu
  - _self_
trainer:
  enable_progress_bar: false
