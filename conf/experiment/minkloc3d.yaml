# @package _global_
# MinkLoc++ 3D only, k = 256 (Tab. IV, 3D point cloud)
defaults:
  - override /modality: cloud
