# @package _global_
# Trained to a plateau on 2 CPU cores (<= 60 minutes for `python src/train.py preset=converged`, data
# generation aside): the CPU default (preset=cpu, with the levers of the learning study, docs/learning.md)
# with the authors' augmentations, for 60 epochs with the LR x0.1 at epoch 40 (the authors' schedule). The
# batch grows x1.4 whenever fewer than 70 % of the triplets stay active (the authors' rule).
defaults:
  - cpu
  - override /augment: authors
  - _self_
trainer:
  max_epochs: 60
scheduler:
  milestones: [40]
