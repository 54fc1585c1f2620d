# @package _global_
# 3D only with gem pooling (Tab. V)
defaults:
  - override /modality: cloud
  - override /cloud_pooling: gem
