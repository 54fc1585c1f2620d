# @package _global_
# 3D only with netvlad pooling (Tab. V)
defaults:
  - override /modality: cloud
  - override /cloud_pooling: netvlad
