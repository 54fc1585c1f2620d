# @package _global_
# The CPU default (preset=cpu) trained to a plateau: what its name says and nothing else, i.e. 60 epochs with the
# LR x0.1 at epoch 40 (the authors' schedule) and the authors' augmentations. The batch grows x1.4 whenever fewer
# than 70 % of the triplets stay active (the authors' rule). <= 60 minutes on 2 CPU cores for
# `python src/train.py preset=converged` (data generation aside). The converged plans of round 3 keep the inputs and
# loss weights they were planned with in preset=converged_round2.
defaults:
  - cpu
  - override /augment: authors
  - _self_
trainer:
  max_epochs: 60
scheduler:
  milestones: [40]
