# @package _global_
# RGB only with netvlad pooling (Tab. V)
defaults:
  - override /modality: image
  - override /image_pooling: netvlad
