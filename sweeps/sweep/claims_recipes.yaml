# @package _global_
# The MinkLoc3Dv2 recipe against MinkLoc++'s on the synthetic benchmark, at the budget of the claims tables
# (12 epochs, LR x0.1 at epoch 9, 1024 points: the CPU default of round 2, preset=cpu, no augmentation),
# 3 seeds: MinkLoc3Dv2 (LiDAR only) and MinkLoc++ on the v2 recipe (alpha = 0.5, beta = 0). The MinkLoc3D and
# MinkLoc++ rows are the 3D and RGB + 3D models of claims_modality (docs/results/modality), trained with the
# same preset, budget and seeds. Two changes to the published recipe, both measured (docs/minkloc3dv2.md):
#  - L2-normalised descriptors (model.normalize_descriptors, MinkLoc3Dv2's normalize_embeddings): on raw descriptors
#    (norm ~19, distances 6-8) tau = 0.01 leaves 1.8 % of the Smooth-AP terms with a gradient, and neither
#    tau = 0.01, 0.1 nor 1 rose above the floor in 12 epochs; on unit descriptors the loss falls from epoch 0;
#  - fixed batches of 32 (no staged backward): the benchmark's 1014 training tuples give 32 steps per epoch
#    (the published 2048 would be one step per epoch, 128 gave 9 and did not learn in 108 steps).
# About 30 s per epoch on one core.
#   python src/train.py -m --config-dir sweeps +sweep=claims_recipes hydra/launcher=parallel_cpu threads=1
defaults:
  - override /preset: cpu
ablation:
  table: recipes
trainer:
  max_epochs: 12
  enable_progress_bar: false
scheduler:
  milestones: [9]
data:
  loader:
    max_points: 1024
    batch_size: 32
module:
  batch_split_size: null
model:
  normalize_descriptors: true
hydra:
  sweeper:
    params:
      experiment: minkloc3dv2,minklocpp_v2
      seed: 1,2,3
