# @package _global_
# 3D only with mac pooling (Tab. V)
defaults:
  - override /modality: cloud
  - override /cloud_pooling: mac
