# @package _global_
# The MinkLoc3Dv2 recipe against MinkLoc++'s on the synthetic benchmark, at the budget of the claims tables
# (12 epochs, LR x0.1 at epoch 9, 1024 points: the CPU default of round 2, preset=cpu, no augmentation),
# 3 seeds: MinkLoc3Dv2 (LiDAR only) and MinkLoc++ on the v2 recipe (alpha = 0.5, beta = 0). The MinkLoc3D and
# MinkLoc++ rows are the 3D and RGB + 3D models of claims_modality (docs/results/modality), trained with the
# same preset, budget and seeds. The published recipe's batch of 2048 is twice the benchmark's 1014 training
# tuples (one step per epoch), so the batch is 128 (9 steps per epoch), trained with the staged backward in
# chunks of 32; about 30 s per epoch on one core (minkloc3dv2: 28 s, minklocpp_v2: 33 s, measured with
# another job running). Measured: at this budget the v2 recipe does not learn yet (validation AR@1 4-12, below
# the floor; docs/minkloc3dv2.md), so run it with trainer.max_epochs=60 scheduler.milestones=[40] (and the
# v1 rows at the same budget) or on a GPU with preset=paper.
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
    batch_size: 128
module:
  batch_split_size: 32
hydra:
  sweeper:
    params:
      experiment: minkloc3dv2,minklocpp_v2
      seed: 1,2,3
