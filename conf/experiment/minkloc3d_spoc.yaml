# @package _global_
# 3D only with spoc pooling (Tab. V)
defaults:
  - override /modality: cloud
  - override /cloud_pooling: spoc
