# @package _global_
# RGB only with netvlad_cg pooling (Tab. V)
defaults:
  - override /modality: image
  - override /image_pooling: netvlad_cg
