# @package _global_
# MinkLoc3Dv2 (Komorowski, ICPR 2022), LiDAR only, as published in jac99/MinkLoc3Dv2
# (models/minkloc3dv2.txt, config/config_baseline_v2.txt): the wider ECA-FPN (64-128-64-32, two
# top-down steps, 256-d, GeM), truncated Smooth-AP (tau 0.01, 4 positives per anchor), fixed batches of
# 2048 trained with the staged backward in chunks of 128, 400 epochs with the LR x0.1 at 250 and 350.
# The input scale and the optimiser come from the preset: preset=paper gives the authors' 4096 points at
# voxel 0.01 and Adam with lr 1e-3, weight decay 1e-4 (the CPU default, preset=cpu, trains at lr 3e-3):
#   python src/train.py experiment=minkloc3dv2 preset=paper trainer=gpu
defaults:
  - override /modality: cloud
  - override /cloud_backbone: minkloc3dv2
  - override /cloud_block: eca
  - override /cloud_pooling: gem
  - override /loss: truncated_smoothap
loss:
  tau: 0.01
  positives_per_query: 4
module:
  batch_split_size: 128
data:
  loader:
    batch_size: 2048
    val_batch_size: 256
# a fixed batch size (no growth on active triplets)
callbacks:
  batch_size: null
trainer:
  max_epochs: 400
scheduler:
  milestones: [250, 350]
