# @package _global_
# The fast preset for sweeps: the CPU default, shortened to 4 epochs (LR x0.1 at epoch 3), so that
# one multimodal run takes about 3 minutes and a single-modality run under 2 on 2 CPU cores.
defaults:
  - cpu
  - _self_
trainer:
  max_epochs: 4
  enable_progress_bar: false
scheduler:
  milestones: [3]
