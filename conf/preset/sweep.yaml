# @package _global_
# The fast preset for sweeps: the CPU default, shortened to 6 epochs (LR x0.1 at epoch 5), so that
# one multimodal run takes about 4 minutes and a single-modality run about 2 on 2 CPU cores.
defaults:
  - cpu
  - _self_
trainer:
  max_epochs: 6
  enable_progress_bar: false
scheduler:
  milestones: [5]
